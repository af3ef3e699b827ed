"""Soak: a long realtime run of the node graph; memory growth and missed-deadline drift per node.

    python bench/bench_soak.py [--minutes 10] [--window 60] [--warmup 60] [--record] [--json out.json]

The graph runs as ``kiro run --mode realtime`` starts it (``launcher.run.run_graph``, four node processes,
with ``--record`` also the recorder writing a bag to a temporary directory), on a ROS domain of its
own, for ``--minutes`` of sim time (step_wall; after the contact loss at 7.62 s the arm holds the
faded set point and the trajectory runs into the workspace clamp). While it runs:

* every 2 s, each node process's resident memory (``VmRSS`` of /proc/PID/status, and its split
  into ``RssAnon``, ``RssFile`` and ``RssShmem``);
* every node's 1 Hz ``<node>: timing`` status on /diagnostics (cumulative ``cycles`` and
  ``missed_deadlines``), differenced into windows of ``--window`` wall seconds: the missed-deadline
  rate per window (plant: late steps / steps; controller: skipped ticks / scheduled ticks).

Printed (and with ``--json`` written): RSS per node at the end of the warm-up and at the end, the growth
[%] (target <= 5 %), the RSS curve per node every ``--curve`` s of stepping (a leak grows steadily, a
buffer filling up or an allocator high-water mark steps and then stays flat), the missed-deadline
rate per window for plant and controller (the nodes with a deadline: the estimator and impedance are
event-driven), the plant's real-time factor per window (a plant that has fallen behind is late on
every step, so its rate saturates at 1) and the drift: the least-squares slope [per window] and last
window minus first window. Realtime at 1 kHz cannot keep up on a 2-core machine (controller ~520 Hz),
so the absolute rate is not the figure: growth and drift are.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))  # the probe

from kiro_hydraulic import topics as T  # noqa: E402
from kiro_hydraulic.bag import msgdefs  # noqa: E402
from kiro_hydraulic.config import load_config  # noqa: E402
from kiro_hydraulic.launcher.domain import claim_domain  # noqa: E402
from kiro_hydraulic.launcher.processes import MODULES, recorder_available  # noqa: E402
from kiro_hydraulic.launcher.run import graph_overrides, run_graph  # noqa: E402

DEADLINE_NODES = ("kiro_plant", "kiro_controller")


RSS_FIELDS = ("VmRSS", "RssAnon", "RssFile", "RssShmem")


def rss_kb(pid: int) -> dict[str, int] | None:
    """VmRSS and its split (RssAnon: heap, Python, numba, DDS buffers; RssFile: mapped files;
    RssShmem: shared memory, e.g. the DDS shared-memory transport) of /proc/PID/status [kB]."""
    try:
        out = {}
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            key = line.split(":", 1)[0]
            if key in RSS_FIELDS:
                out[key] = int(line.split()[1])
    except (OSError, ValueError, IndexError):
        return None
    return out if "VmRSS" in out else None


def rss_curve(rows: list[tuple[float, dict[str, int]]], t0: float, t_end: float, step_s: float) -> list[dict]:
    """The last sample at or before t0, t0 + step_s, ... (and t_end): minute, VmRSS and its split [MB]."""
    out = []
    marks = list(np.arange(t0, t_end, step_s)) + [t_end]
    for m in marks:
        before = [r for r in rows if r[0] <= m]
        if not before:
            continue
        t, kb = before[-1]
        out.append({"t_min": round((m - t0) / 60.0, 2), **{k: round(v / 1024, 1) for k, v in kb.items()}})
    return out


def node_pids() -> dict[str, int]:
    """This process's children that are graph nodes (run_graph starts them directly): name -> pid."""
    by_module = {m: n for n, m in MODULES.items()}
    by_module["kiro_hydraulic.nodes.recorder_node"] = "kiro_recorder"
    out = {}
    me = os.getpid()
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
            ppid = int(stat.rsplit(")", 1)[1].split()[1])
            if ppid != me:
                continue
            args = (d / "cmdline").read_bytes().split(b"\0")
        except (OSError, ValueError, IndexError):
            continue
        for a in args:
            name = by_module.get(a.decode(errors="replace"))
            if name:
                out[name] = int(d.name)
    return out


