"""Closed-loop inverse kinematics: the outer loop's Cartesian reference to joint references.

The outer loop produces the tool reference position x_ref [m] (with velocity and acceleration)
in the base frame and holds the tool orientation R_ref. The inner loop needs (q_d, q̇_d, q̈_d).
Classical CLIK (Siciliano): with the 6-D pose error e = (x_ref − p(q_d), log3(R_ref R(q_d)ᵀ)),

    q̇_d = J⁺(q_d) ( [ẋ_ref; 0] + K e ),     q_d ← q_d + dt q̇_d,     q̈_d = (q̇_d − q̇_d,prev) / dt

where J⁺ is a damped least-squares inverse whose damping grows only near a singularity
(the conventional controller drives the arm towards full stretch when it chases the moved wall).
q̇_d is scaled down, all joints by one factor so the tool keeps its direction, when a joint would
exceed its speed limit (what the valves can feed), and q_d is kept inside the joint limits.

The period is one compiled call (:func:`clik_step`): forward kinematics and the tool Jacobian from
:mod:`kiro_hydraulic.model.rigid_body` (the Pinocchio model's arrays), :func:`log3` written after
Pinocchio's ``log3`` and one SVD (one-sided Jacobi). ``test_ik.py`` checks it against the same step
assembled from Pinocchio calls and ``numpy.linalg.svd``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from kiro_hydraulic.model import rigid_body as rb
from kiro_hydraulic.model.arm import KiroArm

SIGMA_MIN = 0.05  # smallest singular value below which damping starts
LAMBDA_MAX = 0.05  # maximal damping factor
_EPS = np.finfo(float).eps
_LOG3_PREC = _EPS ** (1.0 / 3.0)  # Pinocchio's TaylorSeriesExpansion<double>::precision<2>()


@njit(cache=True)
def damped_solve(J, twist):
    """J⁺ twist with J⁺ = Jᵀ (J Jᵀ + λ² I)⁻¹, λ = 0 away from singularities (Nakamura–Hanafusa).

    From the SVD J = U S Vᵀ: J⁺ twist = Σ_i v_i s_i (u_iᵀ twist) / (s_i² + λ²). The SVD is one-sided
    Jacobi (Hestenes: plane rotations of the columns of J V until they are orthogonal; they are then s_i u_i),
    which for a 6×6 matrix is several times cheaper than a LAPACK call and as accurate; ``test_ik.py`` checks
    it against ``numpy.linalg.svd``. J (m, n) with m ≥ n, twist (m,).
    """
    m, n = J.shape
    A = J.copy()  # columns become s_i u_i
    V = np.eye(n)
    eps = np.finfo(np.float64).eps
    for _sweep in range(60):
        rotated = False
        for p in range(n - 1):
            for q in range(p + 1, n):
                alpha = beta = gamma = 0.0
                for k in range(m):
                    alpha += A[k, p] * A[k, p]
                    beta += A[k, q] * A[k, q]
                    gamma += A[k, p] * A[k, q]
                if abs(gamma) <= eps * np.sqrt(alpha * beta) or gamma == 0.0:
                    continue
                rotated = True
                zeta = (beta - alpha) / (2.0 * gamma)
                t = (1.0 if zeta >= 0.0 else -1.0) / (abs(zeta) + np.sqrt(1.0 + zeta * zeta))
                c = 1.0 / np.sqrt(1.0 + t * t)
                sn = c * t
                for k in range(m):
                    ap, aq = A[k, p], A[k, q]
                    A[k, p] = c * ap - sn * aq
                    A[k, q] = sn * ap + c * aq
                for k in range(n):
                    vp, vq = V[k, p], V[k, q]
                    V[k, p] = c * vp - sn * vq
                    V[k, q] = sn * vp + c * vq
        if not rotated:
            break
    s2 = np.empty(n)  # s_i²
    for i in range(n):
        acc = 0.0
        for k in range(m):
            acc += A[k, i] * A[k, i]
        s2[i] = acc
    s_min = np.sqrt(s2.min())
    lam2 = 0.0 if s_min >= SIGMA_MIN else LAMBDA_MAX**2 * (1.0 - (s_min / SIGMA_MIN) ** 2)
    out = np.zeros(n)
    for i in range(n):
        proj = 0.0  # s_i u_iᵀ twist
        for k in range(m):
            proj += A[k, i] * twist[k]
        w = proj / (s2[i] + lam2)
        for k in range(n):
            out[k] += V[k, i] * w
    return out


@njit(cache=True)
def _renormalize(R):
    """Pinocchio's ``renormalize_rotation_matrix``: unit columns 0, 1, then c2 = c0 × c1, c0 = c1 × c2."""
    out = np.empty((3, 3))
    n0 = np.sqrt(R[0, 0] ** 2 + R[1, 0] ** 2 + R[2, 0] ** 2)
    n1 = np.sqrt(R[0, 1] ** 2 + R[1, 1] ** 2 + R[2, 1] ** 2)
    for k in range(3):
        out[k, 0] = R[k, 0] / n0
        out[k, 1] = R[k, 1] / n1
    out[0, 2] = out[1, 0] * out[2, 1] - out[2, 0] * out[1, 1]
    out[1, 2] = out[2, 0] * out[0, 1] - out[0, 0] * out[2, 1]
    out[2, 2] = out[0, 0] * out[1, 1] - out[1, 0] * out[0, 1]
    c0 = np.empty(3)
    c0[0] = out[1, 1] * out[2, 2] - out[2, 1] * out[1, 2]
    c0[1] = out[2, 1] * out[0, 2] - out[0, 1] * out[2, 2]
    c0[2] = out[0, 1] * out[1, 2] - out[1, 1] * out[0, 2]
    out[:, 0] = c0
    return out


