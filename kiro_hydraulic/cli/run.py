"""``kiro run``: the node graph as separate processes, on a fresh ROS domain, with the recorder.

    kiro run --scenario step_wall --controller tank --mode lockstep --bag run.mcap [--summary-json s.json]
             [--param name=value ...] [--duration S]

1. the configuration is loaded and validated here first (a bad ``--param`` exits 2 before any
   process starts) and written as one params-file every node reads (``--ros-args --params-file``);
2. the ROS_DOMAIN_ID is ``--domain-id``, else the environment's ``ROS_DOMAIN_ID``, else a free one of
   1..29; a lock file per id keeps two ``kiro run`` on this machine off one domain (a chosen id another
   run holds is refused, exit 2); discovery is kept on localhost. One line on stderr names the domain,
   the nodes, the layout and the bag, and the summary repeats them;
3. the recorder (``kiro_hydraulic.nodes.recorder_node``, when installed) and the four nodes start,
   each its own process group, each killed with the parent if ``kiro run`` dies (PR_SET_PDEATHSIG);
4. the run ends when the plant exits (after ``scenario.duration_s`` of sim time); the rest get
   SIGINT, then SIGTERM, then SIGKILL (also on Ctrl-C);
5. the summary is that of ``kiro sim`` computed from the bag (sim/summary.py), plus each node's
   timing figures (the ``KIRO_TIMING`` line each node prints when it stops).

Fault injection (``--inject``, repeatable or comma-separated): ``kill:NODE@T`` SIGKILLs the node,
``start:NODE@T`` starts it again (a restart is ``kill:estimator@3,start:estimator@3.5``); NODE is
plant/estimator/controller/impedance with or without ``kiro_``; T [s] is wall time after the plant
started stepping (= sim time in realtime while the plant keeps up). Each injection is published as a
WARN ``kiro run: inject`` on /diagnostics (so the recorder's bag shows it) and listed in the summary.
A killed node is not an error of the run; SIGTERM or Ctrl-C on ``kiro run`` stops every node first.

Message faults (docs/decisions/0004-fault-injection.md): ``drop:TOPIC@T[:FRACTION[:DUR]]``,
``delay:TOPIC@T:SECONDS[:DUR]`` (both realtime only: refused in lockstep, exit 2) and
``freeze:TOPIC@T[:DUR]`` go to the nodes as the parameter ``graph.inject``; the node publishing TOPIC
applies them from sim time T (nodes/faults.py) and reports start and end as ``<node>: inject`` on
/diagnostics; the summary lists them with their counts (from each node's timing line).
"""

from __future__ import annotations

import contextlib
import ctypes
import fcntl
import importlib.util
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

from kiro_hydraulic import graph
from kiro_hydraulic import topics as T
from kiro_hydraulic.config import FAULT_KINDS, ConfigError, load_layers, parse_faults, parse_override

NODES = tuple(s.name for s in graph.GRAPH)
MODULES = {s.name: s.module for s in graph.graph_nodes(recorded=True)}
RECORDER_MODULE = graph.RECORDER.module
CONTAINER_MODULE = graph.CONTAINER_MODULE
LAYOUTS = graph.LAYOUTS
FOXGLOVE_MODULE = "kiro_hydraulic.nodes.foxglove_node"
FOXGLOVE_LINE = "KIRO_FOXGLOVE "
TIMING_LINE = "KIRO_TIMING "
DOMAIN_RANGE = range(1, 30)
"""1..29: other tools here pick ids in 30..229 at random without a lock (test/ros_procs.py, bench_recorder)."""
DOMAIN_MAX = 232
"""The largest ROS_DOMAIN_ID whose DDS ports are valid (ROS 2 docs: 0..232 on Linux)."""


def recorder_available() -> bool:
    return importlib.util.find_spec(RECORDER_MODULE) is not None


def domain_lock_path(domain: int) -> Path:
    return Path(tempfile.gettempdir()) / f"kiro_ros_domain_{domain}.lock"


