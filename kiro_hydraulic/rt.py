"""Real-time process settings of a node process: scheduling policy and priority, CPU, locked memory, a guard.

A deployment runs the 1 kHz loops the way ros2_control does: the robot I/O (kiro_plant) and the inner
loop (kiro_controller) at the highest real-time priority, the estimator and the outer loop next, the
recorder and tools at normal priority. The settings are the ``rt.*`` parameters of the schema
(kiro_hydraulic/config.py) and apply only in ``graph.mode`` realtime with ``rt.enabled``; lockstep
runs are never changed. A process hosting several nodes (kiro_container) gets the highest priority of
its nodes (one loop thread serves them all) and the union of their CPUs.

Which threads (``rt.threads``, by the name Fast DDS gives each, :func:`thread_kind`): ``all`` (the
default) changes every thread of the process. ``data`` puts only the loop (the main thread) and the
middleware threads of the data path at the policy and priority -- the event thread (``dds.ev``:
heartbeats, acknowledgements, repairs), the shared-memory watchdog and the reception threads of the
user-data ports -- and leaves discovery at normal scheduling (the reception threads of the metatraffic
ports, the asynchronous builtin writer ``dds.asyn``, rmw's graph listener). Measured, ``data`` is worse:
at a participant's join the loops stalled 22-52 ms in two of three runs (0 with ``all``), a priority
inversion -- the data path waits on locks the starved discovery threads hold (bench/bench_join_stall.py,
docs/decisions/0024). Threads created later inherit the setting of the thread that creates them.

When the OS refuses (no root, no ``RLIMIT_RTPRIO``, no ``CAP_IPC_LOCK``), the node says so once (WARN
``<node>: realtime`` on /diagnostics, :func:`status`) and runs on with what it got.

Guard: the loops block in the wait set between periods, so a real-time thread that runs for
``rt.guard_ms`` without blocking is a runaway (a bug, a busy-wait, a middleware thread under a flood).
``RLIMIT_RTTIME`` makes the kernel count exactly that (CPU time at real-time priority since the thread
last blocked) and send SIGXCPU at the soft limit; the guard then demotes every thread of the process to
SCHED_OTHER and the node reports it (ERROR on /diagnostics). The hard limit, 1 s later, kills the
process; the kernel's RT throttling (95 % per second) is the last resort behind that.

Who takes SIGXCPU: a guard thread one priority above the loops, blocked in ``sigwait``. A Python signal
handler would run only in the main thread, and a main thread queued behind a same-priority SCHED_FIFO
runaway on its CPU does not run before the hard limit (``bench/bench_rt_guard_starvation.py``: killed
3 of 3 times; decision 0020). ``sigwait`` takes the signal only if no thread has it unblocked, so a
process calls :func:`block_guard_signal` before it starts any thread (before ``rclpy.init``: the
middleware's threads inherit the mask). When some thread does not block it (a caller that did not),
:func:`apply` falls back to the handler and says so (``guard_by`` in the summary). The guard thread
needs the GIL to demote, which a runaway that does not release it keeps for at most Python's switch
interval (5 ms).

Start-up: a node applies its settings once it is built (imports and the build run ~1.5 s of CPU
without blocking, which the loop guard would take for a runaway), so it starts at normal priority.
:func:`enter_before_exec` starts a helper process (the hostile-input test's publisher) at real-time
priority from its first instruction, under ``STARTUP_GUARD_S`` (decision 0010, "Restarts and start-up",
says why kiro run does not start its nodes this way).
"""

from __future__ import annotations

import contextlib
import ctypes
import gc
import os
import resource
import signal
import threading
import time
from dataclasses import dataclass, field

from kiro_hydraulic.graph import GRAPH

ROLES = {s.name: s.rt_role for s in GRAPH if s.rt_role is not None}
"""The real-time role of each graph node (its ``rt.priority_<role>``, ``rt.cpu_<role>``; ``graph.GRAPH``); others:
none."""
POLICIES = {"fifo": os.SCHED_FIFO, "rr": os.SCHED_RR}
MCL_CURRENT, MCL_FUTURE = 1, 2
STARTUP_GUARD_S = 10.0
"""CPU time [s] a process started by :func:`enter_before_exec` may run without blocking (then killed)."""


