"""Audit: every value inside the parameter schema either runs or is refused at start-up — never a crash.

For each parameter of the schema (kiro_hydraulic/config.py) this runs a short ``kiro sim`` (the CLI's own
``main``, in a worker process) with the parameter at its schema minimum and maximum, every element of a
vector at once, and prints one line per run::

    impedance.K_m           min=[1e-07, ...]   ran (1.0 s sim, 4.1 s wall)
    hydraulics.supply_...   max=[...]          refused at start: kiro sim: parameter '...' ...
    ...                                        CRASH: ValueError: u_cl must be finite (control/tank.py:252)

Where a bound is open or infinite the run takes a finite value just inside it: an open bound lo < x is run
at lo + 1e-6 (hi − lo) for a finite range and at the default × 1e-6 for (0, inf); an infinite bound at
the default × 1e6 (1e6 for a default 0). Booleans run with both values, choices with each.
The run length: ``--duration`` (1 s: the approach, the first touch and the plant's start) for the
parameters that act from the start; the paper's case 1 with the loss moved to 3 s (3.6 s) for those that
act only once the tool is in contact or the wall moves (tank, shaping, scenario, task force, guarded
approach), on the scenario whose feature the parameter shapes (ripple: rippled_wall, friction: friction);
0.05 s for the two extremes that make one period expensive (plant.dt_s = 1e-5 s, plant.substeps = 1000).
A run counts as a CRASH if ``kiro sim`` raises (a traceback), exits other than 0 or 2, or finishes with
NaN or inf in its trace (a silent failure). Exit 1 if a run crashed.

    .venv/bin/python tools/config_audit.py                     # the whole schema (~300 runs)
    .venv/bin/python tools/config_audit.py --params plant.dt_s,tank.T_u_j --jobs 2
    .venv/bin/python tools/config_audit.py --graph              # graph.* and rt.*: kiro run, real nodes

The ``graph.*`` and ``rt.*`` parameters only the node graph reads (kiro sim ignores them) are audited with
``--graph``: a ``kiro run`` of 0.5 s each (realtime, except graph.mode and graph.lockstep_cmd_timeout_s),
where a traceback, an exit other than 0 or 2, or no end within 120 s (HUNG) is a crash.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import subprocess
import sys
import tempfile
import time
import traceback
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from kiro_hydraulic.config import INF, SCHEMA, load_config, parse_override

LATE = ("tank.", "shaping.", "scenario.", "task.force_desired_n", "impedance.guarded_approach",
        "impedance.approach_speed_mm_s", "controller.variant")
"""Parameters that act only in contact or once the wall moves: run on case 1 with the loss at 3 s."""
LATE_LOSS_S, LATE_DURATION_S = 3.0, 3.6
SCENARIO_OF = {"scenario.ripple_amplitude_mm": "rippled_wall", "scenario.ripple_period_s": "rippled_wall",
               "scenario.ripple_end_s": "rippled_wall", "scenario.friction_ratio": "friction"}
SHORT_S = {("plant.dt_s", "min"): 0.05, ("plant.substeps", "max"): 0.05}
"""Run lengths [s] of the parameters whose extreme makes a period expensive (1e-5 s periods, 1000 substeps)."""
TRACE_FIELDS = ("q", "q_ref", "valve", "wrench", "x", "x_ref")  # tank_energy is NaN for conventional
NOT_RUN = {("scenario.duration_s", "max"): "the run length itself: a run as long as asked"}
SKIP = ("graph.inject",)  # free-form fault specs: test_fault_injection.py and test_config.py cover them


def _big(default, sign: float):
    """sign × (|default| × 1e6, or 1e6 for a default 0), elementwise: a stand-in for an infinite bound."""
    if isinstance(default, tuple):
        return [_big(d, sign) for d in default]
    return sign * (abs(float(default)) * 1e6 or 1e6)


def _small(default):
    """default × 1e-6 (1e-6 for a default 0), elementwise: a stand-in for the open bound of (0, inf)."""
    if isinstance(default, tuple):
        return [_small(d) for d in default]
    return float(default) * 1e-6 or 1e-6


def _inside(p, side: str, default):
    """A finite value of parameter ``p`` at its ``side`` ('min'/'max') bound, or just inside it."""
    lo, hi = p.lo, p.hi
    if side == "min":
        if lo == -INF:
            return _big(default, -1.0)
        if p.open_lo and hi == INF:
            return _small(default)
        v = lo + 1e-6 * (hi - lo) if p.open_lo else lo
    else:
        if hi == INF:
            return _big(default, 1.0)
        v = hi - 1e-6 * (hi - lo) if p.open_hi else hi
    if p.kind is int:
        v = int(v)
    return [v] * p.length if p.length else v


def runs(names=None) -> list[dict]:
    """One run per (parameter, value): {"name", "side", "value", "scenario", "overrides", "duration"}."""
    base = load_config("step_wall")
    out = []
    for p in SCHEMA:
        if p.name in SKIP or (names and p.name not in names):
            continue
        if p.kind is bool:
            values = [("false", False), ("true", True)]
        elif p.choices:
            values = [(c, c) for c in p.choices]
        elif p.kind is str:
            continue
        else:
            values = [(side, _inside(p, side, base[p.name])) for side in ("min", "max")]
        late = p.name.startswith(LATE)
        scenario = SCENARIO_OF.get(p.name, "step_wall")
        for side, value in values:
            ov = {p.name: value}
            duration = SHORT_S.get((p.name, side), LATE_DURATION_S if late else None)
            if late and p.name != "scenario.loss_time_s":
                ov.setdefault("scenario.loss_time_s", LATE_LOSS_S)
            if p.name == "scenario.duration_s":
                duration = None
            out.append({"name": p.name, "side": side, "value": value, "scenario": scenario, "overrides": ov,
                        "duration": duration, "not_run": NOT_RUN.get((p.name, side))})
    return out


def run_one(run: dict, default_duration: float) -> dict:
    """``kiro sim`` in this process: {"status": ran/refused/crash/not run, "message", "sim_s", "wall_s"}."""
    if run["not_run"]:
        return {**run, "status": "not run", "message": run["not_run"]}
    from kiro_hydraulic.cli.main import main
    from kiro_hydraulic.sim.engine import Engine

    finite: list[bool] = []
    engine_run = Engine.run

    def checked_run(self, *a, **k):  # the trace of a run that "ran" must be finite: NaN is a silent crash
        tr, timing = engine_run(self, *a, **k)
        finite.append(bool(all(np.isfinite(getattr(tr, f)).all() for f in TRACE_FIELDS)))
        return tr, timing

    duration = run["duration"] if run["duration"] is not None else (
        None if run["name"] == "scenario.duration_s" else default_duration)
    with tempfile.TemporaryDirectory() as tmp:
        summary = Path(tmp) / "s.json"
        argv = ["sim", "--quiet", "--scenario", run["scenario"], "--summary-json", str(summary)]
        if duration is not None:
            argv += ["--duration", repr(duration)]
        for name, value in run["overrides"].items():
            argv += ["--param", f"{name}={json.dumps(value)}"]
        err, out = io.StringIO(), io.StringIO()
        t0 = time.perf_counter()
        Engine.run = checked_run
        try:
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
                rc = main(argv)
        except BaseException as exc:  # noqa: BLE001 — whatever escapes the CLI is the finding
            tb = traceback.extract_tb(exc.__traceback__)
            where = next((f"{Path(f.filename).parent.name}/{Path(f.filename).name}:{f.lineno}" for f in reversed(tb)
                          if "kiro_hydraulic" in f.filename), "?")
            return {**run, "status": "crash", "message": f"{type(exc).__name__}: {exc} ({where})".replace("\n", " ")}
        finally:
            Engine.run = engine_run
        wall = time.perf_counter() - t0
        lines = [x for x in err.getvalue().splitlines() if x.strip() and "warning" not in x]
        if rc == 2 and "diverged at t =" in (lines[-1] if lines else ""):
            return {**run, "status": "stopped", "message": lines[-1], "lines": len(lines)}
        if rc == 2:
            return {**run, "status": "refused", "message": lines[-1] if lines else f"exit {rc}",
                    "lines": len(lines)}
        if rc != 0:
            return {**run, "status": "crash", "message": f"exit {rc}: {' / '.join(lines[-2:])}"}
        s = json.loads(summary.read_text())
    if finite and not finite[0]:
        return {**run, "status": "crash", "message": "ran, but the trace holds NaN or inf (a silent failure)"}
    return {**run, "status": "ran", "message": f"{s.get('duration_s', duration)} s sim, {wall:.1f} s wall",
            "summary": {k: s.get(k) for k in ("max_force_N", "detection_time_s", "arm_time_s")}}


GRAPH_PREFIXES = ("graph.", "rt.")
"""Parameters only the node graph reads (``kiro sim`` ignores them): audited with ``--graph`` through ``kiro run``."""
GRAPH_LOCKSTEP = ("graph.lockstep_cmd_timeout_s", "graph.mode")  # the rest matter in realtime, so they run there
GRAPH_TIMEOUT_S = 120.0


def run_graph_one(run: dict, duration: float) -> dict:
    """``kiro run`` (real node processes) with one graph parameter: ran / refused / crash / hung."""
    if run["not_run"]:
        return {**run, "status": "not run", "message": run["not_run"]}
    kiro = Path(sys.executable).with_name("kiro")
    mode = [] if run["name"] in GRAPH_LOCKSTEP else ["--mode", "realtime"]
    argv = [str(kiro), "run", "--scenario", run["scenario"], "--duration", repr(duration), *mode]
    for name, value in run["overrides"].items():
        argv += ["--param", f"{name}={json.dumps(value)}"]
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(argv, capture_output=True, text=True, timeout=GRAPH_TIMEOUT_S, cwd=tempfile.gettempdir())
    except subprocess.TimeoutExpired:
        return {**run, "status": "hung", "message": f"no end within {GRAPH_TIMEOUT_S:g} s"}
    wall = time.perf_counter() - t0
    text = proc.stdout + proc.stderr
    lines = [x for x in proc.stderr.splitlines() if x.strip() and "warning" not in x.lower()]
    if "Traceback" in text or proc.returncode not in (0, 2):
        where = next((x for x in reversed(text.splitlines()) if x.strip()), "")
        return {**run, "status": "crash", "message": f"exit {proc.returncode}: {where}"}
    if proc.returncode == 2:
        return {**run, "status": "refused", "message": lines[-1] if lines else "exit 2", "lines": len(lines)}
    return {**run, "status": "ran", "message": f"{duration:g} s sim, {wall:.1f} s wall"}


def _work(args):
    graph, *rest = args
    return run_graph_one(*rest) if graph else run_one(*rest)


def _shown(value) -> str:
    if isinstance(value, list):
        head = ", ".join(f"{v:g}" if isinstance(v, float) else str(v) for v in value[:2])
        return f"[{head}{', ...' if len(value) > 2 else ''}]"
    return f"{value:g}" if isinstance(value, float) else str(value)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--params", help="comma-separated parameter names (default: the whole schema)")
    ap.add_argument("--duration", type=float, default=1.0, help="run length of the start-up parameters [s]")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--json", help="also write every run's result to this file")
    ap.add_argument("--graph", action="store_true", help="audit the graph.* and rt.* parameters instead, each "
                    "through a `kiro run` of --duration (default here 0.5 s) as real node processes")
    ap.add_argument("--with", dest="extra", action="append", default=[], metavar="NAME=VALUE",
                    help="also set this parameter in every run (repeatable), e.g. rt.enabled=false")
    args = ap.parse_args(argv)
    names = {n.strip() for n in args.params.split(",")} if args.params else None
    extra = dict(parse_override(x) for x in args.extra)
    todo = [{**r, "overrides": {**extra, **r["overrides"]}} for r in runs(names)
            if r["name"].startswith(GRAPH_PREFIXES) == args.graph]
    duration = 0.5 if args.graph and args.duration == 1.0 else args.duration
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    results = []
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        for r in pool.map(_work, [(args.graph, r, duration) for r in todo]):
            label = {"ran": "ran", "refused": "refused at start", "stopped": "stopped mid-run (diverged)",
                     "crash": "CRASH", "not run": "not run", "hung": "HUNG"}[r["status"]]
            print(f"{r['name']:44s} {r['side']:>5s}={_shown(r['value']):28s} {label}: {r['message']}", flush=True)
            results.append(r)
    by_param: dict[str, set[str]] = {}
    for r in results:
        by_param.setdefault(r["name"], set()).add(r["status"])
    crashed = sorted(n for n, s in by_param.items() if s & {"crash", "hung"})
    stopped = sorted(n for n, s in by_param.items() if "stopped" in s and "crash" not in s)
    refused = sorted(n for n, s in by_param.items() if "refused" in s and not s & {"crash", "stopped"})
    ran = sorted(n for n, s in by_param.items() if s <= {"ran", "not run"})
    n = {k: sum(r["status"] == k for r in results) for k in ("ran", "refused", "stopped", "crash", "not run", "hung")}
    n["crash"] += n["hung"]
    print(f"{len(results)} runs: {n['ran']} ran, {n['refused']} refused at start, {n['stopped']} stopped mid-run "
          f"(diverged), {n['crash']} crashed, {n['not run']} not run; {len(by_param)} parameters: {len(ran)} ran at "
          f"both ends, {len(refused)} refused at an end, {len(stopped)} stopped at an end"
          f"{': ' + ', '.join(stopped) if stopped else ''}, {len(crashed)} crashed"
          f"{': ' + ', '.join(crashed) if crashed else ''}")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1, default=str) + "\n")
    return 1 if crashed else 0


if __name__ == "__main__":
    sys.exit(main())
