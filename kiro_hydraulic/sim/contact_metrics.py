"""Physical contact metrics of a run: when contact was really lost, and what the detector did about it.

Everything here is measured from the F/T signal and the tool position, never from the detector's
own state (except its β and armed flag, to time the detection and the arming). With the unit vector
``u = F_d/|F_d|`` (F_d the desired contact force [N]):

* contact force along F_d ``f(t) = F_ext(t)·u`` [N] and its fraction ``r(t) = f(t)/|F_d|``;
  a sample is *in contact* when ``r ≥ LOST_FRACTION`` (5 %);
* ``first_contact_time_s``: first sample in contact;
* ``steady_contact_time_s``: when the arming rule (``tank.arm_band``, ``tank.arm_dwell_s``: on every
  axis with F_d,i ≠ 0, F_ext,i·sign(F_d,i) within band·|F_d,i| for the dwell) is first met — computed
  from the F/T signal for either controller;
* ``arm_time_s``: first sample with the tank's armed flag set (null for the conventional variant or
  a tank that never armed);
* the loss clock starts at ``arm_time_s``, or at ``steady_contact_time_s`` when the run has no armed
  flag (conventional), so both controllers of a case are judged from the same kind of instant;
* ``contact_lost_time_s``: start of the first spell after that instant in which r stays below 5 % for
  at least ``LOST_DWELL_S`` (20 ms; the spell's last sample is ≥ 20 ms after its first);
  ``contact_lost_duration_ms``: that spell's length (to its last sample below 5 %);
* ``detection_lag_ms``: (first β switch − ``contact_lost_time_s``) [ms]; negative when β switched
  before the physical loss;
* ``forward_travel_after_loss_mm``: max over t ≥ t_lost of (x(t) − x(t_lost))·u [mm], ≥ 0;
* ``false_detection``: β switched while contact was held: r at the sample of the first switch is
  ≥ ``HELD_FRACTION`` (20 %; the F/T noise is far below 20 % of any allowed F_d, no averaging);
  ``force_at_detection_frac`` is that r;
* ``recontact_time_s``: first sample in contact after ``contact_lost_time_s`` (null without a loss);
* ``first_contact_peak_force_N``: max f over ``[first contact, first contact + 2 s]``, cut at the
  scenario's wall event (``scenario.loss_time_s``) when that comes earlier;
* ``min_contact_force_frac``: min over t ≥ the loss clock's start of r averaged over 20 ms windows
  (the held / 5–20 % / lost classification of the acceptance check).
"""

from __future__ import annotations

import numpy as np

LOST_FRACTION = 0.05  # contact is lost below 5 % of |F_d|
LOST_DWELL_S = 0.020  # ... for at least 20 ms
HELD_FRACTION = 0.20  # contact is held at or above 20 % of |F_d|
PEAK_WINDOW_S = 2.0  # first-contact transient window after the first touch
MEAN_WINDOW_S = 0.020  # averaging window of r for "held" (noise)

KEYS = ("first_contact_time_s", "steady_contact_time_s", "arm_time_s", "contact_lost_time_s",
        "contact_lost_duration_ms", "detection_lag_ms", "forward_travel_after_loss_mm", "false_detection",
        "recontact_time_s", "first_contact_peak_force_N", "min_contact_force_frac", "force_at_detection_frac")


