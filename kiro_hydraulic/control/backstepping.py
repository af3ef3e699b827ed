"""Inner loop: adaptive backstepping sliding-mode control of the hydraulic arm (eq. 9–27).

Inputs per period: measured joint angles q [rad], the estimator's velocity q̇ [rad/s], measured
chamber pressures P1, P2 [Pa], the measured tool wrench F_ext [N, N·m] (base frame), and the joint
reference (q_d, q̇_d, q̈_d) from the outer loop. Output: six valve voltages [V], saturated.

Step 1 (joint level) gives the desired joint torque τ_d (eq. 16). Convention for the actuator
level (docs/equations.md §3, open point): with J_a = diag(∂x_ai/∂q_i), τ = J_a y3, so the desired
actuator force is ``y3d = τ_d / J_a`` (N for cylinders, N·m for the rotary actuator, J_a6 = 1).
Step 2 inverts the pressure dynamics (eq. 24). ``ẏ3d`` comes from a first-order filtered
derivative of y3d (cut-off ``inner.y3d_derivative_cutoff_hz``), since differentiating τ_d
analytically would need q⃛.

Adaptive laws (restored signs, docs/equations.md §3): dΔ̂/dt = −K_Δ s1 − η_Δ sign(s1) and
dĈ/dt = K_C Ψ e3 + η_C Ψ sign(e3), integrated with forward Euler. Two deployment guards the
paper does not need in simulation but a real controller has (docs/control.md): adaptation is
frozen on a joint while its valve command saturates (anti-windup), and Δ̂ and Ĉ are projected
onto bounded sets (|Δ̂| ≤ ``DELTA_MAX``, 0 ≤ Ĉ ≤ ``CLEAK_MAX``), which keeps them bounded
whatever the excitation.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from kiro_hydraulic.model import hydraulics as hyd
from kiro_hydraulic.model import rigid_body as rb
from kiro_hydraulic.model.arm import KiroArm

N = 6
DELTA_MAX = 2000.0  # N·m: bound of the lumped-uncertainty estimate
CLEAK_MAX = 1e-11  # m³/(s·Pa): bound of the leakage estimate


class BacksteppingController:
    """Adaptive backstepping SMC; explicit state Δ̂, Ĉ_leak and the y3d derivative filter."""

    def __init__(self, cfg, arm: KiroArm, hp: hyd.HydraulicParams | None = None):
        self.arm = arm
        self.hp = hp or hyd.HydraulicParams.from_config(cfg)
        self.dt = float(cfg["plant.dt_s"])
        # rows in the order backstepping_law reads them
        rows = ("K1", "lambda1", "eta1", "K2", "eta2", "K_delta", "eta_delta", "K_cleak", "eta_cleak")
        self._gains = np.array([cfg[f"inner.{k}"] for k in rows], dtype=float)
        self.sigma1 = float(cfg["inner.sigma1"])
        self.sigma2 = float(cfg["inner.sigma2"])
        self.w_c = 2.0 * np.pi * float(cfg["inner.y3d_derivative_cutoff_hz"])
        self._geom, self._chamber, self._scal = self.hp.geometry(), self.hp.chamber(), self.hp.scalars()
        Rp, pp, mass, com, inertia, armature, gravity, tool = arm.arrays
        self._rb = (Rp, pp, tool, mass, com, inertia, armature, gravity)  # for rigid_body.joint_space_terms
        self.reset()

    def reset(self) -> None:
        self.delta_hat = np.zeros(N)
        self.cleak_hat = np.zeros(N)
        self._y3d_filt: np.ndarray | None = None
        self.last = {}

    def step(self, q, qd, p1, p2, wrench, q_d, qd_d, qdd_d) -> np.ndarray:
        """Valve voltages [V] for one period (eq. 11–27). Also fills ``self.last`` for logging.

        M, G, J at the measured q come from the compiled :func:`rigid_body.joint_space_terms` (the Pinocchio
        model's arrays, checked against Pinocchio in test_plant.py), C(q, q̇) with the estimated q̇ from
        Pinocchio; the algebra of eq. 11–27 runs in the compiled :func:`backstepping_law` (same formulas,
        one call instead of ~80 numpy operations).
        """
        q, qd = np.asarray(q, float), np.asarray(qd, float)
        M, G, J = rb.joint_space_terms(q, *self._rb)
        C = self.arm.coriolis(q, qd)
        first = self._y3d_filt is None
        filt = np.zeros(N) if first else self._y3d_filt
        u_sat, u, s1, e3, tau_d, y3d, self.delta_hat, self.cleak_hat, self._y3d_filt = backstepping_law(
            q, qd, np.asarray(p1, float), np.asarray(p2, float), np.asarray(wrench, float),
            np.asarray(q_d, float), np.asarray(qd_d, float), np.asarray(qdd_d, float), M, C, G, J,
            self.delta_hat, self.cleak_hat, filt, first, self._gains, self.sigma1, self.sigma2, self.w_c, self.dt,
            self._geom, self._chamber, self._scal)
        self.last = {"s1": s1, "e3": e3, "tau_d": tau_d, "y3d": y3d, "u_unsat": u}
        return u_sat


@njit(cache=True)
def backstepping_law(q, qd, p1, p2, wrench, q_d, qd_d, qdd_d, M, C, G, J, delta_hat, cleak_hat, y3d_filt, first,
                     gains, sigma1, sigma2, w_c, dt, geom, chamber, scal):
    """Eq. 11–27 for one period (compiled). ``gains`` rows: K1, λ1, η1, K2, η2, K_Δ, η_Δ, K_C, η_C.

    Returns (u_sat, u, s1, e3, τ_d, y3d, Δ̂', Ĉ', y3d_filt'). The valve branch of g (eq. 10) is the sign of
    the numerator of eq. 24; g is floored so that a chamber at a pressure boundary cannot divide by zero.
    """
    K1, lam1, eta1, K2, eta2 = gains[0], gains[1], gains[2], gains[3], gains[4]
    K_delta, eta_delta, K_c, eta_c = gains[5], gains[6], gains[7], gains[8]
    u_max, beta, k_or, P_s, P_t = scal[0], scal[1], scal[2], scal[3], scal[4]
    # step 1: joint level (eq. 11-16)
    e1 = q - q_d
    e2 = qd - qd_d
    s1 = e2 + lam1 * e1
    y2s = qd_d - lam1 * e1
    y2s_dot = qdd_d - lam1 * e2
    tau_d = M @ y2s_dot + C @ y2s + G + J.T @ wrench + delta_hat - K1 * s1 - eta1 * np.tanh(s1 / sigma1)
    xa, ja = hyd.actuator_position(q, geom)
    y3d = tau_d / ja
    filt = y3d.copy() if first else y3d_filt
    y3d_dot = w_c * (y3d - filt)
    filt = filt + dt * y3d_dot
    # step 2: actuator level (eq. 20-24)
    y3 = hyd.actuator_force(p1, p2, chamber)
    e3 = y3 - y3d
    v1, v2 = hyd.chamber_volumes(xa, geom, chamber)
    A1, A2, K_v = chamber[0], chamber[1], chamber[6]
    psi1 = beta * A1 / v1
    psi2 = beta * A2 / v2
    f = -(A1 * psi1 + A2 * psi2) * ja * qd
    Psi = -(psi1 + psi2) * (p1 - p2)
    num = -f - Psi * cleak_hat + y3d_dot - K2 * e3 - eta2 * np.tanh(e3 / sigma2) - ja * s1
    u = np.empty(N)
    for i in range(N):
        if num[i] >= 0.0:
            sq1, sq2 = np.sqrt(max(P_s - p1[i], 0.0)), np.sqrt(max(p2[i] - P_t, 0.0))
        else:
            sq1, sq2 = np.sqrt(max(p1[i] - P_t, 0.0)), np.sqrt(max(P_s - p2[i], 0.0))
        g = k_or * K_v[i] * (psi1[i] * sq1 + psi2[i] * sq2)
        g = max(g, 1e-6 * k_or * K_v[i] * (psi1[i] + psi2[i]) * np.sqrt(P_s - P_t))
        u[i] = num[i] / g
    u_sat = np.minimum(np.maximum(u, -u_max), u_max)
    # adaptation (eq. 19, 27), frozen on saturated joints, projected onto bounded sets
    free = (np.abs(u) < u_max) * 1.0
    delta_new = np.minimum(np.maximum(delta_hat + free * dt * (-K_delta * s1 - eta_delta * np.sign(s1)),
                                      -DELTA_MAX), DELTA_MAX)
    cleak_new = np.minimum(np.maximum(cleak_hat + free * dt * (K_c * Psi * e3 + eta_c * Psi * np.sign(e3)), 0.0),
                           CLEAK_MAX)
    return u_sat, u, s1, e3, tau_d, y3d, delta_new, cleak_new, filt
