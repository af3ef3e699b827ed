"""kiro_impedance: the outer loop (:class:`kiro_hydraulic.control.outer.OuterLoop`): impedance, energy tank,
contact-loss detection, fade and CLIK.

Subscribes to joint_states (angles [rad]) and wrench [N]; for each period t_k (both stamped t_k) it
runs one outer step and publishes, stamped t_k: ee_pose_desired and ee_pose_commanded [m, held
orientation], tank_state [J, switches, flags], the contact-loss status on /diagnostics (on change and
every second of sim time, ERROR once a loss is detected); then joint_reference (q_d [rad], q̇_d [rad/s],
``effort`` = q̈_d [rad/s²]) stamped t_{k+1}: the stamp is the control period the reference is for
(the outer loop runs beside the inner loop, one period ahead; r_{−1} = (q0, 0, 0) is sent stamped 0).

Faults: a malformed input is dropped and counted (runtime/inputs.py; lockstep: the awaited period
t_{k+1} uses the last good value). A non-finite outer-loop output is never sent: the reference is
held (last good q_d, zero velocity and acceleration) and counted. Realtime, stale input: when one
of joint_states / wrench is more than ``graph.input_timeout_s`` (sim time) behind the other, each
sample of the live one gets the held reference (last good q_d, zero velocity and acceleration, so
the controller holds position), a WARN ``kiro_impedance: stale input`` on /diagnostics and a count;
when both are back the outer loop resumes where it stopped: its task time is paused for the gap
(the trajectory x_d(t) does not jump ahead by the gap), and an OK status says so.

Realtime, one outer step per pass of the wait set, on the newest period both inputs are in for: after
a stall the node does not work off its queue. The periods it did not step (or the plant skipped:
nodes/plant_node.py) are stepped over, unpublished (``ImpedanceSupervisor.step_over``: with this period's inputs
held, within a CPU budget; beyond it the task time pauses).

Valves disabled (``valves_enabled`` false, the plant's watchdog): every period re-initialises the
outer loop from the measured pose (:meth:`OuterLoop.hold`: reference = measured tool position, force
integral zero, tank disarmed until steady contact again, or the fade restarted after a detection)
and sends q_d = measured angles, zero velocity and acceleration; the task time stands still. When
the valves are enabled again the loop goes on from there (WARN / OK ``kiro_impedance: valves``). A
node started mid-run (a restart) begins the same way, from the measured pose, and holds until it
has heard that the valves are enabled (the latched value arrives when discovery completes).

Sensor fault (an implausible joint_states or wrench, runtime/inputs.py: ERROR ``kiro_impedance: sensor
fault``): the faulty sample's period is computed with the last good value of that input, and every
period while the fault lasts holds the measured pose the same way (:meth:`OuterLoop.hold`, task time
paused), until a plausible sample of the input comes again. A period whose sample was faulty is held
even when a later plausible sample has already ended the fault (realtime: the two topics' samples of
one period can arrive after the next good joint_states).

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
from kiro_hydraulic.runtime import inputs
from kiro_hydraulic.runtime.impedance import ImpedanceSupervisor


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
        self.q: dict[int, np.ndarray] = {}
        self.w: dict[int, np.ndarray] = {}
        self.good: dict[str, np.ndarray] = {}
        self.fault_periods: set[int] = set()  # periods [ns] whose joint_states or wrench was a sensor fault (held)
        self.contact_loss = T.Cadence(self.dt_ns)
        self.input_timeout_ns = int(float(self.cfg["graph.input_timeout_s"]) * 1e9)
        self.ahead_ns = T.write_offset(self.name, T.JOINT_REFERENCE) * self.dt_ns  # the reference's stamp - t_k
        self.newest: dict[str, int] = {}  # newest stamp per input topic [ns]
        self.stale: str | None = None  # realtime: what is stale, while the reference is held
        self.valves_enabled: bool | None = None  # None: not heard yet (the latched value comes on discovery)
        self.mid_run = False  # started after t = 0 (a restart): hold until the valves are known to be enabled
        self.pass_newest: dict[str, int] = {}  # realtime: the newest stamp per input taken in this pass
        self.stepped_over = 0  # realtime: periods stepped with held inputs, not published (a stall)
        self.live = LiveParams(self, lambda cfg: self.outer.retune(cfg, self.sup.task_t, dry_run=True))
        self.listen(T.JOINT_STATES, self.on_joint_states)
        self.listen(T.WRENCH, self.on_wrench)
        self.listen(T.VALVES_ENABLED, self.on_valves_enabled)

    def on_valves_enabled(self, buf: bytes, _info) -> None:
        got = self.guard.check(T.VALVES_ENABLED, buf)
        if got is None or got[1] == self.valves_enabled:
            return
        enabled = got[1]
        before, self.valves_enabled = self.valves_enabled, enabled
        if before is None and enabled and not self.mid_run:  # the normal start
            return
        if enabled:
            status = (0, f"{self.name}: valves", "valves enabled: the outer loop goes on from the measured pose; "
                      f"task time paused {self.sup.paused_ns * 1e-9:.3f} s in all", "kiro", [])
        else:
            status = (1, f"{self.name}: valves", "valves disabled: the outer loop holds the measured pose, "
                      "task time paused", "kiro", [])
        self.publish_diag([status])
        self.log.info(status[2])

    def on_joint_states(self, buf: bytes, _info) -> None:
        self._take(T.JOINT_STATES, self.q, self.guard.check(T.JOINT_STATES, buf))

    def on_wrench(self, buf: bytes, _info) -> None:
        self._take(T.WRENCH, self.w, self.guard.check(T.WRENCH, buf))

    def _take(self, topic: str, store: dict, got) -> None:
        if got is None:  # lockstep: the awaited period uses the last good value; both modes: a sensor fault's
            ns = self.guard.bad.stamp_ns  # period too (and the outer loop holds, see try_step)
            fault = isinstance(self.guard.bad, inputs.Implausible) and ns is not None and ns > self.sup.last_ns
            awaited = ns == self.sup.last_ns + self.dt_ns if self.mode == "lockstep" else fault
            if not awaited or topic not in self.good or ns in store:
                return
            self.guard.note(topic, "held")
            store[ns] = self.good[topic]
            if isinstance(self.guard.bad, inputs.Implausible):  # the stream is alive (not stale): its period holds
                self.fault_periods.add(ns)
                self.newest[topic] = max(ns, self.newest.get(topic, ns))
        else:
            ns = got[0]
            store[ns] = self.good[topic] = got[1]
            self.newest[topic] = max(ns, self.newest.get(topic, ns))
        if self.mode == "realtime":  # the newest pair of the pass is stepped after it (after_pass)
            self.pass_newest[topic] = max(ns, self.pass_newest.get(topic, ns))
            return
        self.try_step(ns)

    def after_pass(self) -> None:
        """Realtime: one outer step per pass, on the newest period both inputs are in for (a backlog after a stall
        is not worked off: the gap is stepped over, :meth:`try_step`); then the stale-input check."""
        if self.pass_newest:
            both = self.q.keys() & self.w.keys()
            if both:
                self.try_step(max(both))
            for topic, ns in sorted(self.pass_newest.items(), key=lambda kv: kv[1]):
                if ns > self.sup.last_ns:
                    self.hold_if_stale(topic, ns)
            self.pass_newest.clear()
        super().after_pass()

    def hold_if_stale(self, topic: str, ns: int) -> None:
        """Realtime: the other input is too far behind ``ns``: send the held reference for period ns + dt."""
        other = T.WRENCH if topic == T.JOINT_STATES else T.JOINT_STATES
        behind = ns - self.newest.get(other, -1 << 62)
        if self.sup.last_ns < 0 or behind <= self.input_timeout_ns:
            return
        for store in (self.q, self.w):  # samples that will never be paired
            for old in [s for s in store if s < ns]:
                del store[old]
        if self.stale is None:
            self.stale = f"{other} {behind * 1e-6:.1f} ms behind {topic}" if other in self.newest else f"no {other}"
            self.guard.note(other, "stale")
            self.publish_diag([(1, f"{self.name}: stale input", f"{self.stale}: reference held", "kiro", [])])
        self.t_ns = ns
        self.send(T.JOINT_REFERENCE, ns + self.ahead_ns, self.sup.q_d_good, np.zeros(6), np.zeros(6))

    def try_step(self, ns: int) -> None:
        if ns not in self.q or ns not in self.w:
            return
        q, w = self.q.pop(ns), self.w.pop(ns)
        faulty = ns in self.fault_periods
        self.fault_periods = {s for s in self.fault_periods if s > ns}
        sup = self.sup
        last_ns = sup.last_ns
        if ns <= last_ns:
            return
        for old in [s for s in self.q if s < ns] + [s for s in self.w if s < ns]:  # realtime: drop stale halves
            self.q.pop(old, None)
            self.w.pop(old, None)
        self.stats.tick(time.perf_counter())
        skipped = (ns - last_ns) // self.dt_ns - 1 if last_ns >= 0 and self.stale is None else 0
        if self.stale is not None:  # realtime: both inputs are back; the task time skips the held gap
            sup.pause(ns - last_ns - self.dt_ns)
            self.publish_diag([(0, f"{self.name}: stale input", f"inputs fresh; task time paused "
                                f"{sup.paused_ns * 1e-9:.3f} s in all", "kiro", [])])
            self.stale = None
        k = int(round(ns / self.dt_ns))
        # valves disabled (or this node restarted mid-run): hold the measured pose, task time stands still
        if last_ns < 0 and k > 0:
            self.mid_run = True
        hold = self.valves_enabled is False or (self.mid_run and (self.valves_enabled is None or last_ns < 0)) \
            or faulty or bool(self.guard.faults.keys() & {T.JOINT_STATES, T.WRENCH})  # a sensor fault: safe hold
        t = sup.period(ns, hold)
        self.t_ns = ns
        if last_ns < 0:
            self.mark_started()
            if k == 0:
                self.outer.reset(self.q0)
                self.send(T.JOINT_REFERENCE, 0, *self.outer.initial_reference())  # r_{-1}
        self.live.apply(ns, lambda cfg: self.outer.retune(cfg, t))  # ros2 param set, at this period boundary
        if skipped > 0 and not hold:  # realtime, periods not stepped (a stall): their dt, the inputs held
            t = self.step_over(skipped, t, w, q)
        (q_d, qd_d, qdd_d), events = sup.reference(t, w, q, hold)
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
