"""The compiled closed-loop IK (kiro_hydraulic/control/ik.py) against the same step from Pinocchio and numpy."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from kiro_hydraulic.control import ik
from kiro_hydraulic.control.ik import ClosedLoopIK, clik_step, damped_solve, log3
from kiro_hydraulic.model import rigid_body as rb


def _damped_solve_numpy(J, twist):
    """The numpy reference the compiled damped_solve replaces."""
    U, s, Vt = np.linalg.svd(J)
    s_min = s[-1]
    lam2 = 0.0 if s_min >= ik.SIGMA_MIN else ik.LAMBDA_MAX**2 * (1.0 - (s_min / ik.SIGMA_MIN) ** 2)
    return Vt.T @ ((s / (s * s + lam2)) * (U.T @ twist))


def _clik_step_pinocchio(arm, q_d, qd_d, x_ref, xd_ref, R_ref, gain, dt, limit, lower, upper):
    """The Python/Pinocchio CLIK period the compiled clik_step replaces."""
    p, R = arm.tool_pose(q_d)
    err = np.concatenate([x_ref - p, pin.log3(R_ref @ R.T)])
    twist = np.concatenate([xd_ref, np.zeros(3)]) + gain * err
    qd_new = _damped_solve_numpy(arm.jacobian(q_d), twist)
    qd_new *= min(1.0, float(np.min(limit / np.maximum(np.abs(qd_new), 1e-12))))
    q_new = np.clip(q_d + dt * qd_new, lower, upper)
    qd_new = (q_new - q_d) / dt
    return q_new, qd_new, (qd_new - qd_d) / dt


def _rotations(rng):
    """Random rotations, rotations near the identity (Taylor branch) and near π (singular branch)."""
    out = [pin.exp3(rng.normal(size=3)) for _ in range(30)]
    out += [pin.exp3(rng.normal(size=3) * 10.0 ** rng.uniform(-12, -3)) for _ in range(30)]
    out += [np.eye(3)]
    for _ in range(30):
        axis = rng.normal(size=3)
        out.append(pin.exp3(axis / np.linalg.norm(axis) * (np.pi - 10.0 ** rng.uniform(-9, -1))))
    return out


def test_compiled_log3_equals_pinocchio_log3_on_all_branches():
    rng = np.random.default_rng(3)
    for R in _rotations(rng):  # near π, θ/sin θ amplifies round-off: compare relative to |θ| ≥ 1
        expected = pin.log3(R)
        assert np.abs(log3(R) - expected).max() <= 1e-12 * max(1.0, np.linalg.norm(expected))


def test_compiled_damped_solve_equals_numpy_svd_solution_also_near_singularity():
    rng = np.random.default_rng(4)
    for k in range(40):
        J = rng.normal(size=(6, 6))
        if k % 2:  # push the smallest singular value below SIGMA_MIN: the damped branch
            U, s, Vt = np.linalg.svd(J)
            s[-1] = 0.0 if k == 1 else ik.SIGMA_MIN * rng.uniform(0.0, 1.0)  # k = 1: exactly singular
            J = U @ np.diag(s) @ Vt
        twist = rng.normal(size=6)
        expected = _damped_solve_numpy(J, twist)
        assert np.abs(damped_solve(J, twist) - expected).max() <= 1e-10 * max(1.0, np.abs(expected).max())


@pytest.mark.parametrize("limited", [True, False])
def test_compiled_clik_step_equals_the_pinocchio_step_over_a_trajectory(arm, cfg, limited):
    dt, gain = float(cfg["plant.dt_s"]), float(cfg["impedance.ik_gain"])
    limit = np.asarray(cfg["impedance.joint_speed_limit_rad_s"], float) if limited else np.full(6, np.inf)
    lower, upper = arm.params.lower + 1e-3, arm.params.upper - 1e-3
    Rp, pp, *_, tool = rb.rigid_body_arrays(arm.model, arm.tool_id)
    q0 = np.deg2rad(cfg["robot.q_initial_guess_deg"])
    p0, R_ref = arm.tool_pose(q0)
    q, qd = q0.copy(), np.zeros(6)
    for k in range(300):  # a circle of 5 cm, fast enough to hit the speed limits
        w = 2.0 * np.pi * 2.0
        x_ref = p0 + 0.05 * np.array([np.sin(w * k * dt), 0.0, 1.0 - np.cos(w * k * dt)])
        xd_ref = 0.05 * w * np.array([np.cos(w * k * dt), 0.0, np.sin(w * k * dt)])
        expected = _clik_step_pinocchio(arm, q, qd, x_ref, xd_ref, R_ref, gain, dt, limit, lower, upper)
        got = clik_step(q, qd, x_ref, xd_ref, R_ref, gain, dt, limit, lower, upper, Rp, pp, tool)
        for a, b in zip(got, expected, strict=True):
            assert np.abs(a - b).max() <= 1e-9 * max(1.0, np.abs(b).max())
        q, qd = expected[0], expected[1]


def test_closed_loop_ik_without_speed_limit_tracks_a_reachable_point(arm, cfg):
    q0 = np.deg2rad(cfg["robot.q_initial_guess_deg"])
    p0, R0 = arm.tool_pose(q0)
    solver = ClosedLoopIK(arm, gain=50.0, dt=1e-3)
    solver.reset(q0, R0)
    target = p0 + np.array([0.02, -0.01, 0.01])
    for _ in range(1000):
        q, _, _ = solver.step(target, np.zeros(3))
    p, R = arm.tool_pose(q)
    assert np.abs(p - target).max() < 1e-9 and np.abs(pin.log3(R0 @ R.T)).max() < 1e-9