def requested_domain(option: int | None, environ=os.environ) -> tuple[int | None, str]:
    """The domain the user asked for and where it came from: ``--domain-id``, else ``ROS_DOMAIN_ID``;
    ``(None, "free")`` without either. Raises :class:`ConfigError` for an id outside 0..232."""
    if option is not None:
        value, source = option, "--domain-id"
    elif environ.get("ROS_DOMAIN_ID", "").strip():
        text = environ["ROS_DOMAIN_ID"].strip()
        if not text.isdigit():
            raise ConfigError(f"ROS_DOMAIN_ID '{text}' in the environment is not an integer 0..{DOMAIN_MAX}")
        value, source = int(text), "ROS_DOMAIN_ID"
    else:
        return None, "free"
    if not 0 <= value <= DOMAIN_MAX:
        raise ConfigError(f"{source} {value} is outside 0..{DOMAIN_MAX}")
    return value, source


@contextlib.contextmanager
def claim_domain(requested: int | None = None):
    """``requested``, or a ROS_DOMAIN_ID of DOMAIN_RANGE, that no other holder of this lock uses;
    released on exit. A ``requested`` id another holder has is refused (:class:`ConfigError`): two
    graphs on one domain would read each other's topics."""
    ids = [requested] if requested is not None else random.sample(DOMAIN_RANGE, len(DOMAIN_RANGE))
    for i in ids:
        f = open(domain_lock_path(i), "w")  # noqa: SIM115
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            if requested is not None:
                raise ConfigError(f"ROS_DOMAIN_ID {requested} is in use by another kiro run on this machine "
                                  f"(lock {domain_lock_path(requested)}): choose another with --domain-id") from None
            continue
        try:
            yield i
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)
            f.close()
        return
    raise ConfigError("no free ROS_DOMAIN_ID in 1..29 (every kiro domain lock is held)")


def graph_env(domain: int) -> dict[str, str]:
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", OPENBLAS_NUM_THREADS="1",
               OMP_NUM_THREADS="1", PYTHONUNBUFFERED="1")
    env.pop("ROS_LOCALHOST_ONLY", None)
    root = str(Path(__file__).resolve().parents[2])  # where this kiro_hydraulic was imported from
    env["PYTHONPATH"] = os.pathsep.join([root] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    return env


def _die_with_parent() -> None:
    with contextlib.suppress(Exception):
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


def start(module: str, ros_args: list[str], env: dict, log: Path, args: tuple[str, ...] = ()) -> subprocess.Popen:
    """``python -m module [args] --ros-args ...`` (the entry point of the executable of the same name)."""
    out = open(log, "w")  # noqa: SIM115 - closed by the child's exit / stop()
    return subprocess.Popen([sys.executable, "-m", module, *args, "--ros-args", *ros_args], env=env, stdout=out,
                            stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True,
                            preexec_fn=_die_with_parent)


def stop(procs: dict[str, subprocess.Popen], grace_s: float = 8.0) -> None:
    """SIGINT every live process, then SIGTERM after ``grace_s``, then SIGKILL; reap all.

    ``grace_s`` exceeds the 5 s a node waits at exit for its readers' acknowledgements
    (GraphNode.wait_for_readers), which a killed reader makes it spend in full."""
    for sig, wait in ((signal.SIGINT, grace_s), (signal.SIGTERM, 2.0), (signal.SIGKILL, 2.0)):
        alive = [p for p in procs.values() if p.poll() is None]
        if not alive:
            return
        for p in alive:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, sig)
        deadline = time.monotonic() + wait
        while time.monotonic() < deadline and any(p.poll() is None for p in alive):
            time.sleep(0.02)


def timing_lines(log: Path) -> dict[str, dict]:
    """The newest timing line of each node in a process log, by node name."""
    found: dict[str, dict] = {}
    with contextlib.suppress(OSError):
        for line in log.read_text(errors="replace").splitlines():
            if line.startswith(TIMING_LINE):
                t = json.loads(line[len(TIMING_LINE):])
                found[t["node"]] = t
    return found


RECORDER_LINE = "kiro_recorder counts "


