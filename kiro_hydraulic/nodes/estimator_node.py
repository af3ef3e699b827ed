"""kiro_estimator: the SOED (:class:`kiro_hydraulic.control.soed.LevantDifferentiator`) on the encoders.

Subscribes to joint_states (angles [rad]); for every measurement m_k publishes
joint_states_estimated stamped t_k: ``position`` z0 [rad], ``velocity`` z1 [rad/s], ``effort`` z2
[rad/s²]. Event-driven in both modes: one SOED step per measurement (a repeated stamp is ignored).

Faults: a malformed measurement is dropped and counted (nodes/inputs.py; lockstep: the awaited
period uses the last good angles). A gap in the stamps (a period missing) is counted; a gap longer
than ``graph.input_timeout_s`` (the plant or the link was gone) restarts the differentiator at the
new sample instead of differentiating across the jump.
"""

from __future__ import annotations

import time

import numpy as np

from kiro_hydraulic import topics as T
from kiro_hydraulic.bag import cdr, msgdefs
from kiro_hydraulic.control.soed import LevantDifferentiator
from kiro_hydraulic.model.arm import JOINT_NAMES
from kiro_hydraulic.nodes import inputs
from kiro_hydraulic.nodes.common import GraphNode, run_main


class EstimatorNode(GraphNode):
    """The estimator node (see the module docstring)."""

    name = "kiro_estimator"
    publishes = (T.ESTIMATED,)

    def __init__(self, args):
        super().__init__(args)
        self.soed = LevantDifferentiator(6, np.asarray(self.cfg["estimator.lipschitz_rad_s3"]), self.dt)
        self.soed.step(np.zeros(6))  # warm-up; reset at the first measurement
        self.last_ns = -1
        self.last_q: np.ndarray | None = None
        self.restart_ns = int(float(self.cfg["graph.input_timeout_s"]) * 1e9)
        self.loop.subscribe(T.JOINT_STATES, msgdefs.JOINT_STATE, self.on_joint_states)

    def on_joint_states(self, buf: bytes, _info) -> None:
        got = self.guard.check(T.JOINT_STATES, inputs.joint_state, buf)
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
        self.stats.tick(time.perf_counter())
        if self.last_ns >= 0 and ns - self.last_ns > self.dt_ns:
            self.guard.note(T.JOINT_STATES, "gap")
            if ns - self.last_ns > self.restart_ns:
                self.guard.note(T.JOINT_STATES, "restart after gap")
                self.last_ns = -1
        if self.last_ns < 0:
            self.soed.reset(q)
            self.started = True
        self.last_q = q
        self.last_ns = self.t_ns = ns
        z0, z1, z2 = self.soed.step(q)
        self.pub[T.ESTIMATED].publish(cdr.encode_joint_state(ns, "", JOINT_NAMES, z0, z1, z2))


def main(argv: list[str] | None = None) -> int:
    return run_main(EstimatorNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
