"""kiro_controller's input handling, ROS-free: when the law runs, and on which samples. One class per clock mode.

Both take joint_states, chamber_pressures, wrench, joint_states_estimated and joint_reference (the bytes, and the
DDS sample info's ``source_timestamp``) through the host's :class:`~kiro_hydraulic.runtime.inputs.InputGuard` and
call ``host.compute(q, src_ns, p, wrench, z1, r)`` for a period; the host (:class:`ControllerHost`: kiro_controller,
nodes/controller_node.py, or a test) owns the wire, the law's policy (``host.sup``,
:class:`~kiro_hydraulic.runtime.controller.ControllerSupervisor`) and the reports:

* :class:`LockstepInputs`: keyed by stamp; period k is computed as soon as all five of its inputs are in
  (its chamber_pressures are the first sent after its joint_states, by DDS source time). A malformed input
  stamped with the awaited period stands in with the last good value; a period that can no longer complete
  is skipped; a missing estimator is bridged by backward differences (controller_node's docstring);
* :class:`RealtimeInputs`: the newest sample of each input; the node's own 1 kHz schedule on the steady
  clock takes the inputs queued since the last tick (they are polled, not in the wait set) and runs the
  law on them (missed ticks are counted and skipped), after a staleness check.
"""

from __future__ import annotations

import itertools
import time
from collections import deque
from typing import Protocol

import numpy as np

from kiro_hydraulic import topics as T
from kiro_hydraulic.runtime import inputs

MAX_PENDING = 2000
"""Lockstep: periods kept per input while the awaited one cannot complete (a dead node upstream)."""
SKIP_SCAN = 50
"""Lockstep: how many periods below the newest reference/estimate a skip looks at for a complete one."""
STALE_S = 0.1
"""Realtime: newest joint_states older than this [s] means the plant has stopped; the timer idles."""


class ControllerHost(Protocol):
    """What the input handling needs of its node: the checks, the law, the timing, the reports."""

    name: str
    cfg: object  # the parameter schema's values (``graph.estimate_fallback_s``, ``graph.input_timeout_s``)
    dt: float  # [s]
    dt_ns: int
    t_ns: int  # the period being computed [ns] (set here)
    guard: inputs.InputGuard
    sup: object  # ControllerSupervisor: ``reset()`` when stale inputs are fresh again
    stats: object  # nodes/stats.py TimingStats: ``tick(now_s)``, ``missed``

    def compute(self, q, src_ns: int, p, w, z1, r) -> None:
        """The law on one period's inputs; the command sent."""

    def publish_u(self, u: np.ndarray, src_ns: int) -> None:
        """Send the command ``u`` [V] for period ``t_ns``."""

    def report_status(self, level: int, name: str, message: str, values: list) -> None:
        """One status on /diagnostics (and the log)."""

    def housekeeping(self) -> None:
        """The node's periodic reports."""

    def poll(self) -> None:
        """Take every input queued since the last poll (realtime: they are not in the wait set)."""


