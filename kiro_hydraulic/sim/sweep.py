"""Gain sweeps over the in-process engine (paper sec. 4.2: K_pf × K_if grids), in parallel, resumable.

A grid point is one in-process engine run (what ``kiro sim`` does) with some parameter overrides.
:func:`run_grid` returns the summaries of a K_pf × K_if grid in grid order (no files).
:func:`run_sweep` also writes, per point, into the output directory::

    <key>.mcap   the run's bag (same topics and metadata as ``kiro sim --out``)
    <key>.npz    the few signals the overlay figures need (t [s], x [m], tank energy [J], β, wall x [m])
    <key>.json   the summary plus the point's spec — written last, atomically: its presence means done

so an interrupted sweep keeps its finished points and a re-run skips them (a point whose spec changed
is recomputed). Backends: ``local`` (process pool, ``jobs`` workers; fork context on Linux for engine
points, spawn for node-graph points; the default) and ``dask`` (an existing ``distributed`` scheduler
at ``address``; the bag bytes come back to the client, so workers need no shared filesystem).

In a sweep the bag is written in the worker process after the run, not by ``kiro sim``'s background
writer process: with one worker per core the extra process only competes for the same cores.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import multiprocessing as mp
import os
import sys
import threading
import time
import uuid
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from kiro_hydraulic import jsonsafe

BACKENDS = ("local", "dask")
MODES = ("engine", "lockstep")
TIMING_KEYS = ("sim_time_s", "wall_time_s", "realtime_factor", "point_wall_time_s", "point_cpu_s", "bag", "worker",
               "ros_domain_id")


# --- grid -----------------------------------------------------------------------------------------
def grid_points(scenario: str, kpf: list[float], kif: list[float], controller: str = "tank",
                overrides: dict | None = None, params: dict[str, list] | None = None,
                mode: str = "engine") -> list[dict]:
    """Point specs, K_pf major, then K_if, then each ``params`` name in order (its values inner).

    A spec is ``{"scenario", "controller", "K_pf", "K_if", "params": {name: value}, "overrides": {...}}``;
    ``overrides`` holds the fixed overrides shared by every point (e.g. ``scenario.duration_s``).
    ``mode`` ``"lockstep"`` (spec key ``mode``) runs the point through the node graph (``kiro run``).
    """
    if mode not in MODES:
        raise ValueError(f"unknown mode '{mode}' (one of {', '.join(MODES)})")
    params = params or {}
    names = list(params)
    points = []
    for p, i, *vals in itertools.product(kpf, kif, *(params[n] for n in names)):
        points.append({"scenario": scenario, "controller": controller, "K_pf": float(p), "K_if": float(i),
                       "params": dict(zip(names, vals, strict=True)), "overrides": dict(overrides or {})})
        if mode != "engine":
            points[-1]["mode"] = mode
    return points


def point_overrides(spec: dict) -> dict:
    """All parameter overrides of a point: the shared ones, the swept params, then the gains (all axes)."""
    return {**spec["overrides"], **spec["params"],
            "impedance.K_pf": [spec["K_pf"]] * 3, "impedance.K_if": [spec["K_if"]] * 3}


def config_sha(spec: dict) -> str:
    """Hash of a point's effective configuration (base file + scenario file + overrides).

    Stored with each finished point: a point done under another ``config/kiro.yaml`` (e.g. retuned
    gains) is not "done" for this one and is recomputed.
    """
    from kiro_hydraulic.config import load_config

    tree = load_config(spec["scenario"], overrides=point_overrides(spec)).as_params_tree()
    return hashlib.sha1(json.dumps(tree, sort_keys=True, default=str).encode()).hexdigest()[:16]


def point_key(spec: dict) -> str:
    """File stem of a point: readable gains and params, plus a hash of the whole spec."""
    digest = hashlib.sha1(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:8]
    parts = [f"kpf{spec['K_pf']:g}", f"kif{spec['K_if']:g}"]
    parts += [f"{name.split('.')[-1]}{_short(v)}" for name, v in spec["params"].items()]
    return "_".join(parts) + "-" + digest


def _short(v) -> str:
    text = f"{v:g}" if isinstance(v, float) else str(v)
    return "".join(c if c.isalnum() or c in ".-" else "" for c in text)[:24]


# --- one point ------------------------------------------------------------------------------------
def run_point(spec: dict, out_dir: str | None = None, ship: bool = False) -> dict:
    """Run one grid point; return its summary (with ``K_pf``, ``K_if``, the params and timing).

    With ``out_dir`` the bag, the overlay signals and the summary JSON are written there (atomically,
    JSON last). With ``ship`` nothing is written; the summary carries ``_files``: {suffix: bytes}
    for the caller to write (remote workers).
    """
    from kiro_hydraulic.config import load_config
    from kiro_hydraulic.sim.engine import Engine
    from kiro_hydraulic.sim.recording import run_metadata
    from kiro_hydraulic.sim.summary import signals_from_trace, summarize

    t0, c0 = time.perf_counter(), time.process_time()
    if spec.get("mode", "engine") == "lockstep":
        summary, files = _lockstep_point(spec)
    else:
        cfg = load_config(spec["scenario"], overrides=point_overrides(spec))
        engine = Engine(cfg, spec["controller"])
        tr, timing = engine.run()
        meta = run_metadata(cfg, spec["controller"])
        summary = summarize(signals_from_trace(tr), meta)
        summary.update({k: round(v, 4) for k, v in timing.items()})
        files = None
    summary.update({"K_pf": spec["K_pf"], "K_if": spec["K_if"], **spec["params"]})
    if out_dir is None and not ship:
        return summary
    key = point_key(spec)
    if files is None:
        files = {".mcap": _bag_bytes(tr, meta), ".npz": _overlay_bytes(tr, cfg)}
    summary["bag"] = key + ".mcap"
    summary["point"] = spec
    summary["config_sha"] = config_sha(spec)
    summary["point_wall_time_s"] = round(time.perf_counter() - t0, 3)
    summary["point_cpu_s"] = round(time.process_time() - c0, 3)  # CPU time of this point's process [s]
    summary["worker"] = f"{os.uname().nodename}:{os.getpid()}"
    files[".json"] = (jsonsafe.dumps(summary, indent=2) + "\n").encode()
    if ship:
        return {**summary, "_files": files}
    write_point_files(Path(out_dir), key, files)
    return summary


def write_point_files(out: Path, key: str, files: dict[str, bytes]) -> None:
    """Write each file via a temp name + rename; the JSON (the done marker) last."""
    for suffix in sorted(files, key=lambda s: s == ".json"):
        tmp = out / f"{key}{suffix}.tmp"
        tmp.write_bytes(files[suffix])
        os.replace(tmp, out / f"{key}{suffix}")


def _bag_bytes(tr, meta) -> bytes:
    import tempfile

    from kiro_hydraulic.sim.recording import BagSink, end_record

    with tempfile.TemporaryDirectory(prefix="kiro_sweep_") as tmp:
        path = Path(tmp) / "run.mcap"
        sink = BagSink(path, meta)
        for k in range(len(tr.t)):
            sink.record(k, tr)
        sink.close(end_record(True, "run finished", "engine", steps_done=len(tr.t), steps_expected=len(tr.t)))
        return path.read_bytes()


def _overlay_bytes(tr, cfg) -> bytes:
    return _npz(cfg, t=tr.t, x=tr.x, x_desired=tr.x_desired, wall_x=tr.wall_x, tank_energy=tr.tank_energy,
                beta=tr.switches[:, 1], phi=tr.switches[:, 3], force_x=tr.wrench[:, 0])


def _npz(cfg, **arrays) -> bytes:
    import io

    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays, force_desired_n=float(cfg["task.force_desired_n"][0]),
                        T_u_j=float(cfg["tank.T_u_j"]), T_l_j=float(cfg["tank.T_l_j"]),
                        loss_time_s=float(cfg["scenario.loss_time_s"]))
    return buf.getvalue()


def _lockstep_point(spec: dict) -> tuple[dict, dict[str, bytes]]:
    """One point through the node graph (``kiro run --mode lockstep``) in a ROS_DOMAIN_ID of its own.

    The domain is claimed with ``kiro run``'s lock, so parallel points (and other ``kiro run`` processes
    on this machine) never share one. Returns the summary (from the recorded bag) and the point's files.
    """
    import tempfile

    from kiro_hydraulic import topics as T
    from kiro_hydraulic.config import load_config
    from kiro_hydraulic.launcher.domain import claim_domain
    from kiro_hydraulic.launcher.processes import recorder_available
    from kiro_hydraulic.launcher.run import graph_overrides, run_graph
    from kiro_hydraulic.sim.recording import load_signals
    from kiro_hydraulic.sim.summary import summarize

    if not recorder_available():
        raise RuntimeError("--mode lockstep needs the recorder node (kiro_hydraulic.nodes.recorder_node)")
    overrides = graph_overrides(point_overrides(spec), spec["controller"], "lockstep", recorded=True)
    cfg = load_config(spec["scenario"], overrides=overrides)
    with tempfile.TemporaryDirectory(prefix="kiro_sweep_graph_") as tmp, claim_domain() as domain:
        bag = Path(tmp) / "run.mcap"
        result = run_graph(cfg, str(bag), Path(tmp), domain=domain)
        sig, meta = load_signals(bag)
        bag_bytes = bag.read_bytes()
    summary = summarize(sig, meta)
    plant = (result.get("timing") or {}).get("kiro_plant") or {}
    summary.update({"sim_time_s": plant.get("sim_time_s"), "wall_time_s": result.get("wall_time_total_s"),
                    "realtime_factor": plant.get("realtime_factor"), "ros_domain_id": domain})
    tank = sig[T.TANK_STATE]
    col = T.TANK_STATE_LABELS.index
    npz = _npz(cfg, t=sig["t_" + T.EE_POSE], x=sig[T.EE_POSE], x_desired=sig[T.EE_POSE_DESIRED],
               wall_x=sig[T.WALL_POSITION], tank_energy=tank[:, col("energy_J")], beta=tank[:, col("beta")],
               phi=tank[:, col("phi")], force_x=sig[T.WRENCH][:, 0])
    return summary, {".mcap": bag_bytes, ".npz": npz}


def _grid_point(args) -> dict:
    scenario, controller, kpf, kif, overrides = args
    spec = grid_points(scenario, [kpf], [kif], controller, overrides)[0]
    return run_point(spec)


def run_grid(scenario: str, kpf: list[float], kif: list[float], controller: str = "tank",
             overrides: dict | None = None, jobs: int = 2) -> list[dict]:
    """Summaries for every (K_pf, K_if) pair, K_pf major (the paper's Fig. 11-15 grid); no files."""
    points = [(scenario, controller, p, i, overrides or {}) for p, i in itertools.product(kpf, kif)]
    if jobs <= 1:
        return [_grid_point(p) for p in points]
    with ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn"),
                             initializer=_worker_init) as pool:
        return list(pool.map(_grid_point, points))


