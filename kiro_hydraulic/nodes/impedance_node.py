"""kiro_impedance: the outer loop (:class:`kiro_hydraulic.control.outer.OuterLoop`): impedance, energy tank,
contact-loss detection, fade and CLIK.

Subscribes to joint_states (angles [rad]) and wrench [N]; for each period t_k (both stamped t_k) it
runs one outer step and publishes, stamped t_k: ee_pose_desired and ee_pose_commanded [m, held
orientation], tank_state [J, switches, flags], the contact-loss status on /diagnostics (on change and
every second of sim time, ERROR once a loss is detected); then joint_reference (q_d [rad], q̇_d [rad/s],
``effort`` = q̈_d [rad/s²]) stamped t_{k+1}: the stamp is the control period the reference is for
(the outer loop runs beside the inner loop, one period ahead; r_{−1} = (q0, 0, 0) is sent stamped 0).

Which samples make a period and when a period is a hold is :mod:`kiro_hydraulic.runtime.impedance_inputs`'s: a
malformed input is dropped and counted (runtime/inputs.py; the awaited period uses the last good value); realtime,
one outer step per pass of the wait set on the newest complete period (the gap stepped over, unpublished:
``ImpedanceSupervisor.step_over``), and an input more than ``graph.input_timeout_s`` behind the other is stale: the
held reference (last good q_d, zero velocity and acceleration), a WARN ``kiro_impedance: stale input``, the task
time paused over the gap. A hold (:meth:`OuterLoop.hold`: reference = measured tool position, force integral zero,
tank disarmed until steady contact again, or the fade restarted after a detection; q_d = measured angles, the task
time stands still) while the valves are disabled (``valves_enabled`` false, the plant's watchdog: WARN / OK
``kiro_impedance: valves``), while a node started mid-run has not heard that they are enabled, and while a sensor
fault lasts (ERROR ``kiro_impedance: sensor fault``). A non-finite outer-loop output is never sent: the reference
is held and counted (runtime/impedance.py).

Live tuning (nodes/live.py): ``ros2 param set /kiro_impedance impedance.K_pf "[1.5, 1.5, 1.5]"`` (the
impedance gains, the tank group, shaping) is validated at once and applied at the start of the next
period (:meth:`OuterLoop.retune`), announced as OK ``kiro_impedance: parameters`` "applied at sim time …".
"""

from __future__ import annotations

import time

import numpy as np

from kiro_hydraulic import topics as T
from kiro_hydraulic.control.outer import OuterLoop
from kiro_hydraulic.model.arm import KiroArm
from kiro_hydraulic.model.plant import initial_configuration
from kiro_hydraulic.nodes.adapter import NodeAdapter
from kiro_hydraulic.nodes.live import LiveParams
from kiro_hydraulic.nodes.process import run_main
from kiro_hydraulic.runtime.impedance import ImpedanceSupervisor
from kiro_hydraulic.runtime.impedance_inputs import ImpedanceInputs