@dataclass
class Granted:
    """What the process asked for and got; ``refused``: one line per setting the OS refused."""

    asked: dict = field(default_factory=dict)
    policy: str = "other"
    priority: int = 0
    cpus: list[int] | None = None
    memory_locked: bool = False
    guard_ms: float | None = None
    guard_by: str | None = None
    """Who demotes on SIGXCPU: ``"thread"`` (the guard thread) or ``"handler"`` (the main thread's handler)."""
    refused: list[str] = field(default_factory=list)
    demoted: bool = False
    threads: str | None = None
    """Which threads got the policy (``rt.threads``): ``data`` or ``all``."""

    def summary(self) -> dict:
        out = {"policy": self.policy, "priority": self.priority, "cpus": self.cpus,
               "memory_locked": self.memory_locked, "guard_ms": self.guard_ms, "guard_by": self.guard_by,
               "threads": self.threads}
        if self.refused:
            out["refused"] = list(self.refused)
        if self.demoted:
            out["demoted"] = True
        return out


def freeze_heap() -> None:
    """Before a loop starts: collect once, then move every object alive (modules, models, rclpy) out of
    the cyclic collector's reach (``gc.freeze``). A full collection over a node's start-up heap takes
    ~26 ms here (0.002 ms after the freeze), and Python runs one every few seconds of allocation, each a
    stall of a 1 kHz loop. Afterwards a collection scans only what the loop allocated. (The graph's
    40-80 ms period maxima are not the collector's alone: they stayed, decision 0016.)"""
    gc.collect()
    gc.freeze()


def wanted(cfg, names) -> dict:
    """The settings a process hosting the nodes ``names`` asks for ({} when none: lockstep, disabled, no role)."""
    if cfg["graph.mode"] != "realtime" or not cfg["rt.enabled"]:
        return {}
    roles = {ROLES[n] for n in names if n in ROLES}
    prio = max((int(cfg[f"rt.priority_{r}"]) for r in roles), default=0)
    if not prio:
        return {}
    cpus = sorted({int(cfg[f"rt.cpu_{r}"]) for r in roles} - {-1})
    pinned_all = all(int(cfg[f"rt.cpu_{r}"]) >= 0 for r in roles)
    return {"policy": cfg["rt.policy"], "priority": prio, "cpus": cpus if pinned_all else None,
            "lock_memory": bool(cfg["rt.lock_memory"]), "guard_ms": float(cfg["rt.guard_ms"]),
            "threads": cfg["rt.threads"]}


def enter_before_exec(want: dict, startup_guard_s: float):
    """A ``preexec_fn`` for a node process that will ask for ``want`` (:func:`wanted`): its policy and
    priority from the first instruction, guarded by ``RLIMIT_RTTIME`` at ``startup_guard_s`` [s] of CPU
    without blocking (killed beyond it: no handler runs before exec). None when ``want`` is empty."""
    if not want:
        return None
    policy, prio = POLICIES[want["policy"]], int(want["priority"])
    soft_us = int(startup_guard_s * 1e6)

    def enter() -> None:
        try:  # the guard first: never at real-time priority unguarded
            resource.setrlimit(resource.RLIMIT_RTTIME, (soft_us, soft_us + 1_000_000))
            os.sched_setscheduler(0, policy, os.sched_param(prio))
        except (OSError, ValueError):  # refused (e.g. a hard limit below it, inherited from kiro run): normal
            with contextlib.suppress(OSError):  # priority, not the parent's policy under its tighter guard;
                os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))  # apply() reports the refusal
    return enter


DDS_PORT_BASE, DDS_DOMAIN_GAIN = 7400, 250
"""Fast DDS's well-known ports: PB + DG x domain + offset; even offsets (0, 10 + 2i) carry metatraffic (discovery),
odd ones (1, 11 + 2i) user data (the RTPS specification's d0..d3 with PG = 2)."""


