"""Compiled rigid-body dynamics of the Pinocchio arm model, for the plant's inner loop.

Why a second implementation: the plant integrates the stiff arm + oil-column dynamics with
``substeps × 4`` right-hand-side evaluations per millisecond. Calling Pinocchio from Python costs
≈ 4 µs per ABA plus the Python glue around it, which alone exceeds the 125 µs/ms budget of the
plant benchmark. This module evaluates the *same* model — joint placements, inertias and armature
are read from the ``pin.Model`` built by :mod:`kiro_hydraulic.model.arm` — with the recursive
Newton–Euler algorithm compiled by numba, and ``test_plant.py`` checks it against ``pin.aba`` and
``pin.rnea`` at random states. Pinocchio stays the model of record (controller, IK, tests).

All vectors are in the base frame; joint axes are z of each joint frame (revolute-z chain).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from numba import njit

N = 6


def rigid_body_arrays(model: pin.Model, tool_id: int):
    """Pack a revolute-z chain ``pin.Model`` into arrays for :func:`forward_dynamics`.

    Returns ``(Rp, pp, mass, com, inertia, armature, gravity, tool)``: joint placement rotations
    (6,3,3) and translations (6,3) in the parent frame, link masses, COM (6,3) and rotational
    inertia about the COM (6,3,3) in the link frame, armature (6), gravity (3), the tool point in
    the last link frame (3).
    """
    assert model.nq == N and model.nv == N
    Rp = np.array([model.jointPlacements[i].rotation for i in range(1, N + 1)])
    pp = np.array([model.jointPlacements[i].translation for i in range(1, N + 1)])
    mass = np.array([model.inertias[i].mass for i in range(1, N + 1)])
    com = np.array([model.inertias[i].lever for i in range(1, N + 1)])
    inertia = np.array([model.inertias[i].inertia for i in range(1, N + 1)])
    frame = model.frames[tool_id]
    assert frame.parentJoint == N and np.allclose(frame.placement.rotation, np.eye(3))
    tool = frame.placement.translation.copy()
    return (Rp, pp, mass, com, inertia, np.asarray(model.armature, dtype=float).copy(),
            np.asarray(model.gravity.linear, dtype=float).copy(), tool)


@njit(cache=True, inline="always")
def _cross(a, b, out):
    """out = a × b (3-vectors; ``out`` must not alias ``a`` or ``b``)."""
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@njit(cache=True)
def kinematics(q, Rp, pp, tool):
    """Joint frame rotations (7,3,3) and origins (7,3) in the base frame; index 6 is the tool."""
    R = np.empty((N + 1, 3, 3))
    o = np.empty((N + 1, 3))
    Rprev = np.eye(3)
    oprev = np.zeros(3)
    for i in range(N):
        c, s = np.cos(q[i]), np.sin(q[i])
        for r in range(3):
            o[i, r] = oprev[r] + Rprev[r, 0] * pp[i, 0] + Rprev[r, 1] * pp[i, 1] + Rprev[r, 2] * pp[i, 2]
            # row r of Rprev @ Rp[i], then times Rz(q)
            m0 = Rprev[r, 0] * Rp[i, 0, 0] + Rprev[r, 1] * Rp[i, 1, 0] + Rprev[r, 2] * Rp[i, 2, 0]
            m1 = Rprev[r, 0] * Rp[i, 0, 1] + Rprev[r, 1] * Rp[i, 1, 1] + Rprev[r, 2] * Rp[i, 2, 1]
            m2 = Rprev[r, 0] * Rp[i, 0, 2] + Rprev[r, 1] * Rp[i, 1, 2] + Rprev[r, 2] * Rp[i, 2, 2]
            R[i, r, 0] = m0 * c + m1 * s
            R[i, r, 1] = -m0 * s + m1 * c
            R[i, r, 2] = m2
        Rprev = R[i]
        oprev = o[i]
    for r in range(3):
        o[N, r] = o[N - 1, r] + R[N - 1, r, 0] * tool[0] + R[N - 1, r, 1] * tool[1] + R[N - 1, r, 2] * tool[2]
    R[N] = R[N - 1]
    return R, o


@njit(cache=True)
def world_inertia(R, o, com, inertia):
    """COM positions (6,3) and rotational inertias about the COM (6,3,3), base frame."""
    c = np.empty((N, 3))
    Iw = np.empty((N, 3, 3))
    for i in range(N):
        for r in range(3):
            c[i, r] = o[i, r] + R[i, r, 0] * com[i, 0] + R[i, r, 1] * com[i, 1] + R[i, r, 2] * com[i, 2]
        for r in range(3):  # Iw = R I Rᵀ, written out: numba's 3×3 matmul goes through BLAS
            for k in range(3):
                acc = 0.0
                for m in range(3):
                    rim = R[i, r, m]
                    for n in range(3):
                        acc += rim * inertia[i, m, n] * R[i, k, n]
                Iw[i, r, k] = acc
    return c, Iw


@njit(cache=True)
def rnea(v, a, f_tool, R, o, c, Iw, mass, armature, gravity):
    """τ = M(q) a + C(q, v) v + G(q) + Jᵀ f_tool for a revolute-z chain (world-frame RNEA).

    Kinematics ``R, o`` and world inertias ``c, Iw`` come from :func:`kinematics` and
    :func:`world_inertia`. ``f_tool`` [N] is the force the tool exerts on the environment,
    applied at the tool point ``o[6]``; ``gravity`` [m/s²] (pass zeros to drop G).
    """
    links = np.empty((4, N, 3))  # one allocation (this runs 16 times per plant period): rows written before read
    w = links[0]
    dw = links[1]
    fm = links[2]  # m_i a_com,i
    rc = links[3]  # c_i − o_i
    vec = np.zeros((9, 3))  # 3-vectors: ω, ω̇ of the base, a_o, scratch t1, t2, r, f, n, I_w ω
    w_prev = vec[0]
    dw_prev = vec[1]
    a_o = vec[2]
    for k in range(3):
        a_o[k] = -gravity[k]  # base "acceleration" that reproduces gravity loading
    t1 = vec[3]
    t2 = vec[4]
    r = vec[5]
    for i in range(N):
        z = R[i, :, 2]
        if i > 0:
            for k in range(3):
                r[k] = o[i, k] - o[i - 1, k]
            _cross(w_prev, r, t1)
            _cross(w_prev, t1, t2)
            _cross(dw_prev, r, t1)
            for k in range(3):
                a_o[k] += t1[k] + t2[k]
        _cross(w_prev, z, t1)
        for k in range(3):
            w[i, k] = w_prev[k] + z[k] * v[i]
            dw[i, k] = dw_prev[k] + z[k] * a[i] + t1[k] * v[i]
            rc[i, k] = c[i, k] - o[i, k]
        _cross(w[i], rc[i], t1)
        _cross(w[i], t1, t2)
        _cross(dw[i], rc[i], t1)
        for k in range(3):
            fm[i, k] = mass[i] * (a_o[k] + t1[k] + t2[k])
        w_prev = w[i]
        dw_prev = dw[i]
    tau = np.empty(N)
    f = vec[6]  # force link i exerts on link i+1 (tool: on the environment)
    for k in range(3):
        f[k] = f_tool[k]
    n = vec[7]  # moment about o[i+1] of the same (zero at the tool)
    Iw_w = vec[8]
    for i in range(N - 1, -1, -1):
        for k in range(3):
            r[k] = o[i + 1, k] - o[i, k]
        _cross(r, f, t1)  # moment of the outboard force about o_i
        for k in range(3):
            n[k] += t1[k]
            Iw_w[k] = Iw[i, k, 0] * w[i, 0] + Iw[i, k, 1] * w[i, 1] + Iw[i, k, 2] * w[i, 2]
        _cross(w[i], Iw_w, t1)
        _cross(rc[i], fm[i], t2)
        for k in range(3):
            n[k] += Iw[i, k, 0] * dw[i, 0] + Iw[i, k, 1] * dw[i, 1] + Iw[i, k, 2] * dw[i, 2] + t1[k] + t2[k]
            f[k] += fm[i, k]
        tau[i] = R[i, 0, 2] * n[0] + R[i, 1, 2] * n[1] + R[i, 2, 2] * n[2] + armature[i] * a[i]
    return tau


@njit(cache=True)
def mass_matrix(R, o, c, Iw, mass, armature):
    """M(q) = Σ_i m_i Jv_iᵀ Jv_i + Jω_iᵀ I_i Jω_i + diag(armature) (COM Jacobians, base frame)."""
    M = np.zeros((N, N))
    jv = np.empty((N, 3))
    r = np.empty(3)
    for i in range(N):
        for j in range(i + 1):
            for k in range(3):
                r[k] = c[i, k] - o[j, k]
            _cross(R[j, :, 2], r, jv[j])
        for j in range(i + 1):
            zj = R[j, :, 2]
            Iz0 = Iw[i, 0, 0] * zj[0] + Iw[i, 0, 1] * zj[1] + Iw[i, 0, 2] * zj[2]
            Iz1 = Iw[i, 1, 0] * zj[0] + Iw[i, 1, 1] * zj[1] + Iw[i, 1, 2] * zj[2]
            Iz2 = Iw[i, 2, 0] * zj[0] + Iw[i, 2, 1] * zj[1] + Iw[i, 2, 2] * zj[2]
            for l in range(j + 1):
                zl = R[l, :, 2]
                val = mass[i] * (jv[j, 0] * jv[l, 0] + jv[j, 1] * jv[l, 1] + jv[j, 2] * jv[l, 2])
                val += zl[0] * Iz0 + zl[1] * Iz1 + zl[2] * Iz2
                M[j, l] += val
    for j in range(N):
        M[j, j] += armature[j]
        for l in range(j):
            M[l, j] = M[j, l]
    return M


@njit(cache=True)
def _cholesky_solve(M, b):
    n = b.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        s = M[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        L[j, j] = np.sqrt(s)
        for i in range(j + 1, n):
            s = M[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / L[j, j]
    y = np.empty(n)
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * y[k]
        y[i] = s / L[i, i]
    x = np.empty(n)
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, n):
            s -= L[k, i] * x[k]
        x[i] = s / L[i, i]
    return x


@njit(cache=True)
def forward_dynamics(v, tau, f_tool, R, o, c, Iw, mass, armature, gravity):
    """q̈ [rad/s²] from M q̈ = τ − C v − G − Jᵀ f_tool (eq. 1 with Δ = 0)."""
    h = rnea(v, np.zeros(N), f_tool, R, o, c, Iw, mass, armature, gravity)
    M = mass_matrix(R, o, c, Iw, mass, armature)
    return _cholesky_solve(M, tau - h)


@njit(cache=True)
def tool_velocity(v, R, o):
    """Linear velocity [m/s] of the tool point: Σ z_i × (o_tool − o_i) q̇_i (the linear rows of
    :func:`tool_jacobian` times q̇)."""
    J = tool_jacobian(R, o)
    out = np.zeros(3)
    for i in range(N):
        for k in range(3):
            out[k] += J[k, i] * v[i]
    return out


@njit(cache=True)
def tool_pose(q, Rp, pp, tool):
    """Tool position [m] (3,) and rotation (3,3) in the base frame (same as ``KiroArm.tool_pose``)."""
    R, o = kinematics(q, Rp, pp, tool)
    return o[N].copy(), R[N].copy()


@njit(cache=True)
def tool_jacobian(R, o):
    """6×6 geometric Jacobian of the tool point in base axes (Pinocchio's LOCAL_WORLD_ALIGNED).

    Rows (v_x, v_y, v_z, ω_x, ω_y, ω_z); column i = (z_i × (o_tool − o_i), z_i) for the revolute-z
    joint i. ``R, o`` from :func:`kinematics`.
    """
    J = np.empty((6, N))
    r = np.empty(3)
    t = np.empty(3)
    for i in range(N):
        for k in range(3):
            r[k] = o[N, k] - o[i, k]
        _cross(R[i, :, 2], r, t)
        for k in range(3):
            J[k, i] = t[k]
            J[3 + k, i] = R[i, k, 2]
    return J


@njit(cache=True)
def rotation_quaternion(R):
    """Unit quaternion (x, y, z, w) of the rotation matrix R, by Eigen's algorithm (``pin.Quaternion(R)``)."""
    out = np.empty(4)
    t = R[0, 0] + R[1, 1] + R[2, 2]
    if t > 0.0:
        t = np.sqrt(t + 1.0)
        out[3] = 0.5 * t
        t = 0.5 / t
        out[0] = (R[2, 1] - R[1, 2]) * t
        out[1] = (R[0, 2] - R[2, 0]) * t
        out[2] = (R[1, 0] - R[0, 1]) * t
    else:
        i = 0
        if R[1, 1] > R[0, 0]:
            i = 1
        if R[2, 2] > R[i, i]:
            i = 2
        j = (i + 1) % 3
        k = (j + 1) % 3
        t = np.sqrt(R[i, i] - R[j, j] - R[k, k] + 1.0)
        out[i] = 0.5 * t
        t = 0.5 / t
        out[3] = (R[k, j] - R[j, k]) * t
        out[j] = (R[j, i] + R[i, j]) * t
        out[k] = (R[k, i] + R[i, k]) * t
    return out


@njit(cache=True)
def tool_state(q, v, Rp, pp, tool):
    """Tool position [m], orientation quaternion (x, y, z, w) and linear velocity [m/s], base frame, in one call."""
    R, o = kinematics(q, Rp, pp, tool)
    return o[N].copy(), rotation_quaternion(R[N]), tool_velocity(v, R, o)


@njit(cache=True)
def joint_space_terms(q, Rp, pp, tool, mass, com, inertia, armature, gravity):
    """M(q) [kg·m²] (with armature), G(q) [N·m] and the 6×6 tool Jacobian (base axes) in one call.

    Same quantities as ``KiroArm.mass_matrix``, ``KiroArm.gravity`` and ``KiroArm.jacobian`` (Pinocchio's
    CRBA, RNEA at rest and LOCAL_WORLD_ALIGNED frame Jacobian), from the arrays of :func:`rigid_body_arrays`.
    """
    R, o = kinematics(q, Rp, pp, tool)
    c, Iw = world_inertia(R, o, com, inertia)
    M = mass_matrix(R, o, c, Iw, mass, armature)
    zero = np.zeros(N)
    G = rnea(zero, zero, np.zeros(3), R, o, c, Iw, mass, armature, gravity)
    return M, G, tool_jacobian(R, o)
