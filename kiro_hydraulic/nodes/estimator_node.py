"""kiro_estimator: the SOED (:class:`kiro_hydraulic.control.soed.LevantDifferentiator`) on the encoders.

Subscribes to joint_states (angles [rad]); for every measurement m_k publishes
joint_states_estimated stamped t_k: ``position`` z0 [rad], ``velocity`` z1 [rad/s], ``effort`` z2
[rad/s²]. Event-driven in both modes: lockstep, one SOED step per measurement (a repeated stamp is
ignored); realtime, one per pass of the wait set, on the newest measurement (every one is checked by
nodes/inputs.py as it comes): after a stall the estimator does not work off the queue, it steps once
across the gap (``LevantDifferentiator.step``'s ``gap``) and publishes the present estimate.

Faults: a malformed measurement is dropped and counted (nodes/inputs.py; lockstep: the awaited
period uses the last good angles). A gap in the stamps is counted (``gap``, and the periods it
lacks: ``missing``); a gap longer than ``graph.input_timeout_s`` (the plant or the link was gone)
restarts the differentiator at the new sample instead of differentiating across the jump.

Frozen sensor: angles bit-for-bit unchanged while the stamps advance for more than
``graph.input_timeout_s`` (a live hydraulic arm never repeats all six float64 angles; a stuck encoder
driver does) -> counted (``frozen``), WARN ``kiro_estimator: frozen sensor`` on /diagnostics. In
realtime the estimates are then withheld, so the controller's stale-input check zeroes the valve
command; in lockstep they go on (the graph must advance: reported only). When the angles move again:
OK on /diagnostics and the differentiator restarts at the new sample.
"""

from __future__ import annotations

import time

import numpy as np

from kiro_hydraulic import topics as T
from kiro_hydraulic.control.soed import LevantDifferentiator
from kiro_hydraulic.nodes.adapter import NodeAdapter
from kiro_hydraulic.nodes.process import run_main


class EstimatorNode(NodeAdapter):
    """The estimator node (see the module docstring)."""

    name = "kiro_estimator"
    publishes = T.published_by(name)

    def __init__(self, args, group=None):
        super().__init__(args, group)
        self.soed = LevantDifferentiator(6, np.asarray(self.cfg["estimator.lipschitz_rad_s3"]), self.dt)
        self.soed.step(np.zeros(6))  # warm-up; reset at the first measurement
        self.last_ns = -1
        self.last_q: np.ndarray | None = None
        self.restart_ns = int(float(self.cfg["graph.input_timeout_s"]) * 1e9)
        self.same_since_ns = -1  # stamp since which the angles have not changed (frozen-sensor check)
        self.frozen = False
        self.newest: tuple[int, np.ndarray] | None = None  # realtime: the newest measurement of this pass
        self.skipped = 0  # realtime: measurements of this pass older than the newest (not estimated)
        self.listen(T.JOINT_STATES, self.on_joint_states)

    def on_joint_states(self, buf: bytes, _info) -> None:
        got = self.guard.check(T.JOINT_STATES, buf)
        if got is None:  # lockstep: the awaited period goes on with the last good angles
            bad = self.guard.bad.stamp_ns
            if self.mode != "lockstep" or self.last_q is None or bad != self.last_ns + self.dt_ns:
                return
            self.guard.note(T.JOINT_STATES, "held")
            ns, q = bad, self.last_q
        else:
            ns, q = got[0], got[1]
        if ns <= self.last_ns:
            return
        if self.mode == "realtime":  # the newest of the pass is estimated after it (after_pass)
            if self.newest is not None:
                self.skipped += 1
                self.guard.note(T.JOINT_STATES, "skipped (estimated past)")
            self.newest = (ns, q)
            return
        self.estimate(ns, q)

    def after_pass(self) -> None:
        if self.newest is not None:
            ns, q = self.newest
            self.newest = None
            self.estimate(ns, q)
        super().after_pass()

    def estimate(self, ns: int, q: np.ndarray) -> None:
        """One SOED step on the measurement stamped ``ns``, across the gap since the last one; published."""
        self.stats.tick(time.perf_counter())
        skipped, self.skipped = self.skipped, 0
        if self.last_ns >= 0 and ns - self.last_ns > self.dt_ns:
            missing = int(round((ns - self.last_ns) / self.dt_ns)) - 1 - skipped  # never arrived
            if missing > 0:
                self.guard.note(T.JOINT_STATES, "gap")
                self.guard.note(T.JOINT_STATES, "missing", missing)
            if ns - self.last_ns > self.restart_ns:
                self.guard.note(T.JOINT_STATES, "restart after gap")
                self.last_ns = -1
        if self.check_frozen(ns, q):
            self.last_ns = self.t_ns = ns
            if self.mode == "realtime":
                return
        self.last_q = q
        gap = None
        if self.last_ns < 0:
            self.soed.reset(q)
        elif ns - self.last_ns > self.dt_ns:
            gap = (ns - self.last_ns) * 1e-9
        self.last_ns = self.t_ns = ns
        if not self.started:
            self.mark_started()
        z0, z1, z2 = self.soed.step(q, gap)
        self.send(T.ESTIMATED, ns, z0, z1, z2)

    def check_frozen(self, ns: int, q: np.ndarray) -> bool:
        """True while the angles are frozen (see the module docstring); reports each change."""
        if self.last_q is None or not np.array_equal(q, self.last_q):
            self.same_since_ns = ns
            if self.frozen:
                self.frozen = False
                self.last_ns = -1  # restart the differentiator at this sample
                self.publish_diag([(0, f"{self.name}: frozen sensor", "joint_states moving again: "
                                    "differentiator restarted", "kiro", [])])
            return False
        if not self.frozen and ns - self.same_since_ns > self.restart_ns:
            self.frozen = True
            self.guard.note(T.JOINT_STATES, "frozen")
            held = "estimates withheld" if self.mode == "realtime" else "estimates go on (lockstep)"
            self.publish_diag([(1, f"{self.name}: frozen sensor", f"joint_states unchanged for "
                                f"{(ns - self.same_since_ns) * 1e-6:.0f} ms while the stamps advance: {held}",
                                "kiro", [])])
        return self.frozen


def main(argv: list[str] | None = None) -> int:
    return run_main(EstimatorNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
