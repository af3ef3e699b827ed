"""The acceptance check of the contact-loss detector over the generalisation matrix.

Each case is classified from what physically happens in it, measured on the F/T signal
(:mod:`kiro_hydraulic.sim.contact_metrics`) of the *conventional* run of the same case and noise:
without a detector nothing reacts to the loss, and up to a detection the tank run is the same run,
so the class cannot be changed by the detector's own reaction (a false trip that retracts the tool
would otherwise turn a held contact into a "loss"). Without a conventional run of the case the run
itself is the reference. A wall stepping *towards* the tool is an impact by definition:

* ``impact`` — ``wall_x_after_mm < wall_x_mm``: no detection allowed;
* ``lost`` — contact lost for ≥ ``LOSS_MIN_MS`` (50 ms): detected no later than 15 ms after the
  physical loss (the reference's ``contact_lost_time_s``), not while the contact was still held
  (F ≥ 20 % |F_d| at the switch, ``false_detection``: a trip before the loss only counts once the
  force has fallen below 20 %), and ``forward_travel_after_loss_mm`` ≤ 15;
* ``held`` — F along F_d ≥ 20 % |F_d| throughout after arming (20 ms means): no detection;
* ``5-20 %`` — between the two (the force dipped into 5–20 % of |F_d|, or a loss shorter than 50 ms):
  either answer passes; the row says which it gave.

On every run of the tank also: armed within ``ARM_WITHIN_S`` (2 s) of the first contact, and no β
switch before arming. The conventional variant has no detector: it is judged by the same rules (it
fails every ``lost`` case: the baseline the tank must beat). A run that raised fails; a
configuration refused at start-up is reported as ``refused`` and fails.
"""

from __future__ import annotations

LOSS_MIN_MS = 50.0
LAG_MAX_MS = 15.0
TRAVEL_MAX_MM = 15.0
HELD_FRAC = 0.20
ARM_WITHIN_S = 2.0


def classify(ref: dict) -> str:
    """The case's class from a reference run's physics (``impact``, ``lost``, ``held``, ``5-20 %``)."""
    if ref["wall_x_after_mm"] < ref["wall_x_mm"]:
        return "impact"
    lost_ms, min_frac = ref.get("contact_lost_duration_ms"), ref.get("min_contact_force_frac")
    if lost_ms is not None and lost_ms >= LOSS_MIN_MS - 1e-9:
        return "lost"
    if min_frac is not None and min_frac >= HELD_FRAC - 1e-9:
        return "held"
    return "5-20 %"


def judge(result: dict, reference: dict | None = None) -> dict:
    """``{"class", "passed", "why"}`` for one matrix result; ``reference``: the conventional run of the
    same case and noise (None: the result itself)."""
    if result.get("refused"):
        return {"class": "refused", "passed": False, "why": f"refused at start-up: {result['refused']}"}
    if result.get("error"):
        return {"class": "error", "passed": False, "why": f"run raised {result['error']}"}
    ref = reference if reference is not None and not reference.get("error") and not reference.get("refused") \
        else result
    tank = result["point"]["controller"] == "tank"
    det = result.get("detection_time_s")
    at = (f" (F = {100 * result['force_at_detection_frac']:.0f} % F_d)"
          if result.get("force_at_detection_frac") is not None else "")
    why: list[str] = []
    if tank:
        arm, first = result.get("arm_time_s"), result.get("first_contact_time_s")
        if arm is None:
            why.append("never armed")
        elif first is not None and arm - first > ARM_WITHIN_S + 1e-9:
            why.append(f"armed {arm - first:.2f} s after first contact (> {ARM_WITHIN_S:g} s)")
        if det is not None and (arm is None or det < arm):
            why.append("detection before arming")
    cls = classify(ref)
    if cls == "impact":
        if det is not None:
            why.append(f"detection at {det:.3f} s on an impact{at}")
    elif cls == "lost":
        t_lost = ref["contact_lost_time_s"]
        travel = result.get("forward_travel_after_loss_mm")
        if det is None:
            why.append("loss not detected")
        else:
            lag = 1e3 * (det - t_lost)
            if result.get("false_detection"):
                why.append(f"detection at {det:.3f} s while still held{at}, {-lag:.0f} ms before the loss")
            elif lag > LAG_MAX_MS + 1e-9:
                why.append(f"lag {lag:.0f} ms > {LAG_MAX_MS:g}")
        if travel is not None and travel > TRAVEL_MAX_MM + 1e-9:
            why.append(f"travel {travel:.1f} mm > {TRAVEL_MAX_MM:g}")
    elif cls == "held":
        if det is not None:
            why.append(f"false detection at {det:.3f} s while held{at}")
    else:
        answer = f"detected at {det:.3f} s{at}" if det is not None else "not detected"
        why.append(f"either passes: {answer}")
    failed = [w for w in why if not w.startswith("either passes")]
    return {"class": cls, "passed": not failed, "why": "; ".join(why)}


def references(results: list[dict]) -> list[dict | None]:
    """For each result, the conventional result of the same case and noise (None if there is none)."""
    conv = {(r["point"]["case"], r["point"]["noise"]): r for r in results
            if r["point"]["controller"] == "conventional"}
    return [conv.get((r["point"]["case"], r["point"]["noise"])) for r in results]


COLUMNS = [  # (header, summary key, decimals)
    ("first contact [s]", "first_contact_time_s", 3),
    ("peak F first contact [N]", "first_contact_peak_force_N", 0),
    ("armed [s]", "arm_time_s", 3),
    ("lost [s]", "contact_lost_time_s", 3),
    ("lost for [ms]", "contact_lost_duration_ms", 0),
    ("detected [s]", "detection_time_s", 3),
    ("lag [ms]", "detection_lag_ms", 0),
    ("travel [mm]", "forward_travel_after_loss_mm", 1),
    ("F at detection [% F_d]", "force_at_detection_frac", None),
    ("min F [% F_d]", "min_contact_force_frac", None),
    ("re-contact [s]", "recontact_time_s", 3),
    ("max F [N]", "max_force_N", 0),
]


def _cell(v, nd) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if nd is None:  # a fraction, shown in %
        return f"{100 * v:.0f}"
    return f"{v:.{nd}f}"


def table(results: list[dict]) -> str:
    """The matrix as a Markdown table, one row per run, with every number and the verdict."""
    head = ["case", "noise", "controller", "class", "pass"] + [h for h, _, _ in COLUMNS] + ["why"]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    for r, ref in zip(results, references(results), strict=True):
        j = judge(r, ref)
        p = r["point"]
        cells = [p["case"], "on" if p["noise"] else "off", p["controller"], j["class"],
                 "yes" if j["passed"] else "**no**"]
        cells += [_cell(r.get(key), nd) for _, key, nd in COLUMNS]
        cells.append(j["why"].replace("|", "/") or "")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def pass_counts(results: list[dict]) -> dict[str, tuple[int, int]]:
    """{controller: (passed, total)}."""
    out: dict[str, list[int]] = {}
    for r, ref in zip(results, references(results), strict=True):
        c = out.setdefault(r["point"]["controller"], [0, 0])
        c[0] += judge(r, ref)["passed"]
        c[1] += 1
    return {k: (v[0], v[1]) for k, v in out.items()}


def pass_line(results: list[dict]) -> str:
    return "; ".join(f"{ctl}: {p} of {n} runs pass" for ctl, (p, n) in pass_counts(results).items())
