"""In-process engine: plant → estimator → inner loop, and the outer loop beside them, in one loop.

The data flow and delays are exactly those of the node graph in lockstep mode (docs/architecture.md):

    period k (t_k = k dt):
      plant        publishes measurement m_k (state after holding u_{k−1} over [t_{k−1}, t_k])
      estimator    z_k = SOED(q_k)
      controller   u_k = inner(q_k, z_k, P_k, wrench_k, r_{k−1})
      impedance    r_k = outer(t_k, wrench_k, q_k)           (joint reference, stamped t_{k+1})
      plant        holds u_k over [t_k, t_{k+1}]

The controller uses the reference of the previous period because in the node graph the outer
loop runs beside the inner loop, not in front of it (it is off the 1 kHz critical path); r_{−1} is
the initial configuration at rest. A lockstep ROS run therefore reproduces this engine number for
number, and both write the same topics (``sink``). The order and the offsets are the graph's one description of a
period, :data:`kiro_hydraulic.topics.PERIOD` (test_graph_period.py checks this loop against it).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from kiro_hydraulic import topics as T
from kiro_hydraulic.config import ConfigError, changed_parameters, parse_faults
from kiro_hydraulic.control.inner import inner_law
from kiro_hydraulic.control.outer import OuterLoop
from kiro_hydraulic.model.plant import Measurement, Plant
from kiro_hydraulic.runtime.controller import ControllerSupervisor
from kiro_hydraulic.runtime.estimator import EstimatorSupervisor
from kiro_hydraulic.runtime.faults import MeasurementFaults
from kiro_hydraulic.runtime.impedance import ImpedanceSupervisor
from kiro_hydraulic.runtime.inputs import CheckedSensors


class Diverged(ConfigError):
    """The run's state became non-finite: a configuration the integration cannot resolve. A
    :class:`ConfigError` (one line, exit 2, no traceback), raised at the first such period."""


@dataclass
class Trace:
    """Every period's signals as arrays (row k = time t_k); SI units, base frame."""

    n: int
    t: np.ndarray = field(init=False)
    q: np.ndarray = field(init=False)  # measured joint angles [rad]
    q_est: np.ndarray = field(init=False)  # SOED z0, z1, z2
    qd_est: np.ndarray = field(init=False)
    qdd_est: np.ndarray = field(init=False)
    q_ref: np.ndarray = field(init=False)  # joint reference used by the controller at t_k
    qd_ref: np.ndarray = field(init=False)
    qdd_ref: np.ndarray = field(init=False)
    p1: np.ndarray = field(init=False)
    p2: np.ndarray = field(init=False)
    actuator_force: np.ndarray = field(init=False)
    valve: np.ndarray = field(init=False)  # command u_k [V]
    wrench: np.ndarray = field(init=False)  # [N, N·m]
    x: np.ndarray = field(init=False)  # tool position (true) [m]
    quat: np.ndarray = field(init=False)
    held_quat: np.ndarray = field(init=False)  # orientation the outer loop holds (x, y, z, w)
    x_desired: np.ndarray = field(init=False)
    x_ref: np.ndarray = field(init=False)
    wall_x: np.ndarray = field(init=False)
    tank_energy: np.ndarray = field(init=False)
    switches: np.ndarray = field(init=False)  # alpha, beta, gamma, phi
    tank_flags: np.ndarray = field(init=False)  # detected, armed

    def __post_init__(self):
        n = self.n
        self.t = np.zeros(n)
        for name in ("q", "q_est", "qd_est", "qdd_est", "q_ref", "qd_ref", "qdd_ref", "p1", "p2",
                     "actuator_force", "valve", "wrench"):
            setattr(self, name, np.zeros((n, 6)))
        for name in ("x", "x_desired", "x_ref"):
            setattr(self, name, np.zeros((n, 3)))
        self.quat = np.zeros((n, 4))
        self.held_quat = np.zeros((n, 4))
        self.wall_x = np.zeros(n)
        self.tank_energy = np.zeros(n)
        self.switches = np.zeros((n, 4))
        self.tank_flags = np.zeros((n, 2))


