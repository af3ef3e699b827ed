"""The processes of a graph run: which module hosts which node, start one (its own process group, killed
with its parent), stop them all (SIGINT, then SIGTERM, then SIGKILL)."""

from __future__ import annotations

import contextlib
import ctypes
import importlib.util
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from kiro_hydraulic import graph, rt

NODES = tuple(s.name for s in graph.GRAPH)
MODULES = {s.name: s.module for s in graph.graph_nodes(recorded=True)}
RECORDER_MODULE = graph.RECORDER.module
CONTAINER_MODULE = graph.CONTAINER_MODULE
LAYOUTS = graph.LAYOUTS
FOXGLOVE_MODULE = "kiro_hydraulic.nodes.foxglove_node"


def recorder_available() -> bool:
    return importlib.util.find_spec(RECORDER_MODULE) is not None


def _die_with_parent() -> None:
    with contextlib.suppress(Exception):
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


def start(module: str, ros_args: list[str], env: dict, log: Path, args: tuple[str, ...] = (),
          rt_start=None) -> subprocess.Popen:
    """``python -m module [args] --ros-args ...`` (the entry point of the executable of the same name).
    ``rt_start``: :func:`startup_priority` of the process, which then starts at its real-time priority."""
    out = open(log, "w")  # noqa: SIM115 - closed by the child's exit / stop()

    def before_exec() -> None:
        _die_with_parent()
        if rt_start is not None:
            rt_start()
    return subprocess.Popen([sys.executable, "-m", module, *args, "--ros-args", *ros_args], env=env, stdout=out,
                            stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True,
                            preexec_fn=before_exec)


def launcher_priority(cfg) -> dict:
    """What kiro run's own process asks for during a run (:func:`rt.apply`): the recorder's priority in a
    realtime run with rt.enabled, no locked memory (the caller may be a test runner), {} otherwise. Its
    hard limit (``kill_ms``) is the children's start-up one: they inherit it and cannot raise it."""
    if cfg["graph.mode"] != "realtime" or not cfg["rt.enabled"] or int(cfg["rt.priority_recorder"]) <= 0:
        return {}
    return {"policy": cfg["rt.policy"], "priority": int(cfg["rt.priority_recorder"]), "cpus": None,
            "lock_memory": False, "guard_ms": float(cfg["rt.guard_ms"]),
            "kill_ms": float(cfg["rt.startup_guard_s"]) * 1e3 + 1000.0}


def startup_priority(cfg, nodes) -> object | None:
    """The ``rt_start`` of a process hosting ``nodes`` (names; the recorder: its rt.priority_recorder): None
    in lockstep, with rt.enabled false or without a priority (kiro_hydraulic/rt.py, "Start-up")."""
    if cfg["graph.mode"] != "realtime" or not cfg["rt.enabled"]:
        return None
    if list(nodes) == [graph.RECORDER.name]:
        want = {"policy": cfg["rt.policy"], "priority": int(cfg["rt.priority_recorder"])}
        want = want if want["priority"] > 0 else {}
    else:
        want = rt.wanted(cfg, nodes)
    return rt.enter_before_exec(want, float(cfg["rt.startup_guard_s"]))


def stop(procs: dict[str, subprocess.Popen], grace_s: float = 8.0, idle=lambda: time.sleep(0.02)) -> None:
    """SIGINT every live process, then SIGTERM after ``grace_s``, then SIGKILL; reap all. ``idle()`` runs
    while they exit (kiro run takes the nodes' final statuses meanwhile).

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
            idle()


def recorder_rt(cfg) -> dict:
    """The recorder's real-time parameters (it does not read the schema): rt.priority_recorder in realtime."""
    if cfg["graph.mode"] != "realtime" or not cfg["rt.enabled"]:
        return {}
    return {"rt_priority": int(cfg["rt.priority_recorder"]), "rt_policy": cfg["rt.policy"],
            "rt_lock_memory": bool(cfg["rt.lock_memory"]), "rt_guard_ms": float(cfg["rt.guard_ms"])}


def start_process(name: str, layout: str, ros_args: list[str], env: dict, log: Path, cfg=None) -> subprocess.Popen:
    """Process ``name`` of ``layout``: a node's own module, or a kiro_container hosting several; with ``cfg``
    it starts at its real-time priority (:func:`startup_priority`)."""
    nodes = LAYOUTS[layout][name]
    rt_start = startup_priority(cfg, nodes) if cfg is not None else None
    if len(nodes) == 1:
        return start(MODULES[nodes[0]], ros_args, env, log, rt_start=rt_start)
    return start(CONTAINER_MODULE, ros_args, env, log, nodes, rt_start=rt_start)


def tail(log: Path, n: int = 15) -> str:
    try:
        return "\n".join(log.read_text(errors="replace").splitlines()[-n:])
    except OSError:
        return ""

