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
    ``rt_start``: a ``preexec_fn`` such as :func:`rt.enter_before_exec` (None: the node starts at normal
    priority and applies its real-time settings once it is built)."""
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
    children start at normal priority (reset on fork); its hard limit (``kill_ms``) lets a child started
    with :func:`rt.enter_before_exec` take rt.STARTUP_GUARD_S, as a child cannot raise it."""
    if cfg["graph.mode"] != "realtime" or not cfg["rt.enabled"] or int(cfg["rt.priority_recorder"]) <= 0:
        return {}
    return {"policy": cfg["rt.policy"], "priority": int(cfg["rt.priority_recorder"]), "cpus": None,
            "lock_memory": False, "guard_ms": float(cfg["rt.guard_ms"]),
            "reset_on_fork": True, "kill_ms": rt.STARTUP_GUARD_S * 1e3 + 1000.0}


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


def start_process(name: str, layout: str, ros_args: list[str], env: dict, log: Path) -> subprocess.Popen:
    """Process ``name`` of ``layout``: a node's own module, or a kiro_container hosting several."""
    nodes = LAYOUTS[layout][name]
    if len(nodes) == 1:
        return start(MODULES[nodes[0]], ros_args, env, log)
    return start(CONTAINER_MODULE, ros_args, env, log, nodes)


def tail(log: Path, n: int = 15) -> str:
    try:
        return "\n".join(log.read_text(errors="replace").splitlines()[-n:])
    except OSError:
        return ""