def recorder_counts(log: Path) -> dict | None:
    """The recorder's closing line: messages recorded and sequence gaps (samples lost) per topic."""
    return last_line(log, RECORDER_LINE)


def last_line(log: Path, prefix: str) -> dict | None:
    """The JSON of the newest line starting with ``prefix`` in a log (None if none)."""
    with contextlib.suppress(OSError):
        for line in reversed(log.read_text(errors="replace").splitlines()):
            if line.startswith(prefix):
                return json.loads(line[len(prefix):])
    return None


def recorder_rt(cfg) -> dict:
    """The recorder's real-time parameters (it does not read the schema): rt.priority_recorder in realtime."""
    if cfg["graph.mode"] != "realtime" or not cfg["rt.enabled"]:
        return {}
    return {"rt_priority": int(cfg["rt.priority_recorder"]), "rt_policy": cfg["rt.policy"],
            "rt_lock_memory": bool(cfg["rt.lock_memory"]), "rt_guard_ms": float(cfg["rt.guard_ms"])}


def start_process(name: str, layout: str, ros_args: list[str], env: dict, log: Path) -> subprocess.Popen:
    """Process ``name`` of ``layout``: a node's own module, or a kiro_container hosting several."""
    nodes = LAYOUTS[layout][name]
    if len(nodes) == 1:
        return start(MODULES[nodes[0]], ros_args, env, log)
    return start(CONTAINER_MODULE, ros_args, env, log, nodes)


INJECT_KINDS = ("kill", "start")


def _items(specs: list[str] | None) -> list[str]:
    return [s.strip() for s in ",".join(specs or []).split(",") if s.strip()]


def parse_injections(specs: list[str] | None) -> list[tuple[str, str, float]]:
    """``["kill:controller@5.0,start:controller@6"]`` -> [("kill", "kiro_controller", 5.0), ...], sorted by time.

    Message faults (drop/delay/freeze) are skipped here: :func:`graph_faults` turns them into ``graph.inject``.
    """
    out = []
    for spec in _items(specs):
        if spec.split(":", 1)[0] in FAULT_KINDS:
            continue
        try:
            kind, rest = spec.strip().split(":", 1)
            node, at = rest.split("@", 1)
            t = float(at)
        except ValueError:
            raise ConfigError(f"--inject '{spec}' is not of the form kind:node@seconds") from None
        node = node if node.startswith("kiro_") else f"kiro_{node}"
        if kind not in INJECT_KINDS or node not in NODES or not t >= 0 or (kind, node) == ("start", "kiro_plant"):
            raise ConfigError(f"--inject '{spec}': kind one of {', '.join(INJECT_KINDS + FAULT_KINDS)}, node one of "
                              f"{', '.join(n.removeprefix('kiro_') for n in NODES)}, time >= 0")
        out.append((kind, node, t))
    return sorted(out, key=lambda x: x[2])


def graph_faults(specs: list[str] | None, mode: str) -> str:
    """The drop/delay/freeze items of ``--inject``, checked, as the value of ``graph.inject`` ('' if none)."""
    out = []
    for spec in _items(specs):
        if spec.split(":", 1)[0] not in FAULT_KINDS:
            continue
        try:
            (fault,) = parse_faults(spec)
        except ConfigError as err:
            raise ConfigError(f"--inject {err}") from None
        if mode == "lockstep" and fault.kind in ("drop", "delay"):
            raise ConfigError(f"--inject '{spec}': {fault.kind} needs --mode realtime (the lockstep plant waits for "
                              "every message of a period; freeze works in both modes)")
        out.append(fault.text())
    return ",".join(out)


class _DiagOut:
    """kiro run's own /diagnostics publisher (fault injections), on the graph's domain."""

    def __init__(self, domain: int):
        import rclpy
        from rclpy.node import Node

        from kiro_hydraulic.bag import msgdefs
        from kiro_hydraulic.nodes.common import RELIABLE

        self.rclpy = rclpy
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain)
        self.node = Node("kiro_run", context=self.ctx, start_parameter_services=False)
        self.pub = self.node.create_publisher(msgdefs.message_class(msgdefs.DIAGNOSTIC_ARRAY), "/diagnostics", RELIABLE)

    def publish(self, t_s: float, message: str) -> None:
        from kiro_hydraulic.bag import cdr

        self.pub.publish(cdr.encode_diagnostic_array(int(t_s * 1e9), [
            (1, "kiro run: inject", message, "kiro", [("t_s", f"{t_s:.3f}")])]))

    def close(self) -> None:
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.ctx)