def thread_kind(tid: int, name: str, domain: int, main_tid: int) -> str:
    """``loop``, ``data`` (the middleware's data path), ``discovery`` or ``other``, from the thread's name
    (Fast DDS 2.14 names its threads ``dds.<kind>.<...>``; see the module docstring)."""
    if tid == main_tid:
        return "loop"
    if not name.startswith("dds."):
        return "other"
    kind, _, rest = name[4:].partition(".")
    if kind == "ev" or rest == "wdog":
        return "data"
    if kind in ("udp", "shm", "tcp") and rest.isdigit():
        offset = int(rest) - DDS_PORT_BASE - DDS_DOMAIN_GAIN * domain
        return "discovery" if 0 <= offset and offset % 2 == 0 else "data"
    return "discovery"


def _thread_name(tid: int) -> str:
    try:
        with open(f"/proc/self/task/{tid}/comm") as f:
            return f.read().strip()
    except OSError:
        return ""


def _realtime_threads(which: str) -> list[int]:
    """The threads :func:`apply` gives the real-time policy: every one (``all``) or the loop and data path
    (``data``)."""
    tids = _threads()
    if which == "all":
        return tids
    try:
        domain = int(os.environ.get("ROS_DOMAIN_ID", "0") or 0)
    except ValueError:
        domain = 0
    main = threading.main_thread().native_id
    return [t for t in tids if thread_kind(t, _thread_name(t), domain, main) in ("loop", "data")]


def _threads() -> list[int]:
    try:
        return [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        return [0]


_STATE: dict = {}


def _demote(_signum=None, _frame=None) -> None:
    """SIGXCPU: a thread has run at real-time priority for rt.guard_ms without blocking: normal scheduling."""
    for tid in _threads():
        try:
            os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            pass
    g = _STATE.get("granted")
    if g is not None:
        g.demoted = True


def block_guard_signal() -> set:
    """Block SIGXCPU in the calling thread and so in every thread it starts from now on (the mask is
    inherited, across exec too): call it first in a process that will :func:`apply` real-time settings,
    before any thread exists, so that the guard thread alone takes the guard's signal. Harmless in a
    process that never applies any (a blocked SIGXCPU of ``RLIMIT_CPU`` is followed by the kernel's
    SIGKILL at the hard limit, as an unhandled one is). Returns the previous mask, for a caller that
    restores it (``signal.pthread_sigmask(signal.SIG_SETMASK, previous)``) after :func:`release`."""
    return signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGXCPU})


def _every_thread_blocks(signum: int) -> bool:
    """Whether every thread of this process has ``signum`` blocked (``SigBlk`` of /proc/self/task/*/status)."""
    bit = 1 << (signum - 1)
    try:
        for tid in os.listdir("/proc/self/task"):
            with open(f"/proc/self/task/{tid}/status") as f:
                masks = [line.split()[1] for line in f if line.startswith("SigBlk:")]
            if not masks or not int(masks[0], 16) & bit:
                return False
    except (OSError, ValueError):
        return False
    return True


def _guard_thread() -> None:
    """The guard: waits for SIGXCPU and demotes the process."""
    while True:
        signal.sigwait({signal.SIGXCPU})
        _demote()


def _raise_guard_thread(policy: int, priority: int) -> bool:
    """Start the guard thread once per process and put it one priority above the loops (so that it preempts
    a runaway on its CPU; it keeps the loops' priority if a higher one is refused). False, and no thread, if
    SIGXCPU is not blocked in every thread (the signal would not reach ``sigwait``)."""
    t = _STATE.get("guard_thread")
    if t is None:
        if not _every_thread_blocks(signal.SIGXCPU):
            return False
        t = threading.Thread(target=_guard_thread, name="rt-guard", daemon=True)
        t.start()  # inherits the caller's policy, priority and CPUs
        _STATE["guard_thread"] = t
    with contextlib.suppress(OSError):
        os.sched_setscheduler(t.native_id, policy, os.sched_param(min(priority + 1,
                                                                        os.sched_get_priority_max(policy))))
    return True


