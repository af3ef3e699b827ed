"""Inner loop: adaptive backstepping sliding-mode control of the hydraulic arm (eq. 9–27).

Inputs per period: measured joint angles q [rad], the estimator's velocity q̇ [rad/s], measured
chamber pressures P1, P2 [Pa], the measured tool wrench F_ext [N, N·m] (base frame), and the joint
reference (q_d, q̇_d, q̈_d) from the outer loop. Output: six valve voltages [V], saturated.

Step 1 (joint level) gives the desired joint torque τ_d (eq. 16). Convention for the actuator
level (EQUATIONS.md §3, open point): with J_a = diag(∂x_ai/∂q_i), τ = J_a y3, so the desired
actuator force is ``y3d = τ_d / J_a`` (N for cylinders, N·m for the rotary actuator, J_a6 = 1).
Step 2 inverts the pressure dynamics (eq. 24). ``ẏ3d`` comes from a first-order filtered
derivative of y3d (cut-off ``inner.y3d_derivative_cutoff_hz``), since differentiating τ_d
analytically would need q⃛.

Adaptive laws (restored signs, EQUATIONS.md §3): dΔ̂/dt = −K_Δ s1 − η_Δ sign(s1) and
dĈ/dt = K_C Ψ e3 + η_C Ψ sign(e3), integrated with forward Euler. Two deployment guards the
paper does not need in simulation but a real controller has (docs/control.md): adaptation is
frozen on a joint while its valve command saturates (anti-windup), and Δ̂ and Ĉ are projected
onto bounded sets (|Δ̂| ≤ ``DELTA_MAX``, 0 ≤ Ĉ ≤ ``CLEAK_MAX``), which keeps them bounded
whatever the excitation.
"""

from __future__ import annotations

import numpy as np

from kiro_hydraulic.model import hydraulics as hyd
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
        g = {k: np.asarray(cfg[f"inner.{k}"], dtype=float) for k in
             ("K1", "lambda1", "eta1", "K2", "eta2", "K_delta", "eta_delta", "K_cleak", "eta_cleak")}
        self.K1, self.lam1, self.eta1 = g["K1"], g["lambda1"], g["eta1"]
        self.K2, self.eta2 = g["K2"], g["eta2"]
        self.K_delta, self.eta_delta = g["K_delta"], g["eta_delta"]
        self.K_c, self.eta_c = g["K_cleak"], g["eta_cleak"]
        self.sigma1 = float(cfg["inner.sigma1"])
        self.sigma2 = float(cfg["inner.sigma2"])
        self.w_c = 2.0 * np.pi * float(cfg["inner.y3d_derivative_cutoff_hz"])
        self._geom, self._chamber, self._scal = self.hp.geometry(), self.hp.chamber(), self.hp.scalars()
        self.reset()

    def reset(self) -> None:
        self.delta_hat = np.zeros(N)
        self.cleak_hat = np.zeros(N)
        self._y3d_filt: np.ndarray | None = None
        self.last = {}

    def step(self, q, qd, p1, p2, wrench, q_d, qd_d, qdd_d) -> np.ndarray:
        """Valve voltages [V] for one period (eq. 11–27). Also fills ``self.last`` for logging."""
        hp = self.hp
        q, qd = np.asarray(q, float), np.asarray(qd, float)
        # --- step 1: joint level ----------------------------------------------------------
        e1 = q - q_d
        e2 = qd - qd_d
        s1 = e2 + self.lam1 * e1
        y2s = qd_d - self.lam1 * e1
        y2s_dot = qdd_d - self.lam1 * e2
        M = self.arm.mass_matrix(q)
        C = self.arm.coriolis(q, qd)
        G = self.arm.gravity(q)
        J = self.arm.jacobian(q)
        tau_d = (M @ y2s_dot + C @ y2s + G + J.T @ np.asarray(wrench, float) + self.delta_hat
                 - self.K1 * s1 - self.eta1 * np.tanh(s1 / self.sigma1))
        xa, ja = hyd.actuator_position(q, self._geom)
        y3d = tau_d / ja
        if self._y3d_filt is None:
            self._y3d_filt = y3d.copy()
        y3d_dot = self.w_c * (y3d - self._y3d_filt)
        self._y3d_filt = self._y3d_filt + self.dt * y3d_dot
        # --- step 2: actuator level -------------------------------------------------------
        y3 = hyd.actuator_force(p1, p2, self._chamber)
        e3 = y3 - y3d
        v1, v2 = hyd.chamber_volumes(xa, self._geom, self._chamber)
        psi1 = hp.beta * hp.A1 / v1
        psi2 = hp.beta * hp.A2 / v2
        f = -(hp.A1 * psi1 + hp.A2 * psi2) * ja * qd
        Psi = -(psi1 + psi2) * (p1 - p2)
        num = (-f - Psi * self.cleak_hat + y3d_dot - self.K2 * e3
               - self.eta2 * np.tanh(e3 / self.sigma2) - ja * s1)
        g = self._input_gain(num, p1, p2, psi1, psi2)
        u = num / g
        u_sat = np.clip(u, -hp.u_max, hp.u_max)
        # --- adaptation (frozen on saturated joints) --------------------------------------
        free = np.abs(u) < hp.u_max
        self.delta_hat = np.clip(
            self.delta_hat + free * self.dt * (-self.K_delta * s1 - self.eta_delta * np.sign(s1)),
            -DELTA_MAX, DELTA_MAX)
        self.cleak_hat = np.clip(
            self.cleak_hat + free * self.dt * (self.K_c * Psi * e3 + self.eta_c * Psi * np.sign(e3)),
            0.0, CLEAK_MAX)
        self.last = {"s1": s1, "e3": e3, "tau_d": tau_d, "y3d": y3d, "u_unsat": u}
        return u_sat

    def _input_gain(self, num, p1, p2, psi1, psi2) -> np.ndarray:
        """g_i of eq. (10) on the branch selected by sign(u) = sign(numerator); always > 0."""
        hp = self.hp
        ext = num >= 0.0
        sq1 = np.sqrt(np.maximum(np.where(ext, hp.P_s - p1, p1 - hp.P_t), 0.0))
        sq2 = np.sqrt(np.maximum(np.where(ext, p2 - hp.P_t, hp.P_s - p2), 0.0))
        g = hp.k_orifice * hp.K_v * (psi1 * sq1 + psi2 * sq2)
        # floor: a chamber at a pressure boundary leaves the other orifice; both at once is a fault
        return np.maximum(g, 1e-6 * hp.k_orifice * hp.K_v * (psi1 + psi2) * np.sqrt(hp.P_s - hp.P_t))