def _stepping(log: Path) -> bool:
    try:
        return "graph ready" in log.read_text(errors="replace")
    except OSError:
        return False


def run_graph(cfg, bag: str | None, log_dir: Path, timeout_s: float | None = None, domain: int | None = None,
              inject: list[tuple[str, str, float]] | None = None, foxglove: list[str] | None = None,
              layout: str = "per-node") -> dict:
    """Start the graph for ``cfg``; return {'timing': ..., 'returncodes': ..., 'wall_time_total_s': ...}.

    ``domain``: use this ROS_DOMAIN_ID (already claimed by the caller) instead of claiming one.
    ``inject``: fault injections (:func:`parse_injections`), done at their time after the plant starts; a
    kill or start of a node acts on the process hosting it. ``layout``: a key of :data:`LAYOUTS`.
    ``returncodes`` are by process name; ``plant_process`` names the one hosting kiro_plant.
    ``foxglove``: start the kiro_foxglove bridge with these ROS arguments (``["-p", "port:=8765"]``); it
    must be one of ``graph.extra_subscribers`` so the run waits for it.
    """
    pending = list(inject or [])
    done: list[dict] = []
    killed: set[str] = set()
    t_step: float | None = None
    diag = None
    params = log_dir / "params.yaml"
    params.write_text(yaml.safe_dump(cfg.as_params_tree(), sort_keys=False))
    recorder = bag is not None and recorder_available()
    timeout_s = timeout_s or 60.0 + 30.0 * float(cfg["scenario.duration_s"])
    processes = LAYOUTS[layout]
    host = {n: p for p, nodes in processes.items() for n in nodes}
    plant_proc = host["kiro_plant"]
    procs: dict[str, subprocess.Popen] = {}
    ros_args = ["--params-file", str(params)]
    t0 = time.perf_counter()
    with contextlib.nullcontext(domain) if domain is not None else claim_domain() as domain_id:
        env = graph_env(domain_id)
        try:
            if recorder:
                spec = graph.RECORDER
                own = {**graph.node_parameters(spec, str(Path(bag).resolve())), **recorder_rt(cfg)}
                files = [params, log_dir / f"{spec.name}.yaml"]  # a params file, not -p: a value is never
                files[-1].write_text(yaml.safe_dump({spec.name: {"ros__parameters": own}}))  # re-typed (1.mcap)
                procs[spec.name] = start(spec.module, [a for f in files for a in ("--params-file", str(f))], env,
                                         log_dir / f"{spec.name}.log")
            if foxglove is not None:
                procs["kiro_foxglove"] = start(FOXGLOVE_MODULE, foxglove, env, log_dir / "kiro_foxglove.log")
            for name in processes:
                procs[name] = start_process(name, layout, ros_args, env, log_dir / f"{name}.log")
            plant = procs[plant_proc]
            if pending:
                diag = _DiagOut(domain_id)
            while plant.poll() is None:
                if pending and t_step is None and _stepping(log_dir / f"{plant_proc}.log"):
                    t_step = time.perf_counter()
                while pending and t_step is not None and time.perf_counter() - t_step >= pending[0][2]:
                    kind, node, at = pending.pop(0)
                    name = host[node]
                    if kind == "kill":
                        with contextlib.suppress(ProcessLookupError):
                            os.killpg(procs[name].pid, signal.SIGKILL)
                        procs[name].wait()
                        killed.add(name)
                    else:
                        killed.discard(name)
                        if procs[name].poll() is None:
                            continue
                        procs[name] = start_process(name, layout, ros_args, env, log_dir / f"{name}.{len(done)}.log")
                    t = round(time.perf_counter() - t_step, 3)
                    diag.publish(t, f"{kind} {node}")
                    done.append({"kind": kind, "node": node, "at_s": at, "done_s": t})
                dead = [n for n, p in procs.items() if n != plant_proc and n not in killed and p.poll() is not None]
                if dead:
                    raise RuntimeError(f"{dead[0]} exited early (code {procs[dead[0]].returncode}):\n"
                                       + _tail(log_dir / f"{dead[0]}.log"))
                if time.perf_counter() - t0 > timeout_s:
                    raise RuntimeError(f"run did not end within {timeout_s:.0f} s")
                time.sleep(0.05)
            if plant.returncode not in (0, -signal.SIGKILL) or (plant.returncode and plant_proc not in killed):
                raise RuntimeError(f"{plant_proc} exited with code {plant.returncode}:\n"
                                   + _tail(log_dir / f"{plant_proc}.log"))
            time.sleep(0.5 if recorder else 0.1)  # let the recorder drain its queues
        finally:
            # graph nodes first: they wait for the (still running) recorder to acknowledge their last samples
            stop({n: p for n, p in procs.items() if n != "kiro_recorder"})
            stop(procs)
            if diag is not None:
                diag.close()
    found = {}
    for name in processes:
        found.update(timing_lines(log_dir / f"{name}.log"))
    timing = {n: found.get(n) for n in NODES}
    if foxglove is not None:
        timing["kiro_foxglove"] = last_line(log_dir / "kiro_foxglove.log", FOXGLOVE_LINE)
    counts = recorder_counts(log_dir / "kiro_recorder.log") if recorder else None
    return {"timing": timing, "returncodes": {n: p.returncode for n, p in procs.items()},
            "recorder": recorder, "recorder_counts": counts,
            "injections": done, "layout": layout, "processes": {p: list(n) for p, n in processes.items()},
            "plant_process": plant_proc, "wall_time_total_s": round(time.perf_counter() - t0, 3)}