@njit(cache=True)
def _theta_axis_singular(R, tr):
    """Rotation vector of R for a rotation angle near π (Pinocchio's ``compute_theta_axis`` branch)."""
    val = np.empty(3)
    for k in range(3):
        val[k] = 2.0 * R[k, k] - tr + 1.0
    i0 = 0
    if val[0] >= val[1]:
        i0 = 0 if val[0] >= val[2] else 2
    else:
        i0 = 1 if val[1] >= val[2] else 2
    i1, i2 = (i0 + 1) % 3, (i0 + 2) % 3
    s = np.sqrt(val[i0] + _EPS + _EPS * _EPS) * (1.0 if R[i2, i1] >= R[i1, i2] else -1.0)
    axis = np.empty(3)
    axis[i0] = s / 2.0
    axis[i1] = 1.0 / (2.0 * s) * (R[i1, i0] + R[i0, i1])
    axis[i2] = 1.0 / (2.0 * s) * (R[i2, i0] + R[i0, i2])
    w = 1.0 / (2.0 * s) * (R[i2, i1] - R[i1, i2])
    norm = np.sqrt(axis[0] ** 2 + axis[1] ** 2 + axis[2] ** 2)
    theta = 2.0 * np.arctan2(norm, w)
    return theta * axis / norm


@njit(cache=True)
def log3(R):
    """Rotation vector [rad] (3,) of the rotation matrix R, as ``pinocchio.log3`` computes it."""
    Rn = _renormalize(R)
    tr = Rn[0, 0] + Rn[1, 1] + Rn[2, 2]
    cos_value = (tr - 1.0) / 2.0
    if cos_value < -1.0 + _LOG3_PREC:
        return _theta_axis_singular(Rn, tr)
    acos_expansion = np.sqrt(2.0 * (1.0 - cos_value) + _EPS * _EPS)
    if tr > 3.0 - _LOG3_PREC:
        theta = acos_expansion
    elif tr < -1.0 + _LOG3_PREC:
        theta = np.pi - acos_expansion
    else:
        theta = np.arccos(cos_value)
    a = np.empty(3)
    a[0] = 0.5 * (Rn[2, 1] - Rn[1, 2])
    a[1] = 0.5 * (Rn[0, 2] - Rn[2, 0])
    a[2] = 0.5 * (Rn[1, 0] - Rn[0, 1])
    if theta >= _LOG3_PREC:
        t = theta / np.sin(theta)
    else:
        n2 = a[0] * a[0] + a[1] * a[1] + a[2] * a[2]
        t = 1.0 + n2 / 6.0 + n2 * n2 * 3.0 / 40.0
    return t * a


@njit(cache=True)
def clik_step(q_d, qd_d, x_ref, xd_ref, R_ref, gain, dt, speed_limit, lower, upper, Rp, pp, tool):
    """One CLIK period (compiled): returns (q_d [rad], q̇_d [rad/s], q̈_d [rad/s²]) at the new period.

    q_d, qd_d: previous joint reference; x_ref [m], xd_ref [m/s]: tool reference (base frame); R_ref:
    held tool rotation; gain [1/s]; dt [s]; speed_limit [rad/s] (6,) (``inf`` = none); lower, upper:
    joint limits [rad]; Rp, pp, tool: the arm's arrays (``KiroArm.kinematic_arrays``).
    """
    R, o = rb.kinematics(q_d, Rp, pp, tool)
    twist = np.empty(6)
    rot = log3(R_ref @ R[rb.N].T)
    for k in range(3):
        twist[k] = xd_ref[k] + gain * (x_ref[k] - o[rb.N, k])
        twist[3 + k] = gain * rot[k]
    qd_new = damped_solve(rb.tool_jacobian(R, o), twist)
    scale = 1.0  # common scaling keeps the Cartesian direction of motion
    for i in range(qd_new.shape[0]):
        scale = min(scale, speed_limit[i] / max(abs(qd_new[i]), 1e-12))
    qd_new = qd_new * scale
    q_new = np.minimum(np.maximum(q_d + dt * qd_new, lower), upper)
    qd_new = (q_new - q_d) / dt  # consistent with the clipped motion
    qdd = (qd_new - qd_d) / dt
    return q_new, qd_new, qdd


class ClosedLoopIK:
    """Explicit state: q_d and q̇_d of the previous period."""

    def __init__(self, arm: KiroArm, gain: float, dt: float, speed_limit=None, margin_rad: float = 1e-3):
        self.arm = arm
        self.speed_limit = None if speed_limit is None else np.asarray(speed_limit, dtype=float)
        self._limit = np.full(6, np.inf) if speed_limit is None else np.broadcast_to(self.speed_limit, (6,)).copy()
        self.gain = float(gain)
        self.dt = float(dt)
        self.lower = arm.params.lower + margin_rad
        self.upper = arm.params.upper - margin_rad
        self._kin = arm.kinematic_arrays

    def reset(self, q0: np.ndarray, R_ref: np.ndarray) -> None:
        self.q_d = np.asarray(q0, dtype=float).copy()
        self.qd_d = np.zeros_like(self.q_d)
        self.R_ref = np.asarray(R_ref, dtype=float).copy()

    def step(self, x_ref: np.ndarray, xd_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint reference (q_d [rad], q̇_d [rad/s], q̈_d [rad/s²]) for tool reference x_ref [m], ẋ_ref [m/s]."""
        q_new, qd_new, qdd = clik_step(self.q_d, self.qd_d, np.asarray(x_ref, dtype=float),
                                       np.asarray(xd_ref, dtype=float), self.R_ref, self.gain, self.dt,
                                       self._limit, self.lower, self.upper, *self._kin)
        self.q_d, self.qd_d = q_new, qd_new
        return q_new.copy(), qd_new.copy(), qdd
