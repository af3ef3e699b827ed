"""kiro_plant: arm + valves + wall (:class:`kiro_hydraulic.model.plant.Plant`) behind ROS topics.

Publishes per period t_k (``/clock`` first): joint_states (encoder angles [rad], actuator force
[N | N·m]), chamber_pressures [Pa], wrench [N, N·m], ee_pose [m], wall_position [m]; once,
transient local: robot_description (URDF). Subscribes to valve_command [V] and, in lockstep, to
joint_reference (only to know the outer loop has finished period k before sim time moves on).

The period loop in each clock mode is :mod:`kiro_hydraulic.runtime.plant_loop`'s, over this node as its
``PlantHost``:

* lockstep: after publishing m_k it waits for the command u_k (and the reference of period k+1), then holds u_k
  over [t_k, t_{k+1}]; the run ends after ``scenario.duration_s``, when u_{N−1} is in. No command within
  ``graph.lockstep_cmd_timeout_s`` of wall time (a dead controller, or a dead node it waits for): valves centred,
  ``valves_enabled`` false, ERROR on /diagnostics, and the plant steps on in step with the impedance node (or at
  1 ms of wall time per period while it is silent) until the first command of the current period resumes
  lockstep (docs/decisions/0005-lockstep-watchdog.md). A command stamped with another period is never applied.
* realtime: m_k is published at wall time t0 + k·dt; the newest command at that instant is held over the next
  period unless it is older than ``graph.cmd_timeout_s`` (valves centred, ERROR on /diagnostics, until fresh
  commands resume: OK); a trip lasting ``graph.disable_after_s`` also sets ``valves_enabled`` false, the first fresh
  command sets it true. Command ages are measured from the DDS source timestamp. Behind the wall clock by whole
  periods the plant integrates the periods it missed with the command in force and publishes the present one
  (counted: ``skipped_periods``, missed deadlines).

``valves_enabled`` (transient local) is published true at start-up.

The watchdogs' policy, counts and status are :mod:`kiro_hydraulic.runtime.plant`'s (``LockstepWatchdog``,
``ValveWatchdog``); the passes of the wait set the loop waits in are this node's.

Command integrity: the plant applies a valve_command only when its DDS writer (``publisher_gid``,
nodes/rcl_take.py) is one the discovery lists for the node ``kiro_controller`` in this namespace. A
sample of any other writer is never applied: counted (``valve_command: foreign publisher``), and an
ERROR ``kiro_plant: command integrity`` "foreign valve_command publisher <node>" once per writer
(``unverified publisher``: a writer the discovery does not name yet, e.g. a restarted controller's
first samples). A command beyond ±``hydraulics.valve_voltage_limit_v`` is a fault too: dropped,
counted, WARN (the controller saturates its output, so it never sends one). Threat model:
docs/decisions/0011-threat-model.md.

Faults: a malformed valve_command or joint_reference is dropped and counted (runtime/inputs.py): the
valves keep the last good command until the watchdog centres them (realtime), or the plant waits
for the good command of the period (lockstep; the controller never sends a malformed one). A
non-finite plant state ends the run: ERROR on /diagnostics, exit 1.

Exits 0 at the end of the run (``kiro run`` waits for that), 2 on a parameter error.
"""

from __future__ import annotations

import numpy as np

from kiro_hydraulic import topics as T
from kiro_hydraulic.model.arm import urdf_from_dh
from kiro_hydraulic.model.plant import Measurement, Plant
from kiro_hydraulic.nodes.adapter import NodeAdapter
from kiro_hydraulic.nodes.join import PEERS
from kiro_hydraulic.nodes.process import run_main
from kiro_hydraulic.nodes.qos import NEWEST
from kiro_hydraulic.nodes.stats import Samples
from kiro_hydraulic.runtime import plant_loop
from kiro_hydraulic.runtime.plant import LockstepWatchdog, ValveWatchdog