class ControllerInputs:
    """What both modes share: the checked inputs, per topic, and the handlers the node subscribes.
    ``clock``: the monotonic clock [s] of the timeouts (``time.monotonic``; a test's own)."""

    def __init__(self, node: ControllerHost, clock=time.monotonic):
        self.node = node
        self.clock = clock
        self.guard = node.guard
        self.dt, self.dt_ns = node.dt, node.dt_ns
        self.q: dict[int, tuple[np.ndarray, int]] = {}  # stamp -> (angles, DDS source time [ns])
        self.w: dict[int, np.ndarray] = {}
        self.z: dict[int, np.ndarray] = {}
        self.r: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        # (DDS source time [ns], pressures); unstamped: a period's are the first sent after its joint_states
        self.p: deque[tuple[int, tuple[np.ndarray, np.ndarray]]] = deque(maxlen=MAX_PENDING)
        self.p_wall = 0.0  # monotonic time the newest pressures arrived [s]
        self.p_good: tuple[np.ndarray, np.ndarray] | None = None  # the last plausible (P1, P2) [Pa]
        self.good: dict[str, object] = {}  # last good value per stamped input

    # --- handlers (bytes, info) --------------------------------------------------------------------
    def on_joint_states(self, buf: bytes, info) -> None:
        got = self._take(T.JOINT_STATES, self.q, buf)
        if got is not None:
            self.put(T.JOINT_STATES, self.q, got[0], (got[1], info["source_timestamp"]))

    def on_pressures(self, buf: bytes, info) -> None:
        got = self.guard.check(T.CHAMBER_PRESSURES, buf)
        if got is None:  # a sensor fault stands in for its period with the last good pressures; malformed: dropped
            if not isinstance(self.guard.bad, inputs.Implausible) or self.p_good is None:
                return
            self.guard.note(T.CHAMBER_PRESSURES, "held")
            p = self.p_good
        else:
            p = got[1:]  # (P1, P2)
        self.p_good = p
        self.put_pressures(info["source_timestamp"], p)
        self.p_wall = self.clock()
        self.arrived()

    def on_wrench(self, buf: bytes, _info) -> None:
        got = self._take(T.WRENCH, self.w, buf)
        if got is not None:
            self.put(T.WRENCH, self.w, *got)

    def on_estimate(self, buf: bytes, _info) -> None:
        got = self._take(T.ESTIMATED, self.z, buf)
        if got is not None:
            self.estimate_arrived(got[0])
            self.put(T.ESTIMATED, self.z, got[0], got[2])

    def on_reference(self, buf: bytes, _info) -> None:
        got = self._take(T.JOINT_REFERENCE, self.r, buf)
        if got is not None:
            self.put(T.JOINT_REFERENCE, self.r, got[0], tuple(got[1:]))

    def _take(self, topic: str, store: dict, buf: bytes):
        got = self.guard.check(topic, buf)
        if got is None:
            self.bad(topic, store)
        return got

    # --- what the modes decide ---------------------------------------------------------------------
    def put(self, topic: str, store: dict, ns: int, value) -> None:
        raise NotImplementedError

    def put_pressures(self, src_ns: int, p: tuple[np.ndarray, np.ndarray]) -> None:
        raise NotImplementedError

    def bad(self, topic: str, store: dict) -> None:
        """A malformed sample of ``topic`` was dropped."""

    def arrived(self) -> None:
        """A sample went in."""

    def estimate_arrived(self, ns: int) -> None:
        """An estimate stamped ``ns`` is in."""

    def timeout(self) -> float:
        """The longest the node's wait set may block [s]."""
        raise NotImplementedError

    def after_pass(self) -> None:
        """After every pass of the wait set."""
        raise NotImplementedError


