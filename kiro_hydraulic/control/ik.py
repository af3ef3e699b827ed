"""Closed-loop inverse kinematics: the outer loop's Cartesian reference to joint references.

The outer loop produces the tool reference position x_ref [m] (with velocity and acceleration)
in the base frame and holds the tool orientation R_ref. The inner loop needs (q_d, q̇_d, q̈_d).
Classical CLIK (Siciliano): with the 6-D pose error e = (x_ref − p(q_d), log3(R_ref R(q_d)ᵀ)),

    q̇_d = J⁺(q_d) ( [ẋ_ref; 0] + K e ),     q_d ← q_d + dt q̇_d,     q̈_d = (q̇_d − q̇_d,prev) / dt

where J⁺ is a damped least-squares inverse whose damping grows only near a singularity
(the conventional controller drives the arm towards full stretch when it chases the moved wall).
q̇_d is scaled down, all joints by one factor so the tool keeps its direction, when a joint would
exceed its speed limit (what the valves can feed), and q_d is kept inside the joint limits.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from kiro_hydraulic.model.arm import KiroArm

SIGMA_MIN = 0.05  # smallest singular value below which damping starts
LAMBDA_MAX = 0.05  # maximal damping factor


def damped_solve(J: np.ndarray, twist: np.ndarray) -> np.ndarray:
    """J⁺ twist with J⁺ = Jᵀ (J Jᵀ + λ² I)⁻¹, λ = 0 away from singularities (Nakamura–Hanafusa).

    Evaluated from one SVD, J = U S Vᵀ: J⁺ = V diag(s / (s² + λ²)) Uᵀ.
    """
    U, s, Vt = np.linalg.svd(J)
    s_min = s[-1]
    lam2 = 0.0 if s_min >= SIGMA_MIN else LAMBDA_MAX**2 * (1.0 - (s_min / SIGMA_MIN) ** 2)
    return Vt.T @ ((s / (s * s + lam2)) * (U.T @ twist))


class ClosedLoopIK:
    """Explicit state: q_d and q̇_d of the previous period."""

    def __init__(self, arm: KiroArm, gain: float, dt: float, speed_limit=None, margin_rad: float = 1e-3):
        self.arm = arm
        self.speed_limit = None if speed_limit is None else np.asarray(speed_limit, dtype=float)
        self.gain = float(gain)
        self.dt = float(dt)
        self.lower = arm.params.lower + margin_rad
        self.upper = arm.params.upper - margin_rad

    def reset(self, q0: np.ndarray, R_ref: np.ndarray) -> None:
        self.q_d = np.asarray(q0, dtype=float).copy()
        self.qd_d = np.zeros_like(self.q_d)
        self.R_ref = np.asarray(R_ref, dtype=float).copy()

    def step(self, x_ref: np.ndarray, xd_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint reference (q_d [rad], q̇_d [rad/s], q̈_d [rad/s²]) for tool reference x_ref [m], ẋ_ref [m/s]."""
        p, R = self.arm.tool_pose(self.q_d)
        err = np.concatenate([np.asarray(x_ref) - p, pin.log3(self.R_ref @ R.T)])
        twist = np.concatenate([np.asarray(xd_ref), np.zeros(3)]) + self.gain * err
        qd_new = damped_solve(self.arm.jacobian(self.q_d), twist)
        if self.speed_limit is not None:  # common scaling keeps the Cartesian direction of motion
            qd_new *= min(1.0, float(np.min(self.speed_limit / np.maximum(np.abs(qd_new), 1e-12))))
        q_new = np.clip(self.q_d + self.dt * qd_new, self.lower, self.upper)
        qd_new = (q_new - self.q_d) / self.dt  # consistent with the clipped motion
        qdd = (qd_new - self.qd_d) / self.dt
        self.q_d, self.qd_d = q_new, qd_new
        return q_new.copy(), qd_new.copy(), qdd
