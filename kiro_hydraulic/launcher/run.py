"""One run of the node graph: start its processes on a domain of their own, inject faults, stop, collect.

:func:`run_graph` is what ``kiro run`` (cli/run.py), lockstep sweep points (sim/sweep.py), the graph
tests and the benchmarks start. What the processes report comes over ROS (:class:`GraphObserver`): the
plant's start of stepping, from which fault injections are timed, each node's final timing, the
recorder's closing summary (its real-time settings) and the Foxglove bridge's figures. The messages the
recorder wrote are counted in the bag itself (its ``kiro_run_end`` record: cli/run.py's summary).
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import time
from pathlib import Path

import yaml

from kiro_hydraulic import graph, rt
from kiro_hydraulic.config import FAULT_KINDS, ConfigError, parse_faults, status_readers
from kiro_hydraulic.launcher.domain import claim_domain, graph_env
from kiro_hydraulic.launcher.observer import OBSERVER_NAME, GraphObserver
from kiro_hydraulic.launcher.processes import (
    FOXGLOVE_MODULE,
    LAYOUTS,
    NODES,
    graph_grace_s,
    launcher_priority,
    recorder_available,
    recorder_rt,
    start,
    start_process,
    stop,
    tail,
)

DONE_TIMEOUT_S = 2.0
"""[s] The longest a run waits after the plant's exit for the other nodes to say they published their last
period (a realtime controller that never got the last measurement never says so)."""
FINAL_TIMING_WAIT_S = 2.0
"""[s] The longest a run waits, once every process is down, to take the final timing statuses of the nodes
whose process exited 0 (or outlived its SIGINT grace): acknowledged by kiro run's reader before they exited,
but maybe not taken yet."""
FOXGLOVE = "kiro_foxglove"
RECORDER_FINAL = f"{graph.RECORDER.name}: recording"
"""The recorder's status whose ``topics.TIMING_FINAL`` form carries its closing summary (nodes/recorder_node.py)."""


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