class TimingListener:
    """Every ``<node>: timing`` status on /diagnostics: (monotonic s, node, cycles, missed, sim time s or nan)."""

    def __init__(self, domain: int):
        from probe import Probe

        self.probe = Probe(domain, topics={T.DIAGNOSTICS: msgdefs.DIAGNOSTIC_ARRAY})

    def __enter__(self):
        self.probe.__enter__()
        return self

    def __exit__(self, *exc):
        self.probe.close()

    def samples(self) -> list[tuple[float, str, int, int]]:
        from rclpy.serialization import deserialize_message

        cls = msgdefs.message_class(msgdefs.DIAGNOSTIC_ARRAY)
        out = []
        for buf, t in list(self.probe.messages[T.DIAGNOSTICS]):
            for st in deserialize_message(buf, cls).status:
                if st.name.endswith(": timing"):
                    v = {kv.key: kv.value for kv in st.values}
                    if "cycles" in v and "missed_deadlines" in v:
                        out.append((t, st.name.split(":")[0], int(v["cycles"]), int(v["missed_deadlines"]),
                                    float(v.get("sim_time_s", "nan"))))
        return out


def missed_rates(samples, t0: float, window_s: float) -> dict[str, list[float | None]]:
    """Per node and full window of ``window_s`` after ``t0``: plant, late steps / steps; controller,
    skipped ticks / scheduled ticks; ``plant_rtf``: sim seconds stepped per wall second."""
    out = {}
    rows = sorted((t, s) for t, n, _, _, s in samples if n == "kiro_plant" and t >= t0)
    rtf = []
    k = 0
    while rows and t0 + (k + 1) * window_s <= rows[-1][0] + 1.0:
        lo = [r for r in rows if r[0] <= t0 + k * window_s] or rows[:1]
        hi = [r for r in rows if r[0] <= t0 + (k + 1) * window_s]
        rtf.append(round((hi[-1][1] - lo[-1][1]) / (hi[-1][0] - lo[-1][0]), 4) if hi[-1][0] > lo[-1][0] else None)
        k += 1
    out["plant_rtf"] = rtf
    for node in DEADLINE_NODES:
        rows = sorted((t, c, m) for t, n, c, m, _ in samples if n == node and t >= t0)
        if len(rows) < 2:
            out[node] = []
            continue
        t_end = rows[-1][0]
        rates = []
        k = 0
        while t0 + (k + 1) * window_s <= t_end + 1.0:
            lo = [r for r in rows if r[0] <= t0 + k * window_s] or rows[:1]
            hi = [r for r in rows if r[0] <= t0 + (k + 1) * window_s]
            (_, c0, m0), (_, c1, m1) = lo[-1], hi[-1]
            total = (c1 - c0) + ((m1 - m0) if node == "kiro_controller" else 0)  # plant: late steps are cycles
            rates.append(round((m1 - m0) / total, 5) if total > 0 else None)
            k += 1
        out[node] = rates
    return out


def drift(rates: list[float | None]) -> dict:
    r = [x for x in rates if x is not None]
    if len(r) < 2:
        return {"slope_per_window": None, "last_minus_first": None}
    slope = float(np.polyfit(np.arange(len(r)), r, 1)[0])
    return {"slope_per_window": round(slope, 6), "last_minus_first": round(r[-1] - r[0], 5)}


