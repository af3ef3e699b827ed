"""The plant: KIRO arm + six valve-controlled actuators + the scenario's wall.

State ``y`` (24): joint angles q [rad], velocities q̇ [rad/s], cap-side pressures P1 [Pa],
rod-side pressures P2 [Pa]. Input: six valve voltages [V], held over each control period (the
valve amplifier's zero-order hold). The oil columns make the ODE stiff (tens to hundreds of Hz),
so each period is integrated with ``substeps`` classical RK4 steps inside one compiled call;
``test_plant.py`` compares the result with ``scipy.integrate.solve_ivp(method='Radau')`` on the
same right-hand side assembled from Pinocchio's ABA.

What the plant returns is what real sensors measure (:class:`Measurement`): encoders (q),
pressure transducers (P1, P2, hence actuator force), the F/T sensor (wrench at the tool in the
base frame), optionally with configured noise. Velocities are *not* measured: the estimator
differentiates q.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numba import njit

from kiro_hydraulic.config import ConfigError, changed_parameters
from kiro_hydraulic.model import environment as env_mod
from kiro_hydraulic.model import hydraulics as hyd
from kiro_hydraulic.model import rigid_body as rb
from kiro_hydraulic.model.arm import KiroArm

N = 6
PROBE_PERIODS = 50  # start-up check: periods the plant is held with centred valves (Plant._check_integrable)


@dataclass(frozen=True)
class Measurement:
    """Sensor readings at time ``t`` [s] (end of a control period)."""

    t: float
    q: np.ndarray  # encoder angles [rad]
    p1: np.ndarray  # cap-side pressures [Pa]
    p2: np.ndarray  # rod-side pressures [Pa]
    actuator_force: np.ndarray  # A1 P1 − A2 P2 from the measured pressures [N | N·m]
    wrench: np.ndarray  # (Fx, Fy, Fz, Mx, My, Mz) the tool exerts on the wall, base frame [N, N·m]
    tool_position: np.ndarray  # true tool position [m] (ground truth, for logging)
    tool_quaternion: np.ndarray  # true tool orientation (x, y, z, w)
    wall_x: float  # wall position [m] (ground truth, for logging)


@njit(cache=True)
def plant_rhs(t, y, u, Rp, pp, tool, mass, com, inertia, armature, gravity, geom, chamber, scal, env):
    """dy/dt of the plant (compiled). Returns ``(dy, f_ext)``."""
    q = y[0:6]
    v = y[6:12]
    p1 = y[12:18]
    p2 = y[18:24]
    R, o = rb.kinematics(q, Rp, pp, tool)
    c, Iw = rb.world_inertia(R, o, com, inertia)
    f_ext = env_mod.contact_force(o[6], rb.tool_velocity(v, R, o), t, env)
    xa, ja = hyd.actuator_position(q, geom)
    xa_dot = ja * v
    tau = hyd.joint_torque(p1, p2, xa, xa_dot, ja, geom, chamber, scal)
    acc = rb.forward_dynamics(v, tau, f_ext, R, o, c, Iw, mass, armature, gravity)
    dp1, dp2 = hyd.pressure_rates(u, p1, p2, xa, xa_dot, geom, chamber, scal)
    dy = np.empty(24)
    dy[0:6] = v
    dy[6:12] = acc
    dy[12:18] = dp1
    dy[18:24] = dp2
    return dy, f_ext


@njit(cache=True)
def plant_advance(t0, dt, substeps, y, u, Rp, pp, tool, mass, com, inertia, armature, gravity, geom,
                  chamber, scal, env):
    """Advance the state by ``dt`` with ``substeps`` RK4 steps, valve input held (compiled).

    After each step a chamber pressure below the cavitation floor (``hydraulics.P_VAPOUR``) or above the
    relief pressure is set to it: the right-hand side stops a pressure at either, but a step taken with the
    derivative from inside (β/V·Q reaches 1e10 Pa/s: bars per sub-step) lands beyond."""
    h = dt / substeps
    y = y.copy()
    for k in range(substeps):
        t = t0 + k * h
        k1, _ = plant_rhs(t, y, u, Rp, pp, tool, mass, com, inertia, armature, gravity, geom, chamber, scal, env)
        k2, _ = plant_rhs(t + 0.5 * h, y + 0.5 * h * k1, u, Rp, pp, tool, mass, com, inertia, armature,
                          gravity, geom, chamber, scal, env)
        k3, _ = plant_rhs(t + 0.5 * h, y + 0.5 * h * k2, u, Rp, pp, tool, mass, com, inertia, armature,
                          gravity, geom, chamber, scal, env)
        k4, _ = plant_rhs(t + h, y + h * k3, u, Rp, pp, tool, mass, com, inertia, armature, gravity, geom,
                          chamber, scal, env)
        y += (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        for i in range(2 * N, 4 * N):  # cavitation and relief valves (an RK4 step overshoots either)
            y[i] = min(max(y[i], hyd.P_VAPOUR), scal[9])
    return y


class Plant:
    """Arm + hydraulics + wall, stepped one control period at a time.

    ``step(u)`` holds the valve voltages ``u`` [V] for ``dt`` and returns the sensor readings at
    the end of the period. The clock is an integer step counter so times stay exact multiples of
    ``dt`` (a contact loss at 7.62 s happens at exactly step 7620).
    """

    def __init__(self, cfg, arm: KiroArm | None = None):
        self.cfg = cfg
        self.arm = arm or KiroArm.from_config(cfg)
        self.hp = hyd.HydraulicParams.from_config(cfg)
        self.dt = float(cfg["plant.dt_s"])
        self.substeps = int(cfg["plant.substeps"])
        Rp, pp, mass, com, inertia, armature, gravity, tool = self.arm.arrays
        self.model_args = (Rp, pp, tool, mass, com, inertia, armature, gravity, self.hp.geometry(),
                           self.hp.chamber(), self.hp.scalars(), env_mod.environment_vector(cfg))
        """The compiled model's arrays, in the order :func:`plant_rhs` and :func:`plant_advance` take them
        after the state and the valve voltages (benchmarks call the kernels with them)."""
        self.env = self.model_args[-1]
        self._noise = (float(cfg["sensors.encoder_noise_rad"]), float(cfg["sensors.pressure_noise_pa"]),
                       float(cfg["sensors.force_noise_n"]))
        self._rng = np.random.default_rng(int(cfg["sensors.seed"]))
        self.q0 = initial_configuration(cfg, self.arm)
        self._check_integrable()
        self.reset()

    def _check_integrable(self, periods: int = PROBE_PERIODS) -> None:
        """Start-up check: hold the valves centred for ``periods`` periods from the initial state; a state
        that turns NaN or inf means the integration (plant.dt_s, plant.substeps) cannot resolve these
        parameters — a ConfigError naming the suspects, before anything runs. The state is reset after."""
        self.reset()
        for _ in range(periods):
            self.step(np.zeros(N))
            if not np.isfinite(self.y).all():
                raise ConfigError(
                    f"the plant, held with centred valves from its initial state, diverged within {self.k} periods "
                    f"(NaN or inf): these parameters are beyond what the integration resolves (plant.dt_s = "
                    f"{self.dt:g}, plant.substeps = {self.substeps}); parameters changed from the shipped "
                    f"{self.cfg['scenario.name']}: {changed_parameters(self.cfg)}")

    # --- state ------------------------------------------------------------------------------
    def reset(self, y0: np.ndarray | None = None) -> Measurement:
        """Start at rest in the initial configuration with pressures that hold it against gravity."""
        self.k = 0
        self._rng = np.random.default_rng(int(self.cfg["sensors.seed"]))
        self.y = self.initial_state() if y0 is None else np.asarray(y0, dtype=float).copy()
        self.u = np.zeros(N)
        return self.measure()

    def initial_state(self) -> np.ndarray:
        p1, p2 = resting_pressures(self.arm, self.hp, self.q0)
        return np.concatenate([self.q0, np.zeros(N), p1, p2])

    @property
    def t(self) -> float:
        return self.k * self.dt

    # --- stepping ---------------------------------------------------------------------------
    def step(self, u) -> Measurement:
        """Hold valve voltages ``u`` [V] for one period; return the sensors at the period's end."""
        self.u = np.asarray(u, dtype=float).copy()
        self.y = plant_advance(self.t, self.dt, self.substeps, self.y, self.u, *self.model_args)
        self.k += 1
        return self.measure()

    def rhs(self, t: float, y: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The compiled right-hand side (for reference integrators and tests)."""
        return plant_rhs(t, np.asarray(y, float), np.asarray(u, float), *self.model_args)[0]

    def rhs_pinocchio(self, t: float, y: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The same right-hand side with the rigid-body part from Pinocchio's ABA (reference)."""
        q, v, p1, p2 = y[0:6], y[6:12], y[12:18], y[18:24]
        geom, chamber, scal = self.model_args[8:11]
        p_tool, _ = self.arm.tool_pose(q)
        v_tool = self.arm.jacobian(q)[:3] @ v
        f_ext = env_mod.contact_force(p_tool, v_tool, t, self.env)
        xa, ja = hyd.actuator_position(q, geom)
        tau = hyd.joint_torque(p1, p2, xa, ja * v, ja, geom, chamber, scal)
        acc = self.arm.forward_dynamics(q, v, tau, np.concatenate([f_ext, np.zeros(3)]))
        dp1, dp2 = hyd.pressure_rates(np.asarray(u, float), p1, p2, xa, ja * v, geom, chamber, scal)
        return np.concatenate([v, acc, dp1, dp2])

    # --- sensors ----------------------------------------------------------------------------
    def measure(self) -> Measurement:
        q, v, p1, p2 = self.y[0:6], self.y[6:12], self.y[12:18], self.y[18:24]
        p_tool, quat, v_tool = rb.tool_state(q, v, *self.model_args[0:3])  # compiled, same model as arm.tool_pose
        f = env_mod.contact_force(p_tool, v_tool, self.t, self.env)
        n_q, n_p, n_f = self._noise
        if n_q or n_p or n_f:
            q = q + n_q * self._rng.standard_normal(N)
            p1 = p1 + n_p * self._rng.standard_normal(N)
            p2 = p2 + n_p * self._rng.standard_normal(N)
            f = f + n_f * self._rng.standard_normal(3)
        chamber = self.model_args[9]
        return Measurement(
            t=self.t,
            q=q.copy(),
            p1=p1.copy(),
            p2=p2.copy(),
            actuator_force=hyd.actuator_force(p1, p2, chamber),
            wrench=np.concatenate([f, np.zeros(3)]),
            tool_position=p_tool,
            tool_quaternion=quat,
            wall_x=float(env_mod.wall_position(self.t, self.env)),
        )


def resting_pressures(arm: KiroArm, hp: hyd.HydraulicParams, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Chamber pressures P1, P2 [Pa] that hold the arm at rest at ``q`` [rad] against gravity: the plant's
    initial pressures (at ``q0``), which a controller can also use to warm up its law without a plant."""
    _, ja = hyd.actuator_position(q, hp.geometry())
    return hyd.holding_pressures(arm.gravity(q) / ja, hp)


def initial_configuration(cfg, arm: KiroArm) -> np.ndarray:
    """Joint angles placing the tool at ``task.x_initial_mm`` with orientation ``task.tool_rpy_deg``."""
    R = pin.utils.rpyToMatrix(*np.deg2rad(cfg["task.tool_rpy_deg"]))
    p = np.asarray(cfg["task.x_initial_mm"]) * 1e-3
    try:
        q = arm.inverse_kinematics(p, R, np.deg2rad(cfg["robot.q_initial_guess_deg"]))
    except RuntimeError as err:  # no joint angles reach the pose: a parameter error, not a crash
        shown = ", ".join(f"{v:g}" for v in cfg["task.x_initial_mm"])
        raise ConfigError(f"parameter 'task.x_initial_mm' = [{shown}] is not reachable with tool orientation "
                         f"task.tool_rpy_deg: {err}") from None
    lower, upper = arm.params.lower, arm.params.upper
    if np.any(q < lower) or np.any(q > upper):
        raise ConfigError(f"parameter 'task.x_initial_mm': its initial configuration {np.rad2deg(q).round(2)} deg "
                         "is outside the joint limits")
    return q