class ImpedanceNode(NodeAdapter):
    """The outer-loop node (see the module docstring)."""

    name = "kiro_impedance"
    publishes = T.published_by(name)

    def __init__(self, args, group=None):
        super().__init__(args, group)
        arm = KiroArm.from_config(self.cfg)
        self.q0 = initial_configuration(self.cfg, arm)
        self.outer = OuterLoop(self.cfg, arm, self.q0, self.cfg["controller.variant"])
        self.outer.step(0.0, np.zeros(6), self.q0)  # warm-up (first calls are slow); reset at the first period
        self.sup = ImpedanceSupervisor(self.outer, self.q0, self.dt)  # task time and hold, as the engine runs them
        self.inputs = ImpedanceInputs(self, int(float(self.cfg["graph.input_timeout_s"]) * 1e9))
        self.contact_loss = T.Cadence(self.dt_ns)
        self.ahead_ns = T.write_offset(self.name, T.JOINT_REFERENCE) * self.dt_ns  # the reference's stamp - t_k
        self.stepped_over = 0  # realtime: periods stepped with held inputs, not published (a stall)
        self.live = LiveParams(self, lambda cfg: self.outer.retune(cfg, self.sup.task_t, dry_run=True))
        self.listen(T.JOINT_STATES, self.on_joint_states)
        self.listen(T.WRENCH, self.on_wrench)
        self.listen(T.VALVES_ENABLED, self.on_valves_enabled)

    # --- inputs (their policy: runtime/impedance_inputs.py) -------------------------------------------------
    def on_valves_enabled(self, buf: bytes, _info) -> None:
        got = self.guard.check(T.VALVES_ENABLED, buf)
        if got is not None:
            self.inputs.valves(got[1])

    def on_joint_states(self, buf: bytes, _info) -> None:
        self.inputs.take(T.JOINT_STATES, self.guard.check(T.JOINT_STATES, buf))

    def on_wrench(self, buf: bytes, _info) -> None:
        self.inputs.take(T.WRENCH, self.guard.check(T.WRENCH, buf))

    def after_pass(self) -> None:
        self.inputs.after_pass()
        super().after_pass()

    # --- a period --------------------------------------------------------------------------------------------
    def send_held(self, ns: int) -> None:
        """Stale input: the held reference (last good q_d, zero velocity and acceleration) for the period after ns."""
        self.t_ns = ns
        self.send(T.JOINT_REFERENCE, ns + self.ahead_ns, self.sup.q_d_good, np.zeros(6), np.zeros(6))

    def run_period(self, ns: int, q: np.ndarray, w: np.ndarray, hold: bool, skipped: int) -> None:
        """One outer step (or hold) for period ``ns`` [ns] and its outputs; ``skipped`` periods before it stepped
        over first (realtime)."""
        self.stats.tick(time.perf_counter())
        first = self.sup.last_ns < 0
        t = self.sup.period(ns, hold)
        self.t_ns = ns
        k = int(round(ns / self.dt_ns))
        if first:
            self.mark_started()
            if k == 0:
                self.outer.reset(self.q0)
                self.send(T.JOINT_REFERENCE, 0, *self.outer.initial_reference())  # r_{-1}
        self.live.apply(ns, lambda cfg: self.outer.retune(cfg, t))  # ros2 param set, at this period boundary
        if skipped > 0 and not hold:  # realtime, periods not stepped (a stall): their dt, the inputs held
            t = self.step_over(skipped, t, w, q)
        (q_d, qd_d, qdd_d), events = self.sup.reference(t, w, q, hold)
        for e in events:
            self.guard.note(T.JOINT_REFERENCE, e)
        s = self.outer.state
        self.send(T.EE_POSE_DESIRED, ns, s.x_desired, s.held_orientation)
        self.send(T.EE_POSE_COMMANDED, ns, s.x_ref, s.held_orientation)
        self.send(T.TANK_STATE, ns, s.tank_energy, s.alpha, s.beta, s.gamma, s.phi, s.detected, s.armed)
        diag = (int(s.detected), int(s.armed))
        if self.contact_loss.due(diag, ns):
            self.publish_diag([T.contact_loss_status(*diag)])
        if self.mode == "realtime" or k + 1 < self.n_steps:
            self.send(T.JOINT_REFERENCE, ns + self.ahead_ns, q_d, qd_d, qdd_d)

    def step_over(self, skipped: int, t: float, w, q) -> float:
        """Realtime: ``skipped`` periods before this one were not stepped: stepped over or paused (the supervisor's
        policy), counted. Returns this period's task time."""
        t, done = self.sup.step_over(skipped, t, w, q)
        self.stepped_over += done
        if done:
            self.guard.note(T.JOINT_STATES, "periods stepped over", done)
        if skipped > done:
            self.guard.note(T.JOINT_STATES, "periods paused (not stepped over)", skipped - done)
        return t

    def extra_stats(self) -> dict:
        return {"parameter_changes": self.live.applied} if self.live.applied else {}


def main(argv: list[str] | None = None) -> int:
    return run_main(ImpedanceNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
