"""After a hold the outer loop resumes bumplessly (control/outer.py, decision 0014).

A hold (valves disabled, a sensor fault) re-initialises the loop at the measured angles. With a tracking
error the measured tool orientation is not the held one: a realtime run showed 0.15 rad in joint 3. Here
the arm "measures" the joint reference plus 0.15 rad spread over the three wrist joints (about 0.15 rad
of tool rotation) at a hold, then follows the joint reference exactly. The checks are computed from the
joint references with Pinocchio's forward kinematics (``KiroArm.tool_pose``), independent of the CLIK's
compiled kinematics: the position reference does not jump, the tool stays where it was measured, it turns
back to the held orientation no faster than ``impedance.resume_rate_rad_s``, the joint speeds stay far
from the IK's limits, and the orientation converges to the held one.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from kiro_hydraulic.config import load_config
from kiro_hydraulic.control.outer import OuterLoop
from kiro_hydraulic.model.arm import KiroArm
from kiro_hydraulic.model.plant import initial_configuration

ERROR_RAD = 0.15


def resume(rate: float, seconds: float):
    """Hold at q0 + 0.15 rad over the wrist joints, then ``seconds`` of steps with the arm on the reference.

    A position task (F_d = 0, x_d still, x_d at the measured tool position), so nothing but the resume moves
    the reference. Returns (cfg, arm, q_hold, R_held, the joint references q_d and q̇_d, the commanded x)."""
    cfg = load_config("step_wall", overrides={"task.force_desired_n": [0.0, 0.0, 0.0],
                                              "task.x_desired_velocity_mm_s": [0.0, 0.0, 0.0],
                                              "impedance.resume_rate_rad_s": rate})
    arm = KiroArm.from_config(cfg)
    q0 = initial_configuration(cfg, arm)
    wrist = np.array([0.0, 0.0, 0.0, -1.0, 0.8, 0.6])
    q_hold = q0 + ERROR_RAD * wrist / np.linalg.norm(wrist)
    cfg = load_config("step_wall", overrides={"task.force_desired_n": [0.0, 0.0, 0.0],
                                              "task.x_desired_velocity_mm_s": [0.0, 0.0, 0.0],
                                              "task.x_desired_start_mm": list(arm.tool_pose(q_hold)[0] * 1e3),
                                              "impedance.resume_rate_rad_s": rate})
    outer = OuterLoop(cfg, arm, q0, "conventional")
    R_held = arm.tool_pose(q0)[1]
    q_d, _, _ = outer.hold(0.0, q_hold)
    qs, qds, xs = [q_d], [np.zeros(6)], [outer.state.x_ref]
    for _k in range(int(round(seconds / outer.dt))):
        q_d, qd_d, _ = outer.step(0.0, np.zeros(6), q_d)  # the arm follows its reference exactly
        qs.append(q_d)
        qds.append(qd_d)
        xs.append(outer.state.x_ref)
    return cfg, arm, q_hold, R_held, np.array(qs), np.array(qds), np.array(xs)


def angle(R_a, R_b) -> float:
    return float(np.linalg.norm(pin.log3(R_a @ R_b.T)))


@pytest.fixture(scope="module")
def run():
    return resume(0.2, 1.2)


def test_after_a_hold_the_tool_turns_back_to_the_held_orientation_at_the_resume_rate(run):
    cfg, arm, q_hold, R_held, qs, qds, _x = run
    dt, rate = cfg["plant.dt_s"], cfg["impedance.resume_rate_rad_s"]
    R = [arm.tool_pose(q)[1] for q in qs]
    err = np.array([angle(Rk, R_held) for Rk in R])  # err[0]: the measured orientation's error
    assert err[0] == pytest.approx(ERROR_RAD, rel=0.2)
    rates = np.array([angle(R[k + 1], R[k]) for k in range(len(R) - 1)]) / dt
    t_turn = err[0] / rate  # ≈ 0.75 s
    print(f"resume from {err[0]:.4f} rad: fastest turn {rates.max():.4f} rad/s; error after {t_turn:.2f} s "
          f"{err[int(t_turn / dt)]:.2e} rad, at the end {err[-1]:.2e} rad")
    assert rates.max() <= rate * 1.001
    assert np.all(np.diff(err) <= 1e-12)  # straight back, never away
    assert err[int(0.5 * t_turn / dt)] >= 0.5 * err[0] - rate * 0.01  # not faster than the rate
    assert err[int((t_turn + 0.05) / dt):].max() < 1e-4  # back at the held orientation


def test_after_a_hold_the_tool_stays_where_it_was_measured_and_the_joints_stay_slow(run):
    cfg, arm, q_hold, _R, qs, qds, xs = run
    p_hold = arm.tool_pose(q_hold)[0]
    limit = np.asarray(cfg["impedance.joint_speed_limit_rad_s"], float)
    moved = max(np.linalg.norm(arm.tool_pose(q)[0] - p_hold) for q in qs)
    print(f"tool moved {moved * 1e3:.3f} mm; fastest joint at {np.abs(qds / limit).max():.3f} of its limit")
    assert np.abs(xs - p_hold).max() < 1e-9  # the position reference does not jump
    assert moved < 0.5e-3
    assert np.abs(qds / limit).max() < 0.5


def test_a_fast_resume_rate_turns_the_tool_at_the_joint_speed_limits():
    """What the resume rate prevents: at the fastest rate allowed the CLIK saturates the joint speeds (the
    CLIK gain times 0.15 rad is 30 rad/s), as the IK restarted at the held orientation did."""
    cfg, _arm, _q, _R, _qs, qds, _x = resume(5.0, 0.1)
    limit = np.asarray(cfg["impedance.joint_speed_limit_rad_s"], float)
    assert np.abs(qds / limit).max() > 0.5
