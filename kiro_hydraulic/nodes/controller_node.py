"""kiro_controller: the inner backstepping SMC (:class:`kiro_hydraulic.control.backstepping.BacksteppingController`).

Subscribes to joint_states (angles [rad]), chamber_pressures [Pa], wrench [N], joint_states_estimated
(z1 [rad/s]) and joint_reference; publishes valve_command [V] (``effort``), stamped with the period of the
joint_states it was computed from.

* lockstep: u_k = inner(q_k, z1_k, P_k, wrench_k, r_k) as soon as all five inputs of period k are in
  (chamber_pressures carries no stamp: period k's is the first sent after its joint_states, by DDS
  source time). Estimator missing: when
  the other four inputs of the awaited period have waited ``graph.estimate_fallback_s`` (wall) for
  the estimate, the controller runs on the backward-difference velocity (q_k − q_{k−1})/dt, WARN
  ``kiro_controller: estimate`` on /diagnostics, and goes on without waiting for estimates until one
  for the current or the previous period arrives again (OK). The plant's watchdog then never trips.
  A period that can no longer complete (this node restarted mid-run, or the plant stepping on with
  its valves tripped) is skipped: the controller goes on from the newest complete period (counted as
  ``periods skipped`` on ``kiro_controller: inputs``);
* valves disabled (``valves_enabled`` false): the law restarts every period (its adaptive estimates
  and integrators cannot wind up while the valves do not act), and goes on from there on enable;
* sensor fault (nodes/inputs.py, ERROR ``kiro_controller: sensor fault``): the faulty sample's period
  uses the last good value (an implausible chamber_pressures too); while the encoders are faulty the
  command is zero (valves centred) and the law restarts, until plausible joint_states return;
* realtime: its own 1 kHz timer on the steady clock runs the law on the newest data; a tick later
  than one period is a missed deadline (the schedule skips ahead). Sensor-to-command latency = publish
  time − DDS source time of the joint_states used.
"""

from __future__ import annotations

import itertools
import time
from collections import deque

import numpy as np

from kiro_hydraulic import topics as T
from kiro_hydraulic.bag import msgdefs
from kiro_hydraulic.control.backstepping import BacksteppingController
from kiro_hydraulic.model.arm import KiroArm
from kiro_hydraulic.model.hydraulics import HydraulicParams
from kiro_hydraulic.model.plant import Plant
from kiro_hydraulic.nodes import inputs
from kiro_hydraulic.nodes.common import LATCHED, LATEST, RELIABLE, GraphNode, run_main

MAX_PENDING = 2000
"""Lockstep: periods kept per input while the awaited one cannot complete (a dead node upstream)."""
SKIP_SCAN = 50
"""Lockstep: how many periods below the newest reference/estimate a skip looks at for a complete one."""
STALE_S = 0.1
"""Realtime: newest joint_states older than this [s] means the plant has stopped; the timer idles."""