def _tail(log: Path, n: int = 15) -> str:
    try:
        return "\n".join(log.read_text(errors="replace").splitlines()[-n:])
    except OSError:
        return ""


def summary_from_bag(bag: Path, cfg=None) -> dict:
    """The bag's summary (complete or not), with the recorder's lost samples per 1 kHz topic given ``cfg``."""
    from kiro_hydraulic.sim.bag_summary import recorder_losses, summarize_bag

    summary, warnings = summarize_bag(bag)
    if warnings:
        summary["warnings"] = warnings
    if cfg is not None:
        expected = int(round(float(cfg["scenario.duration_s"]) / float(cfg["plant.dt_s"]))) + 1
        every = T.aux_every(cfg["graph.mode"], float(cfg["graph.realtime_aux_rate_hz"]), float(cfg["plant.dt_s"]))
        losses = recorder_losses(bag, expected, every)
        if losses is not None:
            summary["recorded_samples"] = losses
            summary["lost_samples"] = sum(v["lost"] for v in losses.values())
    return summary


def run_report(result: dict) -> dict:
    """The layout, the real-time settings each process was granted, and the recorder's lost samples."""
    out: dict = {"layout": result["layout"], "processes": result["processes"]}
    granted = {}
    for proc, nodes in result["processes"].items():
        t = next((result["timing"].get(n) for n in nodes if result["timing"].get(n)), None)
        granted[proc] = t.get("rt") if t else None
    counts = result.get("recorder_counts")
    if counts is not None:
        granted["kiro_recorder"] = counts.get("rt")
    out["rt"] = granted
    if counts is not None:
        out["recorder"] = {"messages": counts.get("counts", {}),
                           "lost_samples": {t: n for t, n in counts.get("gaps", {}).items()}}
    return out


class Terminated(Exception):
    """SIGTERM on ``kiro run``: unwind like Ctrl-C (every node stopped, the bag closed), exit 143."""


def _on_sigterm(_signum, _frame):
    raise Terminated


