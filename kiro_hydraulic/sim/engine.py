"""In-process engine: plant → estimator → inner loop, and the outer loop beside them, in one loop.

The data flow and delays are exactly those of the node graph in lockstep mode (docs/architecture.md):

    period k (t_k = k dt):
      plant        publishes measurement m_k (state after holding u_{k−1} over [t_{k−1}, t_k])
      estimator    z_k = SOED(q_k)
      impedance    r_k = outer(t_k, wrench_k, q_k)           (joint reference)
      controller   u_k = inner(q_k, z_k, P_k, wrench_k, r_{k−1})
      plant        holds u_k over [t_k, t_{k+1}]

The controller uses the reference of the previous period because in the node graph the outer
loop runs beside the inner loop, not in front of it (it is off the 1 kHz critical path); r_{−1} is
the initial configuration at rest. A lockstep ROS run therefore reproduces this engine number for
number, and both write the same topics (``sink``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from kiro_hydraulic.config import ConfigError, changed_parameters
from kiro_hydraulic.control.inner import inner_law
from kiro_hydraulic.control.outer import OuterLoop
from kiro_hydraulic.model.plant import Measurement, Plant
from kiro_hydraulic.runtime.estimator import EstimatorSupervisor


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
        self.estimator = EstimatorSupervisor(cfg, withhold_frozen=False)  # as the lockstep kiro_estimator
        self.inner = inner_law(cfg, self.arm, self.plant.hp)
        self.outer = OuterLoop(cfg, self.arm, self.plant.q0, self.variant)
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
        """
        changes = {}
        cfg = self.cfg
        for t_s, values in param_at:
            k = int(round(float(t_s) / self.dt))
            changes.setdefault(k, {}).update(values)
        m: Measurement = self.plant.reset()
        self.estimator.reset()
        self.inner.reset()
        self.outer.reset(self.plant.q0)
        ref = self.outer.initial_reference()  # r_{-1}
        tr = self.trace = Trace(self.n_steps)
        self.steps_done = 0
        wall0 = time.perf_counter()
        for k in range(self.n_steps):
            t = k * self.dt
            est, _events = self.estimator.step(k * self.dt_ns, m.q)
            z0, z1, z2 = est.z0, est.z1, est.z2
            u = self.inner.step(m.q, z1, m.p1, m.p2, m.wrench, *ref)
            if k in changes:
                cfg = cfg.with_overrides(changes[k])
                self.outer.retune(cfg, t)
            new_ref = self.outer.step(t, m.wrench, m.q)
            self.record_period(tr, k, t, m, (z0, z1, z2), ref, u)
            self.steps_done = k + 1
            if sink is not None:
                sink.record(k, tr)
            if progress is not None and k % 1000 == 0:
                progress(k, self.n_steps)
            ref = new_ref
            if not (np.isfinite(u).all() and np.isfinite(new_ref[0]).all()):
                raise Diverged(self._diverged_text(t, "the control"))
            if k + 1 < self.n_steps:
                m = self.plant.step(u)
                if not (np.isfinite(m.q).all() and np.isfinite(m.p1).all() and np.isfinite(m.p2).all()):
                    raise Diverged(self._diverged_text(t + self.dt, "the plant"))
        wall = time.perf_counter() - wall0
        sim_time = (self.n_steps - 1) * self.dt
        return tr, {"sim_time_s": sim_time, "wall_time_s": wall, "realtime_factor": sim_time / wall}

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
