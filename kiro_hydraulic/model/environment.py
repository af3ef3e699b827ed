"""The environment of each scenario: a spring wall normal to +x, optionally rippled, with friction.

Wall position (paper eq. 50–51, plus a ramp), SI units (m, s)::

    x_env(t) = x_w + A sin(2π t / T)   for t < min(t_ripple_end, t_loss)   (A = 0 for the step wall)
             = x_w                     for t_ripple_end ≤ t < t_loss
             = x_w + (x_after − x_w) s(t)   for t ≥ t_loss,  s(t) = min(1, (t − t_loss) / T_ramp)
             = x_after                 for t ≥ t_loss + T_ramp   (T_ramp = 0: the paper's step)

``x_after > x_w`` moves the wall away from the tool (a contact loss if far enough: a step, or a
recession over ``T_ramp``); ``x_after < x_w`` moves it towards the tool (an impact). The ripple stops at
the wall event.

The wall is a spring acting only in contact (Table 3: K_e = 2000 N/m). ``contact_force`` returns
F_ext, the force the tool exerts on the wall, in the base frame: ``F_x = K_e (x − x_env)`` when
``x > x_env``. Case 3 (eq. 52) adds friction along z proportional to the normal force,
``F_z = μ F_x tanh(v_z / V_FRICTION)``: it opposes the tool's sliding (regularised Coulomb, so
the force is continuous at v_z = 0, which a fixed-step integrator needs).
"""

from __future__ import annotations

import numpy as np
from numba import njit

V_FRICTION = 1e-3  # m/s: regularisation speed of the Coulomb friction
# layout of the packed parameter vector used by the compiled kernels
WALL_X, LOSS_T, WALL_AFTER, RIPPLE_A, RIPPLE_T, RIPPLE_END, K_E, MU, RAMP_T = range(9)


def environment_vector(cfg) -> np.ndarray:
    """Packed environment parameters (SI) from a validated config."""
    return np.array(
        [
            cfg["scenario.wall_x_mm"] * 1e-3,
            cfg["scenario.loss_time_s"],
            cfg["scenario.wall_x_after_mm"] * 1e-3,
            cfg["scenario.ripple_amplitude_mm"] * 1e-3,
            cfg["scenario.ripple_period_s"],
            cfg["scenario.ripple_end_s"],
            cfg["environment.wall_stiffness_n_per_m"],
            cfg["scenario.friction_ratio"],
            cfg["scenario.wall_ramp_s"],
        ]
    )


@njit(cache=True)
def wall_position(t, env):
    """x_env(t) [m]. ``t`` is compared with a 1e-9 s tolerance so a loss at 7.62 s acts at that tick."""
    if t >= env[LOSS_T] - 1e-9:
        since = t - env[LOSS_T]
        if since >= env[RAMP_T] - 1e-9:
            return env[WALL_AFTER]
        return env[WALL_X] + (env[WALL_AFTER] - env[WALL_X]) * max(since, 0.0) / env[RAMP_T]
    if t < env[RIPPLE_END] - 1e-9:
        return env[WALL_X] + env[RIPPLE_A] * np.sin(2.0 * np.pi * t / env[RIPPLE_T])
    return env[WALL_X]


@njit(cache=True)
def contact_force(p_tool, v_tool, t, env):
    """F_ext [N] in the base frame for tool position ``p_tool`` [m] and velocity ``v_tool`` [m/s]."""
    f = np.zeros(3)
    depth = p_tool[0] - wall_position(t, env)
    if depth > 0.0:
        f[0] = env[K_E] * depth
        f[2] = env[MU] * f[0] * np.tanh(v_tool[2] / V_FRICTION)
    return f
