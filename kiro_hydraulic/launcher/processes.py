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


STOP_GRACE_S = 8.0
"""[s] The SIGINT grace of a process that is no graph node (the recorder, the Foxglove bridge): then SIGTERM."""
STOP_MARGIN_S = 2.0
"""[s] A graph process's SIGINT grace beyond its own teardown bound (:func:`graph_grace_s`): its loops' last pass."""
KILL_WAIT_S = 2.0
"""[s] How long a process has after SIGTERM before SIGKILL, and after SIGKILL before it is given up on."""


def graph_grace_s(n_nodes: int) -> float:
    """[s] The SIGINT grace of a process hosting ``n_nodes`` graph nodes: the teardown each of them may take by
    its own bound (``graph.exit_deadline_s``: its wait for its readers' acknowledgements, which a
    reader gone without a goodbye makes it spend in full, plus rclpy's and DDS's shutdown) and
    :data:`STOP_MARGIN_S`. A hung teardown is thus ended by the process's own bound (every thread's stack in
    its log, exit 1), not cut short by kiro run's SIGTERM; and a slow one is let finish."""
    from kiro_hydraulic.graph import exit_deadline_s

    return exit_deadline_s(n_nodes) + STOP_MARGIN_S


def stop(procs: dict[str, subprocess.Popen], grace_s: float | dict[str, float] = STOP_GRACE_S,
         idle=lambda: time.sleep(0.02)) -> dict[str, dict]:
    """SIGINT every live process; SIGTERM each one still alive after its grace (``grace_s``, or
    ``grace_s[name]``, :data:`STOP_GRACE_S` for a name not in it), SIGKILL :data:`KILL_WAIT_S` later; reap all.
    ``idle()`` runs while they exit (kiro run takes the nodes' final statuses meanwhile).

    Returns, per process that was alive at the SIGINT, ``exit_s`` (from the SIGINT to its exit; None if it
    outlived its SIGKILL by :data:`KILL_WAIT_S`) and ``signal``, the last one sent to it before it exited:
    ``"SIGINT"`` for a clean stop, ``"SIGTERM"`` / ``"SIGKILL"`` if it outlived its grace. A node process
    ends with -15 only when SIGTERM comes after its Python teardown is over (the interpreter restores the
    default handlers as it finalizes, where rclpy's and DDS's objects go): before, its handler takes it."""
    t0 = time.monotonic()
    alive = {n: p for n, p in procs.items() if p.poll() is None}
    sent: dict[str, signal.Signals] = {}
    deadline: dict[str, float] = {}

    def send(name: str, sig: signal.Signals, wait: float) -> None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(alive[name].pid, sig)
        sent[name], deadline[name] = sig, time.monotonic() + wait

    for name in alive:
        send(name, signal.SIGINT, grace_s.get(name, STOP_GRACE_S) if isinstance(grace_s, dict) else grace_s)
    out: dict[str, dict] = {}
    while True:
        now = time.monotonic()
        for name, p in alive.items():
            if name in out:
                continue
            if p.poll() is not None:
                out[name] = {"exit_s": round(now - t0, 3), "signal": sent[name].name}
            elif now >= deadline[name]:
                if sent[name] == signal.SIGKILL:
                    out[name] = {"exit_s": None, "signal": "SIGKILL"}
                else:
                    send(name, signal.SIGTERM if sent[name] == signal.SIGINT else signal.SIGKILL, KILL_WAIT_S)
        if len(out) == len(alive):
            return out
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