def contact_metrics(t, F, x_mm, F_d, detection_time_s=None, arm_time_s=None, arm_band=(0.5, 1.5),
                    arm_dwell_s=1.0, event_time_s=None) -> dict:
    """The metrics above from per-sample signals.

    t [s] (n,); F: F_ext [N] (n, ≥3), base frame; x_mm: tool position [mm] (n, 3); F_d [N] (3,);
    detection_time_s: first β switch [s] (None: none); arm_time_s: first sample with the tank armed [s]
    (None: never armed, or no tank); event_time_s: the scenario's wall event time [s] (bounds the
    first-contact window).
    """
    t = np.asarray(t, float)
    F_d = np.asarray(F_d, float)
    out: dict = {k: None for k in KEYS}
    out["false_detection"] = False
    norm = float(np.linalg.norm(F_d))
    if len(t) == 0 or norm == 0.0:
        return out
    u = F_d / norm
    f = np.asarray(F, float)[:, :3] @ u
    r = f / norm
    x = np.asarray(x_mm, float)[:, :3] @ u
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1e-3

    in_contact = r >= LOST_FRACTION
    t_fc = _first(t, in_contact)
    out["first_contact_time_s"] = t_fc
    t_steady = steady_contact_time(t, F, F_d, arm_band, arm_dwell_s)
    out["steady_contact_time_s"] = t_steady
    t_arm = None if arm_time_s is None else float(arm_time_s)
    out["arm_time_s"] = t_arm
    t_ref = t_arm if t_arm is not None else t_steady

    t_det = None if detection_time_s is None else float(detection_time_s)
    if t_det is not None:
        k = min(int(np.searchsorted(t, t_det - 1e-9)), len(t) - 1)
        out["force_at_detection_frac"] = float(r[k])
        out["false_detection"] = bool(r[k] >= HELD_FRACTION)

    if t_fc is not None:
        end = t_fc + PEAK_WINDOW_S
        if event_time_s is not None and event_time_s > t_fc:
            end = min(end, float(event_time_s))
        w = (t >= t_fc - 1e-9) & (t <= end + 1e-9)
        out["first_contact_peak_force_N"] = float(np.max(f[w]))

    if t_ref is None:
        return out
    after = t >= t_ref - 1e-9
    n_win = max(1, int(round(MEAN_WINDOW_S / dt)))
    r_after = r[after]
    if len(r_after) >= n_win:
        mean = np.convolve(r_after, np.ones(n_win) / n_win, mode="valid")
        out["min_contact_force_frac"] = float(np.min(mean))
    spell = _first_spell(t, ~in_contact & after, LOST_DWELL_S)
    if spell is None:
        return out
    i0, i1 = spell
    t_lost = float(t[i0])
    out["contact_lost_time_s"] = t_lost
    out["contact_lost_duration_ms"] = 1e3 * float(t[i1] - t[i0])
    if t_det is not None:
        out["detection_lag_ms"] = 1e3 * (t_det - t_lost)
    out["forward_travel_after_loss_mm"] = max(0.0, float(np.max(x[i0:] - x[i0])))
    out["recontact_time_s"] = _first(t[i1 + 1:], in_contact[i1 + 1:])
    return out


def steady_contact_time(t, F, F_d, band=(0.5, 1.5), dwell_s=1.0) -> float | None:
    """First time the arming rule is met (the rule of ``control.tank.ContactArming``, from the F/T signal)."""
    t = np.asarray(t, float)
    F_d = np.asarray(F_d, float)
    axes = F_d != 0.0
    if not axes.any() or len(t) == 0:
        return None
    ratio = np.asarray(F, float)[:, :3][:, axes] * np.sign(F_d[axes]) / np.abs(F_d[axes])
    ok = np.all((ratio >= band[0]) & (ratio <= band[1]), axis=1)
    for s, e in _runs(ok):
        if t[e] - t[s] >= dwell_s - 1e-9:
            i = s + int(np.argmax(t[s:e + 1] - t[s] >= dwell_s - 1e-9))
            return float(t[i])
    return None


def _first(t, mask) -> float | None:
    idx = np.flatnonzero(mask)
    return float(t[idx[0]]) if len(idx) else None


def _first_spell(t, mask, min_len_s) -> tuple[int, int] | None:
    """(first, last) index of the first run of True in ``mask`` lasting ≥ ``min_len_s`` (last − first)."""
    for s, e in _runs(mask):
        if t[e] - t[s] >= min_len_s - 1e-9:
            return s, e
    return None


def _runs(mask):
    """(first, last) index of every run of True in ``mask``, in order."""
    m = np.asarray(mask, bool)
    edges = np.diff(np.r_[0, m.astype(np.int8), 0])
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    return [(int(s), int(e)) for s, e in zip(starts, ends, strict=True)]