class ControllerNode(GraphNode):
    """The inner-loop node (see the module docstring)."""

    name = "kiro_controller"
    publishes = T.published_by(name)

    def __init__(self, args, group=None):
        super().__init__(args, group)
        arm = KiroArm.from_config(self.cfg)
        self.inner = BacksteppingController(self.cfg, arm, HydraulicParams.from_config(self.cfg))
        q0, p1, p2 = Plant(self.cfg, arm).initial_state().reshape(4, 6)[[0, 2, 3]]
        self.inner.step(q0, np.zeros(6), p1, p2, np.zeros(6), q0, np.zeros(6), np.zeros(6))  # warm-up
        self.inner.reset()
        self.q: dict[int, tuple[np.ndarray, int]] = {}
        self.w: dict[int, np.ndarray] = {}
        self.z: dict[int, np.ndarray] = {}
        self.r: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        # (DDS source time [ns], pressures); unstamped: a period's are the first sent after its joint_states
        self.p: deque[tuple[int, np.ndarray]] = deque(maxlen=MAX_PENDING)
        self.p_wall = 0.0  # monotonic time the newest pressures arrived [s]
        self.p_good: np.ndarray | None = None  # the last plausible pressures [Pa]
        self.good: dict[str, object] = {}  # last good value per stamped input (lockstep hold)
        self.input_timeout = float(self.cfg["graph.input_timeout_s"])
        self.stale: str | None = None  # realtime: the stale input, while the command is held at zero
        self.k = 0
        self.next_tick: float | None = None
        self.first_wait: float | None = None  # realtime: when the node began waiting for its first inputs
        self.missing_reported = False
        self.fallback_s = float(self.cfg["graph.estimate_fallback_s"])
        self.no_estimate = False  # lockstep: running on backward differences (estimator missing)
        self.waiting_since: float | None = None  # lockstep: when the awaited period lacked only z [monotonic s]
        self.q_prev: np.ndarray | None = None  # angles of the last computed period [rad]
        qos = LATEST if self.mode == "realtime" else RELIABLE
        self.loop.subscribe(T.JOINT_STATES, msgdefs.JOINT_STATE, self.on_joint_states, qos)
        self.loop.subscribe(T.CHAMBER_PRESSURES, msgdefs.FLOAT64_MULTI_ARRAY, self.on_pressures, qos)
        self.loop.subscribe(T.WRENCH, msgdefs.WRENCH_STAMPED, self.on_wrench, qos)
        self.loop.subscribe(T.ESTIMATED, msgdefs.JOINT_STATE, self.on_estimate, qos)
        self.loop.subscribe(T.JOINT_REFERENCE, msgdefs.JOINT_STATE, self.on_reference, qos)
        self.valves_enabled = True
        self.loop.subscribe(T.VALVES_ENABLED, msgdefs.BOOL, self.on_valves_enabled, LATCHED)

    def on_valves_enabled(self, buf: bytes, _info) -> None:
        enabled = self.guard.check(T.VALVES_ENABLED, inputs.bool_, buf)
        if enabled is not None:
            self.valves_enabled = enabled

    # --- inputs (keyed by stamp; realtime keeps only the newest) --------------------------------------
    def _put(self, topic: str, store: dict, ns: int, value) -> None:
        if self.mode == "realtime":
            store.clear()
        elif ns < self.k * self.dt_ns:  # lockstep: a period already computed (its input was held)
            return
        elif len(store) >= MAX_PENDING:  # lockstep, a missing input (dead node): keep the newest half
            _replace(store, list(itertools.islice(store.items(), MAX_PENDING // 2, None)))
        store[ns] = value
        self.good[topic] = value
        if self.mode == "lockstep":
            self.try_step()

    def _bad(self, topic: str, store: dict) -> None:
        """Lockstep: a malformed input stamped with the awaited period -> that period uses the last good value."""
        ns = self.guard.bad.stamp_ns
        if self.mode == "lockstep" and ns == self.k * self.dt_ns and ns not in store and topic in self.good:
            store[ns] = self.good[topic]
            self.guard.note(topic, "held")
            self.try_step()

    def _take(self, topic: str, store: dict, checker, buf: bytes, *args):
        got = self.guard.check(topic, checker, buf, *args)
        if got is None:
            self._bad(topic, store)
        return got

    def on_joint_states(self, buf: bytes, info) -> None:
        got = self._take(T.JOINT_STATES, self.q, inputs.joint_state, buf)
        if got is not None:
            self._put(T.JOINT_STATES, self.q, got[0], (got[1], info["source_timestamp"]))

    def on_pressures(self, buf: bytes, info) -> None:
        p = self.guard.check(T.CHAMBER_PRESSURES, inputs.float64_multi_array, buf, 12)
        if p is None:  # a sensor fault stands in for its period with the last good pressures; malformed: dropped
            if not isinstance(self.guard.bad, inputs.Implausible) or self.p_good is None:
                return
            self.guard.note(T.CHAMBER_PRESSURES, "held")
            p = self.p_good
        self.p_good = p
        if self.mode == "realtime":
            self.p.clear()
        self.p.append((info["source_timestamp"], p))
        self.p_wall = time.monotonic()
        if self.mode == "lockstep":
            self.try_step()

    def on_wrench(self, buf: bytes, _info) -> None:
        got = self._take(T.WRENCH, self.w, inputs.wrench_stamped, buf)
        if got is not None:
            self._put(T.WRENCH, self.w, *got)

    def on_estimate(self, buf: bytes, _info) -> None:
        got = self._take(T.ESTIMATED, self.z, inputs.joint_state, buf, ("position", "velocity", "effort"))
        if got is not None and self.no_estimate and got[0] >= (self.k - 1) * self.dt_ns:
            self.no_estimate = False
            self.publish_diag([(0, f"{self.name}: estimate", f"estimates back at step {got[0] // self.dt_ns}",
                                "kiro", [])])
            self.node.get_logger().info(f"estimates back at step {got[0] // self.dt_ns}")
        if got is not None:
            self._put(T.ESTIMATED, self.z, got[0], got[2])

    def on_reference(self, buf: bytes, _info) -> None:
        got = self._take(T.JOINT_REFERENCE, self.r, inputs.joint_state, buf, ("position", "velocity", "effort"))
        if got is not None:
            self._put(T.JOINT_REFERENCE, self.r, got[0], tuple(got[1:]))

    # --- the law ---------------------------------------------------------------------------------------
    def compute(self, q, src_ns: int, p, w, z1, r) -> None:
        if not self.started or not self.valves_enabled:  # valves disabled: nothing may wind up
            self.inner.reset()
            if not self.started:
                self.mark_started()
        if T.JOINT_STATES in self.guard.faults:  # encoders faulty (nodes/inputs.py): valves centred, law restarted
            self.inner.reset()
            self.publish_u(np.zeros(6), src_ns)
            return
        u = self.inner.step(q, z1, p[:6], p[6:], w, *r)
        if not np.isfinite(u).all():  # never command a non-finite voltage: centre, restart the law
            self.guard.note(T.VALVE_COMMAND, "non-finite output")
            u = np.zeros(6)
            self.inner.reset()
        self.publish_u(u, src_ns)

    def publish_u(self, u: np.ndarray, src_ns: int) -> None:
        self.send(T.VALVE_COMMAND, self.t_ns, u)
        self.stats.latencies.append((time.time_ns() - src_ns) * 1e-9)

    def try_step(self) -> None:
        """Lockstep: compute the awaited period once all its inputs are in (the newest complete one, if the
        awaited one has been overtaken: see :meth:`skip_ahead`)."""
        self.skip_ahead()
        ns = self.k * self.dt_ns
        if not self.complete(ns, with_estimate=False):
            return
        if ns not in self.z and not self.no_estimate:
            self.waiting_since = self.waiting_since or time.monotonic()
            return
        self.stats.tick(time.perf_counter())
        (q, src), w, r = self.q.pop(ns), self.w.pop(ns), self.r.pop(ns)
        z1 = self.z.pop(ns) if ns in self.z else self.backward_difference(q)
        self.t_ns = ns
        while self.p[0][0] < src:  # sent before this period's joint_states: earlier periods'
            self.p.popleft()
        self.compute(q, src, self.p.popleft()[1], w, z1, r)
        self.q_prev, self.waiting_since = q, None
        self.k += 1

    def complete(self, ns: int, with_estimate: bool = True) -> bool:
        """Lockstep: every input of period ``ns`` is in (the estimate too, unless running without it)."""
        return (ns in self.q and ns in self.w and ns in self.r and self.has_pressures(self.q[ns][1])
                and (not with_estimate or self.no_estimate or ns in self.z))

    def has_pressures(self, src_ns: int) -> bool:
        """Pressures sent at or after ``src_ns`` (a joint_states' source time) are in: the plant sends each
        period's joint_states, then its chamber_pressures, from one thread."""
        return bool(self.p) and self.p[-1][0] >= src_ns

    def skip_ahead(self) -> None:
        """Lockstep: a period later than the awaited one is complete -> go on from the newest such period.

        Never in a running graph (the plant sends m_{k+1} only after u_k). It happens when this node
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
        """Lockstep: the awaited period has waited too long for its estimate only -> run without it."""
        if self.no_estimate or self.waiting_since is None or time.monotonic() - self.waiting_since < self.fallback_s:
            return
        self.no_estimate = True
        self.guard.note(T.ESTIMATED, "missing")
        msg = f"no estimate for step {self.k} within {self.fallback_s} s: backward-difference velocity"
        self.publish_diag([(1, f"{self.name}: estimate", msg, "kiro", [])])
        self.node.get_logger().warning(msg)
        self.try_step()

    def timeout(self) -> float:
        if self.mode != "realtime":
            return 0.05
        if self.next_tick is None:
            return 0.1
        return max(0.0, self.next_tick - time.perf_counter())

    def after_pass(self) -> None:
        """Lockstep: the estimate fallback. Realtime: the 1 kHz tick, when due (the law on the newest data)."""
        if self.mode == "lockstep":
            self.housekeeping()
            self.check_estimate_wait()
            return
        now = time.perf_counter()
        if self.next_tick is None:
            if not (self.q and self.w and self.z and self.r and self.p):
                self.report_missing(now)
                self.housekeeping()
                return
            self.next_tick = now
        if now >= self.next_tick:
            late = int((now - self.next_tick) / self.dt)
            self.next_tick += (late + 1) * self.dt
            (q, src), = self.q.values()
            if (time.time_ns() - src) * 1e-9 > STALE_S:  # the plant has stopped (end of run): idle
                self.housekeeping()
                return
            self.stats.missed += late
            self.stats.tick(now)
            self.t_ns = next(iter(self.q))
            if self.check_fresh():
                (w,), (z1,), (r,) = self.w.values(), self.z.values(), self.r.values()
                self.compute(q, src, self.p[-1][1], w, z1, r)
            else:
                self.publish_u(np.zeros(6), src)
        self.housekeeping()

    def report_missing(self, now: float) -> None:
        """Realtime, before the first tick: say once (WARN) which inputs have not arrived after 2 s."""
        if self.missing_reported:
            return
        self.first_wait = self.first_wait or now
        if now - self.first_wait < 2.0:
            return
        self.missing_reported = True
        missing = [t for t, st in ((T.JOINT_STATES, self.q), (T.WRENCH, self.w), (T.ESTIMATED, self.z),
                                   (T.JOINT_REFERENCE, self.r), (T.CHAMBER_PRESSURES, self.p)) if not st]
        msg = f"no {', '.join(missing)} after 2 s: not started"
        self.publish_diag([(1, f"{self.name}: inputs missing", msg, "kiro", [])])
        self.node.get_logger().warning(msg)

    def check_fresh(self) -> bool:
        """Realtime: all inputs recent? On a change: /diagnostics WARN (stale) / OK, and the law restarts."""
        q_ns, lim = self.t_ns, int(self.input_timeout * 1e9)
        stale = None
        for topic, store in ((T.ESTIMATED, self.z), (T.WRENCH, self.w), (T.JOINT_REFERENCE, self.r)):
            age = q_ns - next(iter(store))
            if age > lim:
                stale = f"{topic} {age * 1e-6:.1f} ms behind joint_states"
                break
        if stale is None and time.monotonic() - self.p_wall > self.input_timeout:
            stale = f"{T.CHAMBER_PRESSURES} {(time.monotonic() - self.p_wall) * 1e3:.1f} ms old"
        if (stale is None) != (self.stale is None):
            if stale is not None:
                self.guard.note(stale.split()[0], "stale")
                self.publish_diag([(1, f"{self.name}: stale input", f"{stale}: zero valve command", "kiro", [])])
            else:
                self.inner.reset()
                self.publish_diag([(0, f"{self.name}: stale input", "inputs fresh", "kiro", [])])
        self.stale = stale
        return stale is None


def _replace(store: dict, items: list) -> None:
    """Rebuild ``store`` from ``items``: deleting entries one by one from the front leaves a dict whose
    iteration slows down with every deleted slot."""
    store.clear()
    store.update(items)


def main(argv: list[str] | None = None) -> int:
    return run_main(ControllerNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
