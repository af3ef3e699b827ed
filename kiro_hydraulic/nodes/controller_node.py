"""kiro_controller: the inner backstepping SMC (:class:`kiro_hydraulic.control.backstepping.BacksteppingController`).

Subscribes to joint_states (angles [rad]), chamber_pressures [Pa], wrench [N], joint_states_estimated
(z1 [rad/s]) and joint_reference; publishes valve_command [V].

* lockstep: u_k = inner(q_k, z1_k, P_k, wrench_k, r_k) as soon as all five inputs of period k are in
  (chamber_pressures carries no stamp: the k-th message is period k's);
* realtime: its own 1 kHz timer on the steady clock runs the law on the newest data; a tick later
  than one period is a missed deadline (the schedule skips ahead). Sensor-to-command latency = publish
  time − DDS source time of the joint_states used.
"""

from __future__ import annotations

import time
from collections import deque

import numpy as np

from kiro_hydraulic import topics as T
from kiro_hydraulic.bag import cdr, msgdefs
from kiro_hydraulic.control.backstepping import BacksteppingController
from kiro_hydraulic.model.arm import KiroArm
from kiro_hydraulic.model.hydraulics import HydraulicParams
from kiro_hydraulic.model.plant import Plant
from kiro_hydraulic.nodes import wire
from kiro_hydraulic.nodes.common import LATEST, RELIABLE, GraphNode, run_main

STALE_S = 0.1
"""Realtime: newest joint_states older than this [s] means the plant has stopped; the timer idles."""


class ControllerNode(GraphNode):
    """The inner-loop node (see the module docstring)."""

    name = "kiro_controller"
    publishes = (T.VALVE_COMMAND,)

    def __init__(self, args):
        super().__init__(args)
        arm = KiroArm.from_config(self.cfg)
        self.inner = BacksteppingController(self.cfg, arm, HydraulicParams.from_config(self.cfg))
        q0, p1, p2 = Plant(self.cfg, arm).initial_state().reshape(4, 6)[[0, 2, 3]]
        self.inner.step(q0, np.zeros(6), p1, p2, np.zeros(6), q0, np.zeros(6), np.zeros(6))  # warm-up
        self.inner.reset()
        self.q: dict[int, tuple[np.ndarray, int]] = {}
        self.w: dict[int, np.ndarray] = {}
        self.z: dict[int, np.ndarray] = {}
        self.r: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self.p: deque[np.ndarray] = deque()
        self.k = 0
        self.next_tick: float | None = None
        qos = LATEST if self.mode == "realtime" else RELIABLE
        self.loop.subscribe(T.JOINT_STATES, msgdefs.JOINT_STATE, self.on_joint_states, qos)
        self.loop.subscribe(T.CHAMBER_PRESSURES, msgdefs.FLOAT64_MULTI_ARRAY, self.on_pressures, qos)
        self.loop.subscribe(T.WRENCH, msgdefs.WRENCH_STAMPED, self.on_wrench, qos)
        self.loop.subscribe(T.ESTIMATED, msgdefs.JOINT_STATE, self.on_estimate, qos)
        self.loop.subscribe(T.JOINT_REFERENCE, msgdefs.JOINT_STATE, self.on_reference, qos)

    # --- inputs (keyed by stamp; realtime keeps only the newest) --------------------------------------
    def _put(self, store: dict, ns: int, value) -> None:
        if self.mode == "realtime":
            store.clear()
        store[ns] = value
        if self.mode == "lockstep":
            self.try_step()

    def on_joint_states(self, buf: bytes, info) -> None:
        ns, q, _, _ = wire.joint_state(buf)
        self._put(self.q, ns, (q, info["source_timestamp"]))

    def on_pressures(self, buf: bytes, _info) -> None:
        if self.mode == "realtime":
            self.p.clear()
        self.p.append(wire.float64_multi_array(buf))
        if self.mode == "lockstep":
            self.try_step()

    def on_wrench(self, buf: bytes, _info) -> None:
        ns, w = wire.wrench_stamped(buf)
        self._put(self.w, ns, w)

    def on_estimate(self, buf: bytes, _info) -> None:
        ns, _, z1, _ = wire.joint_state(buf)
        self._put(self.z, ns, z1)

    def on_reference(self, buf: bytes, _info) -> None:
        ns, q_d, qd_d, qdd_d = wire.joint_state(buf)
        self._put(self.r, ns, (q_d, qd_d, qdd_d))

    # --- the law ---------------------------------------------------------------------------------------
    def compute(self, q, src_ns: int, p, w, z1, r) -> None:
        if not self.started:
            self.inner.reset()
            self.started = True
        u = self.inner.step(q, z1, p[:6], p[6:], w, *r)
        self.pub[T.VALVE_COMMAND].publish(cdr.encode_float64_multi_array(u))
        self.stats.latencies.append((time.time_ns() - src_ns) * 1e-9)

    def try_step(self) -> None:
        ns = self.k * self.dt_ns
        if not (ns in self.q and ns in self.w and ns in self.z and ns in self.r and self.p):
            return
        self.stats.tick(time.perf_counter())
        (q, src), w, z1, r = self.q.pop(ns), self.w.pop(ns), self.z.pop(ns), self.r.pop(ns)
        self.t_ns = ns
        self.compute(q, src, self.p.popleft(), w, z1, r)
        self.k += 1

    def timeout(self) -> float:
        if self.mode != "realtime" or self.next_tick is None:
            return 0.1
        return max(0.0, self.next_tick - time.perf_counter())

    def spin(self) -> int:
        if self.mode == "lockstep":
            return super().spin()
        while self.running:
            self.loop.spin_once(self.timeout())
            now = time.perf_counter()
            if self.next_tick is None:
                if self.q and self.w and self.z and self.r and self.p:
                    self.next_tick = now
                else:
                    self.housekeeping()
                    continue
            if now >= self.next_tick:
                late = int((now - self.next_tick) / self.dt)
                self.next_tick += (late + 1) * self.dt
                (q, src), = self.q.values()
                if (time.time_ns() - src) * 1e-9 > STALE_S:  # the plant has stopped (end of run): idle
                    self.housekeeping()
                    continue
                self.stats.missed += late
                self.stats.tick(now)
                (w,), (z1,), (r,) = self.w.values(), self.z.values(), self.r.values()
                self.t_ns = next(iter(self.q))
                self.compute(q, src, self.p[-1], w, z1, r)
            self.housekeeping()
        return 0


def main(argv: list[str] | None = None) -> int:
    return run_main(ControllerNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