def soak(duration_s: float, window_s: float = 60.0, warmup_s: float = 60.0, record: bool = False,
         rss_every_s: float = 2.0, log_dir: Path | None = None, curve_s: float = 60.0) -> dict:
    """Run the realtime graph for ``duration_s`` of sim time; the figures (see the module docstring)."""
    bag_dir = tempfile.TemporaryDirectory(prefix="kiro_soak_")
    log_dir = Path(log_dir or bag_dir.name)
    bag = str(Path(bag_dir.name) / "soak.mcap") if record else None
    overrides = graph_overrides({"scenario.duration_s": duration_s}, "tank", "realtime",
                                bag is not None and recorder_available())
    cfg = load_config("step_wall", overrides=overrides)
    result: dict = {}
    error: list[BaseException] = []
    rss: dict[str, list[tuple[float, dict[str, int]]]] = {}

    def target(domain):
        try:
            result.update(run_graph(cfg, bag, log_dir, domain=domain))
        except BaseException as err:  # noqa: BLE001 - reported by the caller
            error.append(err)

    try:
        with claim_domain() as domain, TimingListener(domain) as listener:
            th = threading.Thread(target=target, args=(domain,), daemon=True)
            th.start()
            t_first: float | None = None
            while th.is_alive():
                now = time.monotonic()
                for name, pid in node_pids().items():
                    kb = rss_kb(pid)
                    if kb is not None:
                        rss.setdefault(name, []).append((now, kb))
                if t_first is None and any(r[1] == "kiro_plant" for r in listener.samples()[-20:]):
                    t_first = now
                th.join(timeout=rss_every_s)
            samples = listener.samples()
    finally:
        bag_dir.cleanup()
    if error:
        raise error[0]
    plant_t = [r[0] for r in samples if r[1] == "kiro_plant"]
    t0 = plant_t[0] if plant_t else 0.0  # the plant's first timing status: stepping started
    t_end = plant_t[-1] if plant_t else 0.0
    growth = {}
    for name, rows in sorted(rss.items()):
        after = [kb["VmRSS"] for t, kb in rows if t >= t0 + warmup_s and t <= t_end]
        if len(after) < 2:
            continue
        growth[name] = {"rss_after_warmup_mb": round(after[0] / 1024, 1), "rss_end_mb": round(after[-1] / 1024, 1),
                        "rss_max_mb": round(max(after) / 1024, 1),
                        "growth_pct": round(100.0 * (after[-1] - after[0]) / after[0], 2),
                        "curve": rss_curve(rows, t0, t_end, curve_s)}
    rates = missed_rates(samples, t0, window_s)
    plant = (result.get("timing") or {}).get("kiro_plant") or {}
    ctrl = (result.get("timing") or {}).get("kiro_controller") or {}
    return {"duration_s": duration_s, "window_s": window_s, "warmup_s": warmup_s, "recorder": bool(record),
            "stepping_wall_s": round(t_end - t0, 1), "realtime_factor": plant.get("realtime_factor"),
            "controller_rate_hz": round(ctrl["cycles"] / plant["wall_time_s"], 1)
            if ctrl.get("cycles") and plant.get("wall_time_s") else None,
            "rss": growth, "missed_rate_per_window": rates,
            "missed_drift": {n: drift(r) for n, r in rates.items()},
            "returncodes": result.get("returncodes"), "load_average": os.getloadavg()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0, help="run length [min of sim time] (default 10)")
    ap.add_argument("--window", type=float, default=60.0, help="missed-deadline window [s] (default 60)")
    ap.add_argument("--warmup", type=float, default=60.0, help="RSS growth is measured from here [s] (default 60)")
    ap.add_argument("--record", action="store_true", help="also run the recorder (a bag in a temporary dir)")
    ap.add_argument("--curve", type=float, default=60.0, help="RSS curve step [s of stepping] (default 60)")
    ap.add_argument("--json", help="write the figures to this file")
    args = ap.parse_args(argv)
    out = soak(args.minutes * 60.0, args.window, args.warmup, args.record, curve_s=args.curve)
    print(f"soak: {args.minutes:g} min realtime, stepping {out['stepping_wall_s']} s wall, RTF "
          f"{out['realtime_factor']}, controller {out['controller_rate_hz']} Hz, load {out['load_average']}")
    print(f"{'node':<16} {'RSS @warm-up MB':>16} {'RSS end MB':>11} {'growth %':>9}")
    for name, g in out["rss"].items():
        print(f"{name:<16} {g['rss_after_warmup_mb']:>16} {g['rss_end_mb']:>11} {g['growth_pct']:>9}"
              + ("" if g["growth_pct"] <= 5.0 else "   > 5 %"))
    print(f"RSS curve [MB] every {args.curve:g} s of stepping (VmRSS = RssAnon + RssFile + RssShmem):")
    for name, g in out["rss"].items():
        print(f"  {name:<16} VmRSS    " + " ".join(f"{c['VmRSS']:7.1f}" for c in g["curve"]))
        for k in RSS_FIELDS[1:]:
            print(f"  {'':<16} {k:<8} " + " ".join(f"{c.get(k, float('nan')):7.1f}" for c in g["curve"]))
    for node, rates in out["missed_rate_per_window"].items():
        if node == "plant_rtf":
            print(f"kiro_plant real-time factor per {args.window:g} s: " + " ".join(
                "-" if r is None else f"{r:.3f}" for r in rates) + f"  (drift {out['missed_drift'][node]})")
            continue
        d = out["missed_drift"][node]
        print(f"{node} missed-deadline rate per {args.window:g} s: "
              + " ".join("-" if r is None else f"{r:.3f}" for r in rates)
              + f"  (slope {d['slope_per_window']}/window, last-first {d['last_minus_first']})")
    text = json.dumps(out, indent=2)
    if args.json:
        Path(args.json).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