class PlantNode(NodeAdapter):
    """The plant node (see the module docstring)."""

    name = "kiro_plant"
    drives = True
    publishes = T.published_by(name)

    def __init__(self, args, group=None):
        super().__init__(args, group)
        self.plant = Plant(self.cfg)
        self.plant.step(np.zeros(6))  # warm-up (first calls are slow), then back to t = 0
        self.plant.reset()
        self.send(T.ROBOT_DESCRIPTION, 0, urdf_from_dh(self.plant.arm.params))
        self.u = np.zeros(6)
        self.cmd: tuple[np.ndarray, int] | None = None  # the command to apply, its source time [ns, system clock]
        self.heard_cmd = False  # lockstep: a good command (any period) arrived since the flag was cleared
        self.ref_ns = -1  # stamp of the newest joint reference
        self.ref_ahead = T.read_offset(self.name, T.JOINT_REFERENCE)  # lockstep: step once r_{k+ref_ahead} is in
        self.heard: set[str] = set()
        self.k = -1
        self.rc = 0
        self.ages = Samples(seed=2)  # command ages [s] (bounded: long realtime runs)
        self.watchdog = LockstepWatchdog() if self.mode == "lockstep" else \
            ValveWatchdog(float(self.cfg["graph.cmd_timeout_s"]), float(self.cfg["graph.disable_after_s"]))
        self.skipped = 0  # realtime: periods integrated unpublished, the plant behind the wall clock
        self.send(T.VALVES_ENABLED, 0, True)
        self.u_limit = float(self.cfg["hydraulics.valve_voltage_limit_v"])
        self.listen(T.VALVE_COMMAND, self.on_command, NEWEST)
        # lockstep: the barrier on the outer loop; realtime: only read (keeps the handshake mode-independent)
        self.listen(T.JOINT_REFERENCE, self.on_reference)
        from diagnostic_msgs.msg import DiagnosticArray

        self._diag_sub = self.node.create_subscription(DiagnosticArray, T.DIAGNOSTICS, self.on_diag, 50)

    # --- inputs ------------------------------------------------------------------------------------
    def clock_ns(self) -> int:
        return max(self.k, 0) * self.dt_ns

    def on_command(self, buf: bytes, info: dict) -> None:
        """Realtime: the newest command. Lockstep: only the command stamped with the awaited period t_k.
        Only the controller's commands (nodes/writers.py), within the valve limit (module docstring)."""
        got = self.guard.check(T.VALVE_COMMAND, buf)
        if got is None:
            return
        if np.abs(got[1]).max() > self.u_limit * (1 + 1e-12):
            self.guard.note(T.VALVE_COMMAND, "beyond valve limit")
            return
        self.heard_cmd = True
        if self.mode == "realtime" or got[0] == self.k * self.dt_ns:
            self.cmd = (got[1], info["source_timestamp"])

    def on_reference(self, buf: bytes, _info) -> None:
        got = self.guard.check(T.JOINT_REFERENCE, buf)
        if got is not None:
            self.ref_ns = max(self.ref_ns, got[0])

    def on_diag(self, msg) -> None:
        for st in msg.status:
            if st.message == T.GRAPH_READY:
                self.heard.add(st.name.split(":")[0])

    # --- outputs -----------------------------------------------------------------------------------
    def publish(self, m: Measurement) -> bool:
        """Publish m_k; False (nothing sent, ERROR on /diagnostics, run over) when the state is not finite."""
        ns = self.k * self.dt_ns
        self.t_ns = ns
        if not all(np.isfinite(a).all() for a in (m.q, m.p1, m.p2, m.wrench, m.tool_position)):
            self.publish_diag([(2, "kiro_plant: state", f"non-finite plant state at step {self.k}: run stopped",
                                "kiro", [])])
            self.log.error(f"non-finite plant state at step {self.k}: run stopped")
            self.rc = 1
            return False
        self.send(T.CLOCK, ns)
        self.send(T.JOINT_STATES, ns, m.q, m.actuator_force)
        self.send(T.CHAMBER_PRESSURES, ns, m.p1, m.p2)
        self.send(T.WRENCH, ns, m.wrench)
        self.send(T.EE_POSE, ns, m.tool_position, m.tool_quaternion)
        self.send(T.WALL_POSITION, ns, m.wall_x)
        return True

    # --- loop ----------------------------------------------------------------------------------------
    def graph_ready(self) -> bool:
        return self.ready() and set(PEERS) <= self.heard

    def waiting_for(self) -> list[str]:
        return super().waiting_for() + [f"'{T.GRAPH_READY}' on {T.DIAGNOSTICS} from {n}"
                                        for n in PEERS if n not in self.heard]

    def spin(self) -> int:
        while self.running and not self.graph_ready():
            self.loop.spin_once(0.05)
            self.report_waiting()
        if not self.running:
            return 0
        self.node.destroy_subscription(self._diag_sub)
        self.started = True
        self.publish_diag([(0, "kiro_plant: graph", T.GRAPH_STEPPING, "kiro", [("periods", str(self.n_steps - 1))])])
        self.log.info(f"graph ready, {self.mode} run of {self.n_steps - 1} periods")
        if self.mode == "lockstep":
            plant_loop.run_lockstep(self, float(self.cfg["graph.lockstep_cmd_timeout_s"]))
        else:
            # Its inputs are polled, not in the wait set: the command is needed only when the period is stepped (the
            # newest then is the one a wake-up at its arrival would have stored), and the reference not at all in
            # realtime. One wake-up per period instead of one per arrival (three: deadline, command, reference).
            self.loop.set_polled([T.VALVE_COMMAND, T.JOINT_REFERENCE])
            plant_loop.run_realtime(self)
        return self.rc

    def report_watchdog(self, events: list[str], age: float) -> None:
        """The watchdog's events: valves_enabled (latched) on a change of it, and the status on /diagnostics."""
        for e in events:
            if e in ("enabled", "disabled"):
                self.send(T.VALVES_ENABLED, self.t_ns, self.watchdog.enabled)
            self.publish_diag([self.watchdog.status(age, self.k)])

    # --- the PlantHost of runtime/plant_loop.py --------------------------------------------------------------
    def reset(self) -> Measurement:
        return self.plant.reset()

    def step(self, u: np.ndarray) -> Measurement:
        return self.plant.step(u)

    def spin_once(self, timeout_s: float) -> None:
        self.loop.spin_once(timeout_s)

    def poll(self) -> None:
        self.loop.poll()

    def log_error(self, message: str) -> None:
        self.log.error(message)

    def timing_status(self, final: dict | None = None):
        level, name, msg, hw, values = super().timing_status(final)
        return level, name, msg, hw, values + [(k, str(v)) for k, v in self.extra_stats().items()]

    def extra_stats(self) -> dict:
        out = {"steps": self.k + 1, "sim_time_s": round(max(self.k, 0) * self.dt, 6)}
        wall = getattr(self, "wall_s", None)
        if wall:
            out["wall_time_s"] = round(wall, 4)
            out["realtime_factor"] = round(max(self.k, 0) * self.dt / wall, 4)
        out.update({"watchdog_trips": self.watchdog.trips, "valve_resumes": self.watchdog.resumes})
        if self.mode == "realtime":
            out["skipped_periods"] = self.skipped
        if self.mode == "realtime" and self.ages:
            a = self.ages.values()
            out.update({
                        "cmd_age_p50_ms": round(float(np.median(a[np.isfinite(a)])) * 1e3, 4)
                        if np.isfinite(a).any() else None,
                        "cmd_older_than_2ms_fraction": round(float(np.mean(a > 0.002)), 5)})
        return out


def main(argv: list[str] | None = None) -> int:
    return run_main(PlantNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