def graph_overrides(overrides: dict, controller: str, mode: str, recorded: bool) -> dict:
    """The overrides of one graph run (:func:`kiro_hydraulic.graph.run_overrides`, the scenario given apart)."""
    return graph.run_overrides(None, controller, mode, recorded, overrides)


def start_line(domain: int, source: str, nodes: list[str], layout: str, bag: Path | None) -> str:
    """The one line ``kiro run`` prints before the nodes start: what a user needs to look at the graph."""
    how = {"free": "a free one", "--domain-id": "--domain-id", "ROS_DOMAIN_ID": "from the environment"}[source]
    return (f"kiro run: ROS_DOMAIN_ID={domain} ({how}); nodes {' '.join(nodes)}; layout {layout}; "
            f"bag {bag.resolve() if bag else 'none'} -- e.g. ROS_DOMAIN_ID={domain} ros2 topic hz /joint_states")


def _check_reachable(cfg) -> None:
    """The plant's initial configuration exists (IK of task.x_initial_mm), before any node starts."""
    from kiro_hydraulic.model.arm import KiroArm
    from kiro_hydraulic.model.plant import initial_configuration

    try:
        initial_configuration(cfg, KiroArm.from_config(cfg))
    except ValueError as err:
        raise ConfigError(str(err)) from None


def cmd_run(args) -> int:
    inject = parse_injections(args.inject)
    faults = graph_faults(args.inject, args.mode)
    overrides = dict(parse_override(p) for p in args.param or [])
    if faults:
        overrides["graph.inject"] = ",".join(x for x in (overrides.get("graph.inject") or "", faults) if x)
    if args.duration is not None:
        overrides["scenario.duration_s"] = args.duration
    bag = Path(args.bag) if args.bag else None
    overrides = graph_overrides(overrides, args.controller, args.mode, bag is not None and recorder_available())
    foxglove = None
    if args.foxglove is not None:
        if not 0 <= args.foxglove <= 65535:
            raise ConfigError(f"--foxglove {args.foxglove}: the port must be in [0, 65535]")
        foxglove = ["-p", f"port:={args.foxglove}"]
        overrides["graph.extra_subscribers"] = int(overrides.get("graph.extra_subscribers", 0)) + 1
    from kiro_hydraulic.cli.outputs import check_output_file

    cfg, warnings = load_layers(args.scenario, args.config, overrides)
    for w in warnings:
        print(f"kiro run: warning: {w}", file=sys.stderr)
    _check_reachable(cfg)
    check_output_file(args.summary_json, "--summary-json")
    requested, source = requested_domain(args.domain_id)
    recorded = bag is not None and recorder_available()
    layout = args.layout
    nodes = (["kiro_foxglove"] if foxglove is not None else []) + [s.name for s in graph.graph_nodes(recorded)]
    if bag is not None:
        if bag.is_dir():
            raise ConfigError(f"--bag {bag}: is a directory, not a file")
        bag.parent.mkdir(parents=True, exist_ok=True)
        bag.unlink(missing_ok=True)
    with tempfile.TemporaryDirectory(prefix="kiro_run_") as tmp, claim_domain(requested) as domain:
        print(start_line(domain, source, nodes, layout, bag), file=sys.stderr, flush=True)
        log_dir = Path(args.log_dir) if args.log_dir else Path(tmp)
        log_dir.mkdir(parents=True, exist_ok=True)
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
        try:
            if foxglove is not None:
                where = f"ws://127.0.0.1:{args.foxglove}" if args.foxglove else "a free port (kiro_foxglove's log)"
                print(f"kiro run: live view on {where} (Foxglove: open connection; layout "
                      "share/kiro_hydraulic/config/foxglove/kiro_layout.json)", file=sys.stderr, flush=True)
            result = run_graph(cfg, str(bag) if bag else None, log_dir, domain=domain, inject=inject, foxglove=foxglove,
                               layout=layout)
        except RuntimeError as err:
            print(f"kiro run: {err}", file=sys.stderr)
            return 1
        except Terminated:
            print("kiro run: terminated", file=sys.stderr)
            return 143
        finally:
            signal.signal(signal.SIGTERM, previous)
    summary: dict = {}
    if bag is not None and bag.is_file():
        try:
            summary = summary_from_bag(bag, cfg)
        except ValueError as err:  # no kiro_run metadata
            summary = {"summary_error": str(err)}
        summary["bag"] = str(bag)
    elif bag is not None:
        summary["bag"] = None
        summary["summary_error"] = "no bag written (recorder node not installed)"
    plant = result["timing"].get("kiro_plant") or {}
    summary.update({"domain_id": domain, "nodes": nodes, "layout": layout})
    summary.update({"mode": args.mode, "sim_time_s": plant.get("sim_time_s"), "wall_time_s": plant.get("wall_time_s"),
                    "realtime_factor": plant.get("realtime_factor"), "timing": result["timing"],
                    "wall_time_total_s": result["wall_time_total_s"]})
    summary.update(run_report(result))
    message_faults = [a for t in result["timing"].values() if t for a in t.pop("injections", [])]
    if inject or message_faults:
        summary["injections"] = result["injections"] + message_faults
    from kiro_hydraulic import jsonsafe
    from kiro_hydraulic.cli.outputs import write_text_atomic

    text = jsonsafe.dumps(summary, indent=2)
    if args.summary_json:
        write_text_atomic(args.summary_json, text + "\n")
    print(text)
    host = {n: p for p, nodes in result["processes"].items() for n in nodes}
    last = {host[n]: k for k, n, _ in inject}  # a process whose last injection was a kill is expected dead
    bad = {n: rc for n, rc in result["returncodes"].items()
           if rc not in (0, -signal.SIGINT) and not (last.get(n) == "kill" and rc == -signal.SIGKILL)}
    if bad:
        print(f"kiro run: unclean exit codes {bad}", file=sys.stderr)
        return 1
    return 0