def run_graph(cfg, bag: str | None, log_dir: Path, timeout_s: float | None = None, domain: int | None = None,
              inject: list[tuple[str, str, float]] | None = None, foxglove: list[str] | None = None,
              layout: str = "per-node", transport: str = "shm", progress=None) -> dict:
    """Start the graph for ``cfg``; return {'timing': ..., 'returncodes': ..., 'wall_time_total_s': ...}.

    ``domain``: use this ROS_DOMAIN_ID (already claimed by the caller) instead of claiming one.
    ``transport``: the DDS transport of :data:`~kiro_hydraulic.launcher.domain.TRANSPORTS`.
    ``inject``: fault injections (:func:`parse_injections`), done at their time after the plant starts; a
    kill or start of a node acts on the process hosting it. ``layout``: a key of :data:`LAYOUTS`.
    ``returncodes`` are by process name; ``plant_process`` names the one hosting kiro_plant.
    ``timing``: each node's final timing summary, as it sent it on /diagnostics (None for a node that
    did not stop cleanly, e.g. a killed one).
    ``teardown``: per process that was running at the stop, the seconds from its SIGINT to its exit and the
    last signal it took (:func:`~kiro_hydraulic.launcher.processes.stop`; "SIGTERM": it outlived its grace).
    ``foxglove``: start the kiro_foxglove bridge with these ROS arguments (``["-p", "port:=8765"]``); it
    must be one of ``graph.extra_subscribers`` so the run waits for it; its final figures are
    ``timing["kiro_foxglove"]``. ``recorder_final``: the recorder's closing summary (counts, gaps, ``rt``),
    as it sent it on /diagnostics (None without a recorder, or if it did not stop cleanly).
    ``progress``: called ``progress(observer)`` on every pass of the run's loop (about 20 a second) and once
    ``progress(observer, finished=True)`` when the plant has exited, before the stop (kiro run's progress line,
    cli/terminal.py).
    """
    pending = list(inject or [])
    done: list[dict] = []
    killed: set[str] = set()
    observer = None
    found: dict[str, dict] = {}
    finals: dict[str, dict] = {}
    # every node waits for the observer's /diagnostics reader: it must get their final timing
    cfg = cfg.with_overrides({"graph.status_readers": ",".join(
        dict.fromkeys((*status_readers(cfg["graph.status_readers"]), OBSERVER_NAME)))})
    params = log_dir / "params.yaml"
    params.write_text(yaml.safe_dump(cfg.as_params_tree(), sort_keys=False))
    recorder = bag is not None and recorder_available()
    timeout_s = timeout_s or 60.0 + 30.0 * float(cfg["scenario.duration_s"])
    processes = LAYOUTS[layout]
    host = {n: p for p, nodes in processes.items() for n in nodes}
    plant_proc = host["kiro_plant"]
    procs: dict[str, subprocess.Popen] = {}
    grace = {name: graph_grace_s(len(nodes)) for name, nodes in processes.items()}  # the nodes' own teardown bound
    teardown: dict[str, dict] = {}
    ros_args = ["--params-file", str(params)]
    t0 = time.perf_counter()
    with contextlib.nullcontext(domain) if domain is not None else claim_domain() as domain_id:
        env = graph_env(domain_id, transport)
        mask = rt.block_guard_signal()  # the observer's middleware threads inherit it (rt.apply's guard thread)
        try:
            observer = GraphObserver(domain_id)  # first: the nodes wait for its reader (graph.status_readers)
            # kiro run's statuses (injections) must reach a recorder beside a FIFO graph: this process runs the
            # run at the recorder's priority (it blocks in observer.spin between passes), and normally after it
            rt.apply(launcher_priority(cfg))
            if recorder:
                spec = graph.RECORDER
                own = {**graph.node_parameters(spec, str(Path(bag).resolve())), **recorder_rt(cfg)}
                files = [params, log_dir / f"{spec.name}.yaml"]  # a params file, not -p: a value is never
                files[-1].write_text(yaml.safe_dump({spec.name: {"ros__parameters": own}}))  # re-typed (1.mcap)
                procs[spec.name] = start(spec.module, [a for f in files for a in ("--params-file", str(f))], env,
                                         log_dir / f"{spec.name}.log")
            if foxglove is not None:
                procs[FOXGLOVE] = start(FOXGLOVE_MODULE, foxglove, env, log_dir / f"{FOXGLOVE}.log")
            for name in processes:
                procs[name] = start_process(name, layout, ros_args, env, log_dir / f"{name}.log")
            plant = procs[plant_proc]
            while plant.poll() is None:
                t_step = observer.stepping_at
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
                    observer.publish(t, f"{kind} {node}")
                    done.append({"kind": kind, "node": node, "at_s": at, "done_s": t})
                dead = [n for n, p in procs.items() if n != plant_proc and n not in killed and p.poll() is not None]
                if dead:
                    raise RuntimeError(f"{dead[0]} exited early (code {procs[dead[0]].returncode}):\n"
                                       + tail(log_dir / f"{dead[0]}.log"))
                if time.perf_counter() - t0 > timeout_s:
                    if observer.stepping_at is None:  # never started: say what the nodes still wait for
                        waits = [f"{n} {m}" for n, m in observer.waiting.items()]
                        raise RuntimeError(f"the graph did not start within {timeout_s:.0f} s: "
                                           + ("; ".join(waits) if waits else "no node said why")
                                           + f" (graph.extra_subscribers = {cfg['graph.extra_subscribers']} "
                                           "subscribers besides the graph's own must join)")
                    raise RuntimeError(f"run did not end within {timeout_s:.0f} s")
                observer.spin(0.05)
                if progress is not None:
                    progress(observer)
            if progress is not None:
                progress(observer, finished=True)
            if plant.returncode not in (0, -signal.SIGKILL) or (plant.returncode and plant_proc not in killed):
                raise RuntimeError(f"{plant_proc} exited with code {plant.returncode}:\n"
                                   + tail(log_dir / f"{plant_proc}.log"))
            # the nodes downstream of the plant publish their last period after the plant's exit
            running = [n for proc, nodes in processes.items() if proc not in killed | {plant_proc} for n in nodes]
            observer.wait_done(running, DONE_TIMEOUT_S)
        finally:
            # graph nodes first: they wait for the (still running) recorder to acknowledge their last samples
            idle = (lambda: observer.spin(0.02)) if observer is not None else (lambda: time.sleep(0.02))
            teardown.update(stop({n: p for n, p in procs.items() if n != "kiro_recorder"}, grace, idle=idle))
            for name, how in stop(procs, idle=idle).items():
                teardown.setdefault(name, how)
            rt.release()
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)  # the caller's mask back (a test runner, a script)
            if observer is not None:
                # a process that exited by itself or on SIGINT sent its nodes' final timing: take it all; so may
                # have one that outlived its grace (its teardown slow after its final status: cli/run.py)
                exited = [n for proc, nodes in processes.items() if (p := procs.get(proc)) is not None
                          and (p.returncode == 0 or teardown.get(proc, {}).get("signal", "SIGINT") != "SIGINT")
                          for n in nodes]
                observer.wait(lambda: set(exited) <= set(observer.timing), FINAL_TIMING_WAIT_S)
                found, finals = observer.timing, observer.final
                observer.close()
    timing = {n: found.get(n) for n in NODES}
    if foxglove is not None:
        timing[FOXGLOVE] = found.get(FOXGLOVE)
    return {"timing": timing, "returncodes": {n: p.returncode for n, p in procs.items()},
            "recorder": recorder, "recorder_final": finals.get(RECORDER_FINAL) if recorder else None,
            "injections": done, "layout": layout, "processes": {p: list(n) for p, n in processes.items()},
            "plant_process": plant_proc, "teardown": teardown, "wall_time_total_s": round(time.perf_counter() - t0, 3)}


def run_report(result: dict) -> dict:
    """The layout and the real-time settings each process was granted (the recorder's too). What the recorder
    lost is the summary's ``recorded_samples`` / ``lost_samples``, from the bag (cli/run.py)."""
    out: dict = {"layout": result["layout"], "processes": result["processes"]}
    granted = {}
    for proc, nodes in result["processes"].items():
        t = next((result["timing"].get(n) for n in nodes if result["timing"].get(n)), None)
        granted[proc] = t.get("rt") if t else None
    if result.get("recorder"):
        granted[graph.RECORDER.name] = (result.get("recorder_final") or {}).get("rt")
    out["rt"] = granted
    return out


def graph_overrides(overrides: dict, controller: str, mode: str, recorded: bool) -> dict:
    """The overrides of one graph run (:func:`kiro_hydraulic.graph.run_overrides`, the scenario given apart)."""
    return graph.run_overrides(None, controller, mode, recorded, overrides)