# --- the sweep ------------------------------------------------------------------------------------
@dataclass
class SweepResult:
    """Summaries in grid order, and which points were computed now vs found done on disk."""

    summaries: list[dict]
    computed: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    wall_time_s: float = 0.0


def finished(out: Path, spec: dict, sha: str | None = None) -> dict | None:
    """The stored summary of a point if it is done (JSON present, same spec and config, bag present).

    ``sha``: the point's :func:`config_sha` (computed here when not given).
    """
    key = point_key(spec)
    path = out / f"{key}.json"
    if not path.is_file() or not (out / f"{key}.mcap").is_file():
        return None
    try:
        summary = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if summary.get("point") != spec or summary.get("config_sha") != (sha or config_sha(spec)):
        return None
    from kiro_hydraulic.bag.check import BagError
    from kiro_hydraulic.bag.verify import verify

    try:  # a point is only believed done if its bag checks out
        verify(out / f"{key}.mcap")
    except BagError as err:
        raise ValueError(f"{err} (or delete it to compute the point again)") from None
    return summary


def run_sweep(points: list[dict], out_dir: str | Path, jobs: int = 2, backend: str = "local",
              address: str | None = None, progress: bool = True) -> SweepResult:
    """Run the points not yet done in ``out_dir``; return every point's summary in grid order."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend '{backend}' (one of {', '.join(BACKENDS)})")
    t0 = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    for stale in out.glob("*.tmp"):
        stale.unlink()
    done = {point_key(s): finished(out, s) for s in points}
    todo = [s for s in points if done[point_key(s)] is None]
    result = SweepResult([], skipped=[k for k, v in done.items() if v is not None])
    bar = Progress(len(points), len(result.skipped), enabled=progress)
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # inherited by the pool's workers
    if todo:
        runner = _run_local if backend == "local" else _run_dask
        for spec, summary in runner(todo, out, jobs, address):
            done[point_key(spec)] = summary
            result.computed.append(point_key(spec))
            bar.step(summary)
    bar.close()
    result.summaries = [done[point_key(s)] for s in points]
    result.wall_time_s = time.perf_counter() - t0
    return result


POOL_START = "fork" if sys.platform.startswith("linux") else "spawn"
"""Start method of engine points' workers. Node-graph points always spawn: run_graph starts rclpy (its
/diagnostics observer), and a child forked from a process that has used rclpy (or has its threads) can
hang for ever in rclpy.init on a lock held at the fork."""


def _run_local(todo: list[dict], out: Path, jobs: int, address=None):
    if jobs <= 1:
        for spec in todo:
            yield spec, run_point(spec, str(out))
        return
    graph = any(spec.get("mode", "engine") != "engine" for spec in todo)
    pool = ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn" if graph else POOL_START),
                               initializer=_worker_init)
    try:
        pending = {pool.submit(run_point, spec, str(out)): spec for spec in todo}
        while pending:
            ready, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in ready:
                yield pending.pop(fut), fut.result()
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _run_dask(todo: list[dict], out: Path, jobs: int, address: str | None):
    try:
        from distributed import Client, as_completed
    except ImportError:  # pragma: no cover - distributed is in requirements.txt
        raise RuntimeError("the dask backend needs the 'distributed' package") from None
    if not address:
        raise ValueError("--backend dask needs --address tcp://HOST:PORT of a running scheduler")
    with Client(address, timeout="30s") as client:
        # a fresh key per sweep: a re-submitted point is re-run, never served from a stale result
        tag = uuid.uuid4().hex[:6]
        futures = {client.submit(run_point, spec, None, True, key=f"kiro-{point_key(spec)}-{tag}"): spec
                   for spec in todo}
        for fut in as_completed(futures):
            summary = fut.result()
            files = summary.pop("_files")
            write_point_files(out, point_key(futures[fut]), files)
            yield futures[fut], summary


def _worker_init() -> None:
    """Pool worker: one BLAS thread; exit if the parent dies (e.g. the sweep was killed)."""
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    parent = os.getppid()

    def watch():
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


class Progress:
    """A one-line progress bar on stderr (a line per point when stderr is not a terminal)."""

    def __init__(self, total: int, skipped: int, enabled: bool = True, width: int = 30):
        self.total, self.n, self.skipped, self.width = total, skipped, skipped, width
        self.enabled, self.t0 = enabled, time.perf_counter()
        self.tty = sys.stderr.isatty()
        if enabled and skipped:
            print(f"kiro sweep: {skipped} of {total} points already done, skipped", file=sys.stderr)
        self._show(None)

    def step(self, summary: dict) -> None:
        self.n += 1
        self._show(summary)

    def _show(self, summary: dict | None) -> None:
        if not self.enabled:
            return
        elapsed = time.perf_counter() - self.t0
        run = self.n - self.skipped
        eta = elapsed / run * (self.total - self.n) if run else float("nan")
        fill = int(self.width * self.n / max(self.total, 1))
        line = (f"[{'#' * fill}{'.' * (self.width - fill)}] {self.n}/{self.total} points  "
                f"{elapsed:6.1f} s elapsed  eta {eta:6.1f} s")
        if summary is not None and not self.tty:
            det = summary.get("detection_time_s")
            line += f"  (K_pf {summary['K_pf']:g}, K_if {summary['K_if']:g}: detection {det} s)"
        if self.tty:
            print("\r" + line, end="", file=sys.stderr, flush=True)
        elif summary is not None or self.n == self.total:
            print(line, file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.enabled and self.tty:
            print(file=sys.stderr)


def strip_timing(summary: dict) -> dict:
    """A summary without the fields that differ between identical runs (timing, file, worker)."""
    return {k: v for k, v in summary.items() if k not in TIMING_KEYS}