class LockstepInputs(ControllerInputs):
    """Period k is computed once all of its inputs are in (see the module docstring)."""

    def __init__(self, node: ControllerHost, clock=time.monotonic):
        super().__init__(node, clock)
        self.k = 0  # the awaited period
        self.fallback_s = float(node.cfg["graph.estimate_fallback_s"])
        self.no_estimate = False  # running on backward differences (estimator missing)
        self.waiting_since: float | None = None  # when the awaited period lacked only z [monotonic s]
        self.q_prev: np.ndarray | None = None  # angles of the last computed period [rad]

    def put(self, topic: str, store: dict, ns: int, value) -> None:
        if ns < self.k * self.dt_ns:  # a period already computed (its input was held)
            return
        if len(store) >= MAX_PENDING:  # a missing input (dead node): keep the newest half
            _replace(store, list(itertools.islice(store.items(), MAX_PENDING // 2, None)))
        store[ns] = value
        self.good[topic] = value
        self.try_step()

    def put_pressures(self, src_ns: int, p: np.ndarray) -> None:
        self.p.append((src_ns, p))

    def arrived(self) -> None:
        self.try_step()

    def bad(self, topic: str, store: dict) -> None:
        """A malformed input stamped with the awaited period -> that period uses the last good value."""
        ns = self.guard.bad.stamp_ns
        if ns == self.k * self.dt_ns and ns not in store and topic in self.good:
            store[ns] = self.good[topic]
            self.guard.note(topic, "held")
            self.try_step()

    def estimate_arrived(self, ns: int) -> None:
        if self.no_estimate and ns >= (self.k - 1) * self.dt_ns:
            self.no_estimate = False
            step = ns // self.dt_ns
            self.node.report_status(0, f"{self.node.name}: estimate", f"estimates back at step {step}", [])

    def try_step(self) -> None:
        """Compute the awaited period once all its inputs are in (the newest complete one, if the awaited one
        has been overtaken: see :meth:`skip_ahead`)."""
        self.skip_ahead()
        ns = self.k * self.dt_ns
        if not self.complete(ns, with_estimate=False):
            return
        if ns not in self.z and not self.no_estimate:
            self.waiting_since = self.waiting_since or self.clock()
            return
        self.node.stats.tick(self.clock())
        (q, src), w, r = self.q.pop(ns), self.w.pop(ns), self.r.pop(ns)
        z1 = self.z.pop(ns) if ns in self.z else self.backward_difference(q)
        self.node.t_ns = ns
        while self.p[0][0] < src:  # sent before this period's joint_states: earlier periods'
            self.p.popleft()
        self.node.compute(q, src, self.p.popleft()[1], w, z1, r)
        self.q_prev, self.waiting_since = q, None
        self.k += 1

    def complete(self, ns: int, with_estimate: bool = True) -> bool:
        """Every input of period ``ns`` is in (the estimate too, unless running without it)."""
        return (ns in self.q and ns in self.w and ns in self.r and self.has_pressures(self.q[ns][1])
                and (not with_estimate or self.no_estimate or ns in self.z))

    def has_pressures(self, src_ns: int) -> bool:
        """Pressures sent at or after ``src_ns`` (a joint_states' source time) are in: the plant sends each
        period's joint_states, then its chamber_pressures, from one thread."""
        return bool(self.p) and self.p[-1][0] >= src_ns

    def skip_ahead(self) -> None:
        """A period later than the awaited one is complete -> go on from the newest such period.

        Never in a running graph (the plant sends m_{k+1} only after u_k). It happens when the node
        (re)starts mid-run, or while the plant steps on with its valves tripped: the awaited period's
        messages were sent before this node's subscriptions matched, or a backlog is queued. The plant
        waits for the command of its current period, so working through the backlog would only delay it.
        """
        k_ns = self.k * self.dt_ns
        lagging = [self.r] if self.no_estimate else [self.r, self.z]  # the inputs computed by other nodes
        if not all(lagging):
            return
        top = min(next(reversed(store)) for store in lagging)  # stamps arrive in order: the newest candidate
        newest = next((ns for ns in range(top, max(k_ns, top - SKIP_SCAN * self.dt_ns), -self.dt_ns)
                       if self.complete(ns)), None)
        if newest is None:
            return
        for store in (self.q, self.w, self.r, self.z):
            _replace(store, [(ns, v) for ns, v in store.items() if ns >= newest])
        self.guard.note(T.JOINT_STATES, "periods skipped", (newest - k_ns) // self.dt_ns)
        self.k, self.waiting_since = newest // self.dt_ns, None

    def backward_difference(self, q: np.ndarray) -> np.ndarray:
        """Joint velocity [rad/s] from the angles of this and the last computed period."""
        return np.zeros(6) if self.q_prev is None else (q - self.q_prev) / self.dt

    def check_estimate_wait(self) -> None:
        """The awaited period has waited too long for its estimate only -> run without it."""
        if self.no_estimate or self.waiting_since is None or self.clock() - self.waiting_since < self.fallback_s:
            return
        self.no_estimate = True
        self.guard.note(T.ESTIMATED, "missing")
        msg = f"no estimate for step {self.k} within {self.fallback_s} s: backward-difference velocity"
        self.node.report_status(1, f"{self.node.name}: estimate", msg, [])
        self.try_step()

    def timeout(self) -> float:
        return 0.05

    def after_pass(self) -> None:
        """The estimate fallback."""
        self.node.housekeeping()
        self.check_estimate_wait()


class RealtimeInputs(ControllerInputs):
    """The law on the newest samples at the node's own 1 kHz ticks (see the module docstring)."""

    def __init__(self, node: ControllerHost, clock=time.monotonic):
        super().__init__(node, clock)
        self.input_timeout = float(node.cfg["graph.input_timeout_s"])
        self.stale: str | None = None  # the stale input, while the command is held at zero
        self.next_tick: float | None = None
        self.first_wait: float | None = None  # when the node began waiting for its first inputs
        self.missing_reported = False

    def put(self, topic: str, store: dict, ns: int, value) -> None:
        store.clear()
        store[ns] = value
        self.good[topic] = value

    def put_pressures(self, src_ns: int, p: np.ndarray) -> None:
        self.p.clear()
        self.p.append((src_ns, p))

    def timeout(self) -> float:
        if self.next_tick is None:
            return self.dt  # waiting for the first inputs, which are polled
        return max(0.0, self.next_tick - self.clock())

    def after_pass(self) -> None:
        """The 1 kHz tick, when due: take what arrived since the last one (the inputs are polled, not waited
        for: one wake-up per period), then the law on the newest data."""
        node = self.node
        now = self.clock()
        if self.next_tick is None or now >= self.next_tick:
            node.poll()
        if self.next_tick is None:
            if not (self.q and self.w and self.z and self.r and self.p):
                self.report_missing(now)
                node.housekeeping()
                return
            self.next_tick = now
        if now >= self.next_tick:
            late = int((now - self.next_tick) / self.dt)
            self.next_tick += (late + 1) * self.dt
            (q, src), = self.q.values()
            if (time.time_ns() - src) * 1e-9 > STALE_S:  # the plant has stopped (end of run): idle
                node.housekeeping()
                return
            node.stats.missed += late
            node.stats.tick(now)
            node.t_ns = next(iter(self.q))
            if self.check_fresh():
                (w,), (z1,), (r,) = self.w.values(), self.z.values(), self.r.values()
                node.compute(q, src, self.p[-1][1], w, z1, r)
            else:
                node.publish_u(np.zeros(6), src)
        node.housekeeping()

    def report_missing(self, now: float) -> None:
        """Before the first tick: say once (WARN) which inputs have not arrived after 2 s."""
        if self.missing_reported:
            return
        self.first_wait = self.first_wait or now
        if now - self.first_wait < 2.0:
            return
        self.missing_reported = True
        missing = [t for t, st in ((T.JOINT_STATES, self.q), (T.WRENCH, self.w), (T.ESTIMATED, self.z),
                                   (T.JOINT_REFERENCE, self.r), (T.CHAMBER_PRESSURES, self.p)) if not st]
        msg = f"no {', '.join(missing)} after 2 s: not started"
        self.node.report_status(1, f"{self.node.name}: inputs missing", msg, [])

    def check_fresh(self) -> bool:
        """All inputs recent? On a change: /diagnostics WARN (stale) / OK, and the law restarts.

        A topic in a sensor fault (its samples arrive, implausible: ERROR ``sensor fault``) is alive, not
        stale: the law runs on its last good value (the outer loop holds meanwhile)."""
        q_ns, lim = self.node.t_ns, int(self.input_timeout * 1e9)
        stale = None
        for topic, store in ((T.ESTIMATED, self.z), (T.WRENCH, self.w), (T.JOINT_REFERENCE, self.r)):
            age = q_ns - next(iter(store))
            if age > lim and topic not in self.guard.faults:
                stale = f"{topic} {age * 1e-6:.1f} ms behind joint_states"
                break
        if stale is None and self.clock() - self.p_wall > self.input_timeout:
            stale = f"{T.CHAMBER_PRESSURES} {(self.clock() - self.p_wall) * 1e3:.1f} ms old"
        name = self.node.name
        if (stale is None) != (self.stale is None):
            if stale is not None:
                self.guard.note(stale.split()[0], "stale")
                self.node.report_status(1, f"{name}: stale input", f"{stale}: zero valve command", [])
            else:
                self.node.sup.reset()
                self.node.report_status(0, f"{name}: stale input", "inputs fresh", [])
        self.stale = stale
        return stale is None


MODES = {"lockstep": LockstepInputs, "realtime": RealtimeInputs}
"""``graph.mode`` -> the input handling of kiro_controller."""


def _replace(store: dict, items: list) -> None:
    """Rebuild ``store`` from ``items``: deleting entries one by one from the front leaves a dict whose
    iteration slows down with every deleted slot."""
    store.clear()
    store.update(items)