def add_parser(sub) -> None:
    from kiro_hydraulic.config import SCENARIOS, VARIANTS

    p = sub.add_parser("run", help="run the ROS 2 node graph (separate processes) and print the JSON summary")
    p.add_argument("--scenario", default="step_wall", metavar="NAME|FILE",
                   help=f"built-in scenario ({', '.join(SCENARIOS)}) or a scenario YAML file of your own")
    p.add_argument("--controller", choices=VARIANTS, default="tank")
    p.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
    p.add_argument("--bag", help="record the run to this MCAP bag (needs the recorder node)")
    p.add_argument("--summary-json", help="also write the summary to this file")
    p.add_argument("--param", action="append", metavar="NAME=VALUE", help="override a parameter (repeatable)")
    p.add_argument("--duration", type=float, help="run length [s] (default: the scenario's)")
    p.add_argument("--config", metavar="FILE", help="params file layered over the scenario (layers: config/kiro.yaml "
                   "< scenario < --config < --param; a value --config changes is a warning)")
    p.add_argument("--inject", action="append", metavar="SPEC",
                   help="fault injection (repeatable or comma-separated): kill:NODE@T, start:NODE@T (T: wall s after "
                   "the plant starts); drop:TOPIC@T[:FRACTION[:DUR]], delay:TOPIC@T:SECONDS[:DUR] (realtime only), "
                   "freeze:TOPIC@T[:DUR] (T, DUR: sim time s)")
    p.add_argument("--log-dir", help="keep each node's log here (default: a temporary directory)")
    p.add_argument("--domain-id", type=int, metavar="N", help="ROS_DOMAIN_ID of the graph, 0..232 (default: the "
                   "environment's ROS_DOMAIN_ID, else a free one of 1..29); refused if another kiro run holds it")
    p.add_argument("--layout", choices=tuple(LAYOUTS), default=graph.LAYOUT,
                   help="processes carrying the nodes: per-node (one each), split (plant | estimator + controller + "
                   "impedance), single (all in one); the recorder always runs apart")
    p.add_argument("--foxglove", type=int, nargs="?", const=8765, metavar="PORT",
                   help="serve the graph's topics live over the Foxglove WebSocket protocol (kiro_foxglove) on PORT "
                   "(default 8765)")
    p.set_defaults(func=cmd_run)