class Engine:
    """Steps plant, SOED, inner and outer loop for ``scenario.duration_s``; optional ``sink`` records."""

    def __init__(self, cfg, variant: str | None = None):
        self.cfg = cfg
        self.variant = variant or cfg["controller.variant"]
        self.plant = Plant(cfg)
        self.arm = self.plant.arm
        self.dt = self.plant.dt
        self.dt_ns = int(round(self.dt * 1e9))  # the period as the graph stamps it [ns]
        # the nodes' supervision, as the lockstep nodes run it (runtime/)
        self.estimator = EstimatorSupervisor(cfg, withhold_frozen=False)
        self.inner = inner_law(cfg, self.arm, self.plant.hp)
        self.controller = ControllerSupervisor(self.inner)
        self.outer = OuterLoop(cfg, self.arm, self.plant.q0, self.variant)
        self.impedance = ImpedanceSupervisor(self.outer, self.plant.q0, self.dt)
        try:  # graph.inject: the plant's measurements falsified as its node publishes them (kiro sim --inject)
            self.faults = parse_faults(cfg["graph.inject"])
            MeasurementFaults(self.faults, self.dt_ns)
        except ValueError as err:
            raise ConfigError(f"graph.inject: {err}") from None
        self.n_steps = int(round(float(cfg["scenario.duration_s"]) / self.dt)) + 1
        # compile (or load from numba's cache, ~10 ms each) every kernel of the loop before any timing;
        # run() resets all four
        m = self.plant.step(np.zeros(6))
        self.inner.step(m.q, np.zeros(6), m.p1, m.p2, m.wrench, self.plant.q0, np.zeros(6), np.zeros(6))
        self.outer.step(0.0, m.wrench, m.q)

    def run(self, sink=None, progress=None, param_at=()) -> tuple[Trace, dict]:
        """Run the scenario; return the trace and timing info (wall time, real-time factor).

        ``param_at``: live parameter changes ``[(t_s, {name: value}), ...]``, each applied to the outer
        loop (:meth:`OuterLoop.retune`) at the start of the period t_s [s] (rounded to a period), as
        kiro_impedance applies a ``ros2 param set`` at the period boundary it announces on /diagnostics.

        With ``graph.inject`` (freeze, offset: :class:`~kiro_hydraulic.runtime.faults.MeasurementFaults`) the
        trace holds the measurements as published (falsified), the laws get them through the nodes' input checks
        (:class:`~kiro_hydraulic.runtime.inputs.CheckedSensors`), and the info also has ``injections`` (each fault's
        figures, as kiro run lists them), ``input_events`` (the checks' counts) and ``statuses`` (the sensor-fault
        statuses, ``[t_s, level, name, message]``). Without faults the checks are left out: a clean measurement
        passes every one (the lockstep graph reproduces this engine bit for bit, checks and all), and they would
        cost the engine about a sixth of its speed (docs/decisions/0026).
        """
        changes = {}
        cfg = self.cfg
        for t_s, values in param_at:
            k = int(round(float(t_s) / self.dt))
            changes.setdefault(k, {}).update(values)
        m: Measurement = self.plant.reset()
        self.estimator.reset()
        self.controller.reset()
        self.outer.reset(self.plant.q0)
        self.impedance.reset()
        faults = MeasurementFaults(self.faults, self.dt_ns) if self.faults else None
        checks = CheckedSensors(cfg) if faults else None
        ref = self.outer.initial_reference()  # r_{-1}
        tr = self.trace = Trace(self.n_steps)
        self.steps_done = 0
        no_faults: frozenset = frozenset()
        hold = False
        wall0 = time.perf_counter()
        for k in range(self.n_steps):
            t = k * self.dt
            ns = k * self.dt_ns
            if faults is None:
                q, p, w = m.q, (m.p1, m.p2), m.wrench
                sensor_faults = no_faults
            else:
                m = self._published(faults, ns, m)
                try:
                    q, p, w, hold = checks.period(ns, m)
                except ValueError as err:
                    raise ConfigError(f"graph.inject: {err}") from None
                sensor_faults = checks.guard.faults
            est, est_events = self.estimator.step(ns, q)
            if checks is not None:  # counted as kiro_estimator counts them (a clean run has none)
                for e in est_events:
                    if e.count:
                        checks.guard.note(T.JOINT_STATES, e.kind, e.count)
            u, u_events = self.controller.command(q, est.z1, p, w, ref, sensor_faults)
            t_task = self.impedance.period(ns, hold)
            if k in changes:
                cfg = cfg.with_overrides(changes[k])
                self.outer.retune(cfg, t_task)
            new_ref, r_events = self.impedance.reference(t_task, w, q, hold)
            self.record_period(tr, k, t, m, (est.z0, est.z1, est.z2), ref, u)
            self.steps_done = k + 1
            if sink is not None:
                sink.record(k, tr)
            if progress is not None and k % 1000 == 0:
                progress(k, self.n_steps)
            ref = new_ref
            if u_events or r_events:  # the nodes would centre the valves / hold the reference: here a bad config
                raise Diverged(self._diverged_text(t, "the control"))
            if k + 1 < self.n_steps:
                m = self.plant.step(u)
                if not (np.isfinite(m.q).all() and np.isfinite(m.p1).all() and np.isfinite(m.p2).all()):
                    raise Diverged(self._diverged_text(t + self.dt, "the plant"))
        wall = time.perf_counter() - wall0
        sim_time = (self.n_steps - 1) * self.dt
        info = {"sim_time_s": sim_time, "wall_time_s": wall, "realtime_factor": sim_time / wall}
        if faults is not None:
            faults.finish((self.n_steps - 1) * self.dt_ns)
            info["injections"] = faults.summaries()
            info["input_events"] = dict(sorted(checks.guard.counts.items()))
            info["statuses"] = [[round(ns * 1e-9, 6), level, name, msg] for ns, level, name, msg in
                                checks.reports.statuses if name.endswith(": sensor fault")]
        return tr, info

    @staticmethod
    def _published(faults: MeasurementFaults, ns: int, m: Measurement) -> Measurement:
        """The measurement of period ``ns`` as the plant node publishes it through ``faults``."""
        q, force = faults.publish(ns, T.JOINT_STATES, [m.q, m.actuator_force])
        p1, p2 = faults.publish(ns, T.CHAMBER_PRESSURES, [m.p1, m.p2])
        (w,) = faults.publish(ns, T.WRENCH, [m.wrench])
        return replace(m, q=q, actuator_force=force, p1=p1, p2=p2, wrench=w)

    def _diverged_text(self, t: float, what: str) -> str:
        return (f"{what} diverged at t = {t:.3f} s (NaN or inf in its state): the configuration is beyond what "
                f"the integration resolves (plant.dt_s = {self.cfg['plant.dt_s']:g}, plant.substeps = "
                f"{self.cfg['plant.substeps']}); parameters changed from the shipped {self.cfg['scenario.name']}: "
                f"{changed_parameters(self.cfg)}")

    def record_period(self, tr: Trace, k, t, m: Measurement, z, ref, u) -> None:
        """Row ``k`` of the trace: period t [s], its measurement, estimate, reference, command and outer state."""
        s = self.outer.state
        tr.t[k] = t
        tr.q[k], tr.p1[k], tr.p2[k], tr.actuator_force[k], tr.wrench[k] = m.q, m.p1, m.p2, m.actuator_force, m.wrench
        tr.x[k], tr.quat[k], tr.wall_x[k] = m.tool_position, m.tool_quaternion, m.wall_x
        tr.q_est[k], tr.qd_est[k], tr.qdd_est[k] = z
        tr.q_ref[k], tr.qd_ref[k], tr.qdd_ref[k] = ref
        tr.valve[k] = u
        tr.x_desired[k], tr.x_ref[k], tr.held_quat[k] = s.x_desired, s.x_ref, s.held_orientation
        tr.tank_energy[k] = s.tank_energy
        tr.switches[k] = (s.alpha, s.beta, s.gamma, s.phi)
        tr.tank_flags[k] = (s.detected, s.armed)
