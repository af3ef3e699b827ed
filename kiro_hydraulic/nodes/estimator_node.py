"""kiro_estimator: the SOED (:class:`kiro_hydraulic.control.soed.LevantDifferentiator`) on the encoders.

Subscribes to joint_states (angles [rad]); for every measurement m_k publishes
joint_states_estimated stamped t_k: ``position`` z0 [rad], ``velocity`` z1 [rad/s], ``effort`` z2
[rad/s²]. Event-driven in both modes: lockstep, one SOED step per measurement (a repeated stamp is
ignored); realtime, one per pass of the wait set, on the newest measurement (every one is checked by
runtime/inputs.py as it comes): after a stall the estimator does not work off the queue, it steps once
across the gap (``LevantDifferentiator.step``'s ``gap``) and publishes the present estimate.

Faults: a malformed measurement is dropped and counted (runtime/inputs.py; lockstep: the awaited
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
from kiro_hydraulic.nodes.adapter import NodeAdapter
from kiro_hydraulic.nodes.process import run_main
from kiro_hydraulic.runtime.estimator import EstimatorSupervisor, Event


class EstimatorNode(NodeAdapter):
    """The estimator node (see the module docstring): input checks and reports around the
    :class:`~kiro_hydraulic.runtime.estimator.EstimatorSupervisor` the engine steps too."""

    name = "kiro_estimator"
    publishes = T.published_by(name)

    def __init__(self, args, group=None):
        super().__init__(args, group)
        self.sup = EstimatorSupervisor(self.cfg, withhold_frozen=self.mode == "realtime")
        self.newest: tuple[int, np.ndarray] | None = None  # realtime: the newest measurement of this pass
        self.skipped = 0  # realtime: measurements of this pass older than the newest (not estimated)
        self.listen(T.JOINT_STATES, self.on_joint_states)

    def on_joint_states(self, buf: bytes, _info) -> None:
        got = self.guard.check(T.JOINT_STATES, buf)
        sup = self.sup
        if got is None:  # lockstep: the awaited period goes on with the last good angles
            bad = self.guard.bad.stamp_ns
            if self.mode != "lockstep" or sup.last_q is None or bad != sup.last_ns + self.dt_ns:
                return
            self.guard.note(T.JOINT_STATES, "held")
            ns, q = bad, sup.last_q
        else:
            ns, q = got[0], got[1]
        if ns <= sup.last_ns:
            return
        if self.mode == "realtime":  # the newest of the pass is estimated after it (after_pass)
            if self.newest is not None:
                self.skipped += 1
                self.guard.note(T.JOINT_STATES, "skipped (estimated past)")
                sup.observe(*self.newest)  # the frozen check sees every measurement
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
        """One supervised SOED step on the measurement stamped ``ns``; its events reported, the estimate published."""
        self.stats.tick(time.perf_counter())
        skipped, self.skipped = self.skipped, 0
        out, events = self.sup.step(ns, q, skipped)
        self.t_ns = ns
        for e in events:
            self.report(e, ns)
        if out is None:
            return
        if not self.started:
            self.mark_started()
        self.send(T.ESTIMATED, ns, out.z0, out.z1, out.z2)

    def report(self, e: Event, ns: int) -> None:
        if e.kind == "moving again":
            self.publish_diag([(0, f"{self.name}: frozen sensor", "joint_states moving again: "
                                "differentiator restarted", "kiro", [])])
            return
        self.guard.note(T.JOINT_STATES, e.kind, e.count)
        if e.kind == "frozen":
            held = "estimates withheld" if self.mode == "realtime" else "estimates go on (lockstep)"
            self.publish_diag([(1, f"{self.name}: frozen sensor", f"joint_states unchanged for {e.value:.0f} ms "
                                f"while the stamps advance: {held}", "kiro", [])])


def main(argv: list[str] | None = None) -> int:
    return run_main(EstimatorNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
