"""kiro_controller: the inner law (``controller.inner``, :mod:`kiro_hydraulic.control.inner`: the backstepping SMC
of :class:`kiro_hydraulic.control.backstepping.BacksteppingController`) behind ROS topics.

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
* sensor fault (runtime/inputs.py, ERROR ``kiro_controller: sensor fault``): the faulty sample's period
  uses the last good value (an implausible chamber_pressures too); while a sensor the law reads is faulty
  (encoders, F/T sensor, chamber pressures) the command is zero (valves centred: the cylinders lock where
  they are) and the law restarts, until that sensor is plausible again; a topic in
  a sensor fault is alive, not stale (realtime: no stale-input WARN, the law runs on its last good value);
* realtime: its own 1 kHz timer on the steady clock runs the law on the newest data; a tick later
  than one period is a missed deadline (the schedule skips ahead). Sensor-to-command latency = publish
  time − DDS source time of a joint_states sample, at the first command computed from it.

When the law runs and on which samples is :mod:`kiro_hydraulic.runtime.controller_inputs` (one class per
mode); what it commands is :class:`kiro_hydraulic.runtime.controller.ControllerSupervisor` (sensor faults, valves
disabled, the output guard), which the engine runs too; this module is the adapter: warm-up, the command sent.
"""

from __future__ import annotations

import time

import numpy as np

from kiro_hydraulic import topics as T
from kiro_hydraulic.control.inner import inner_law
from kiro_hydraulic.model.arm import KiroArm
from kiro_hydraulic.model.hydraulics import HydraulicParams
from kiro_hydraulic.model.plant import initial_configuration, resting_pressures
from kiro_hydraulic.nodes.adapter import NodeAdapter
from kiro_hydraulic.nodes.process import run_main
from kiro_hydraulic.nodes.qos import ENCODER_CHAIN, NEWEST
from kiro_hydraulic.runtime.controller import ControllerSupervisor
from kiro_hydraulic.runtime.controller_inputs import MODES


class ControllerNode(NodeAdapter):
    """The inner-loop node (see the module docstring)."""

    name = "kiro_controller"
    publishes = T.published_by(name)

    def __init__(self, args, group=None):
        super().__init__(args, group)
        arm = KiroArm.from_config(self.cfg)
        hp = HydraulicParams.from_config(self.cfg)
        self.inner = inner_law(self.cfg, arm, hp)
        q0 = initial_configuration(self.cfg, arm)
        p1, p2 = resting_pressures(arm, hp, q0)  # the plant's initial pressures
        self.inner.step(q0, np.zeros(6), p1, p2, np.zeros(6), q0, np.zeros(6), np.zeros(6))  # warm-up
        self.inner.reset()
        self.sup = ControllerSupervisor(self.inner)  # the command's policy, which the engine runs too
        self.inputs = MODES[self.mode](self)
        i = self.inputs  # realtime QoS (lockstep: every sample, NodeAdapter.listen)
        self.listen(T.JOINT_STATES, i.on_joint_states, ENCODER_CHAIN)
        self.listen(T.CHAMBER_PRESSURES, i.on_pressures, NEWEST)
        self.listen(T.WRENCH, i.on_wrench, NEWEST)
        self.listen(T.ESTIMATED, i.on_estimate, NEWEST)
        self.listen(T.JOINT_REFERENCE, i.on_reference, NEWEST)
        self.valves_enabled = True
        self.latency_src_ns: int | None = None  # the joint_states sample the last latency was measured on
        self.listen(T.VALVES_ENABLED, self.on_valves_enabled)
        if self.mode == "realtime":  # the law runs on its own ticks: the inputs are taken then (RealtimeInputs)
            self.loop.set_polled([T.CLOCK, T.JOINT_STATES, T.CHAMBER_PRESSURES, T.WRENCH, T.ESTIMATED,
                                  T.JOINT_REFERENCE])

    def on_valves_enabled(self, buf: bytes, _info) -> None:
        got = self.guard.check(T.VALVES_ENABLED, buf)
        if got is not None:
            self.valves_enabled = got[1]

    # --- the law ---------------------------------------------------------------------------------------
    def compute(self, q, src_ns: int, p, w, z1, r) -> None:
        """u for the period ``self.t_ns`` from its inputs (pressures ``p`` = (P1, P2)), published."""
        first = not self.started
        if first:
            self.mark_started()
        u, events = self.sup.command(q, z1, p, w, r, self.guard.faults, self.valves_enabled and not first)
        for e in events:
            self.guard.note(T.VALVE_COMMAND, e)
        self.publish_u(u, src_ns)

    def publish_u(self, u: np.ndarray, src_ns: int) -> None:
        """Send ``u`` for period ``t_ns``; the latency of joint_states sample ``src_ns`` (DDS source time
        [ns]) at its first command: a realtime tick that reuses a sample is counted by the plant's command
        ages, not here (else the ticks after the plant stops would read as 1-100 ms latencies)."""
        self.send(T.VALVE_COMMAND, self.t_ns, u)
        if src_ns != self.latency_src_ns:
            self.latency_src_ns = src_ns
            self.stats.latencies.append((time.time_ns() - src_ns) * 1e-9)

    def poll(self) -> None:
        self.loop.poll()

    def timeout(self) -> float:
        return self.inputs.timeout()

    def after_pass(self) -> None:
        self.inputs.after_pass()


def main(argv: list[str] | None = None) -> int:
    return run_main(ControllerNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