def release() -> None:
    """Back to normal scheduling, guard off (the end of the run: Python's teardown runs long without
    blocking, and it restores the default SIGXCPU action, which would kill the process)."""
    if _STATE.get("granted") is None:
        return
    demoted = _STATE["granted"].demoted
    _demote()
    _STATE["granted"].demoted = demoted
    hard = resource.getrlimit(resource.RLIMIT_RTTIME)[1]
    for limit in (resource.RLIM_INFINITY, hard):  # raising the hard limit needs CAP_SYS_RESOURCE
        with contextlib.suppress(OSError, ValueError):
            resource.setrlimit(resource.RLIMIT_RTTIME, (limit, limit))
            break


def apply(want: dict) -> Granted:
    """Apply ``want`` (:func:`wanted`) to every thread of this process; never raises."""
    g = Granted(asked=dict(want))
    if not want:
        return g
    prio, policy = want["priority"], POLICIES[want["policy"]]
    if want.get("reset_on_fork"):  # children start at normal priority (they apply their own settings)
        policy |= os.SCHED_RESET_ON_FORK
    if want.get("cpus"):
        try:
            for tid in _threads():
                os.sched_setaffinity(tid, want["cpus"])
            g.cpus = sorted(os.sched_getaffinity(0))
        except OSError as err:
            g.refused.append(f"CPU affinity {want['cpus']}: {err.strerror}")
    if want.get("lock_memory"):
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.mlockall(MCL_CURRENT | MCL_FUTURE) == 0:
            g.memory_locked = True
        else:
            g.refused.append(f"mlockall: {os.strerror(ctypes.get_errno())}")
    soft_us = int(want["guard_ms"] * 1e3)
    if os.sched_getscheduler(0) in POLICIES.values():
        time.sleep(0.001)  # started at real-time priority (enter_before_exec): block once, so the kernel's
        # count of CPU time without blocking starts again before the limit drops to the loop guard
    try:  # before the policy: a thread must never run at real-time priority unguarded
        signal.signal(signal.SIGXCPU, _demote)  # the fallback, for a thread that has SIGXCPU unblocked
        kill_us = int(want.get("kill_ms", want["guard_ms"] + 1000.0) * 1e3)
        resource.setrlimit(resource.RLIMIT_RTTIME, (soft_us, kill_us))
        g.guard_ms = want["guard_ms"]
    except (OSError, ValueError) as err:
        g.refused.append(f"RLIMIT_RTTIME guard: {err}: no real-time priority without it")
        return g
    try:
        for tid in _realtime_threads(want.get("threads", "all")):
            os.sched_setscheduler(tid, policy, os.sched_param(prio))
        g.policy, g.priority = want["policy"], prio
        g.threads = want.get("threads", "all")
        g.guard_by = "thread" if _raise_guard_thread(POLICIES[want["policy"]], prio) else "handler"
    except OSError as err:
        _demote()
        g.refused.append(f"SCHED_{want['policy'].upper()} priority {prio}: {err.strerror}")
    _STATE["granted"] = g
    return g


def status(name: str, g: Granted):
    """The /diagnostics status of what was granted: OK, WARN if the OS refused a setting, ERROR once demoted."""
    values = [(k, str(v)) for k, v in g.summary().items() if k != "refused"]
    if g.demoted:
        return (2, f"{name}: realtime", f"ran {g.guard_ms:g} ms at real-time priority without blocking: demoted "
                "to normal scheduling", "kiro", values)
    if g.refused:
        return (1, f"{name}: realtime", "refused by the OS, running on without: " + "; ".join(g.refused), "kiro",
                values)
    if not g.asked:
        return (0, f"{name}: realtime", "normal scheduling", "kiro", values)
    what = f"SCHED_{g.policy.upper()} priority {g.priority}" + (f", CPUs {g.cpus}" if g.cpus else "") + \
        (", memory locked" if g.memory_locked else "")
    return (0, f"{name}: realtime", what, "kiro", values)
