"""Verification of the KIRO arm model (kiro_hydraulic/model/arm.py) against independent references.

The references are written here from the paper (docs/equations.md §1, Table A1) and from textbook
identities, not from arm.py: a hand-written modified-DH product for the kinematics, finite
differences for the Jacobian, Ṁ and the gravity gradient, and the URDF re-loaded by Pinocchio's
own parser. Units: SI (m, rad) as in arm.py; Table A1 is typed here in mm / deg.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from kiro_hydraulic.config import load_config
from kiro_hydraulic.model.arm import TOOL_FRAME, ArmParams, KiroArm, urdf_from_dh

REPO = Path(__file__).resolve().parent.parent
URDF_PATH = REPO / "urdf" / "kiro.urdf"
REGENERATE = (
    ".venv/bin/python -c \"from kiro_hydraulic.config import load_config; "
    "from kiro_hydraulic.model.arm import ArmParams, urdf_from_dh; "
    "open('urdf/kiro.urdf', 'w').write(urdf_from_dh(ArmParams.from_config(load_config())))\""
)

# Paper, Table A1 (modified DH): alpha_{i-1} [deg], a_{i-1} [mm], d_i [mm]; theta_i = q_i.
TABLE_A1 = (
    (0.0, 0.0, 0.0),
    (-90.0, 200.0, 0.0),
    (0.0, 765.0, 0.0),
    (0.0, 582.0, 0.0),
    (90.0, 340.0, 0.0),
    (90.0, 0.0, 400.0),
)
TOOL_D_MM = 300.0  # Table A1 tool row, read as d = 300 mm (docs/equations.md §1)

N_RANDOM = 50


def random_configurations(arm: KiroArm, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(arm.params.lower, arm.params.upper, size=(n, 6))


def reference_dh_frames(q) -> list[np.ndarray]:
    """Base-frame transforms of DH frames 1..6 and the tool, from Table A1 (independent of arm.py)."""
    frames, T = [], np.eye(4)
    for (alpha_deg, a_mm, d_mm), theta in zip(TABLE_A1, q, strict=True):
        al, a, d = np.deg2rad(alpha_deg), a_mm * 1e-3, d_mm * 1e-3
        ca, sa, ct, st = np.cos(al), np.sin(al), np.cos(theta), np.sin(theta)
        Ti = np.array(
            [
                [ct, -st, 0.0, a],
                [st * ca, ct * ca, -sa, -sa * d],
                [st * sa, ct * sa, ca, ca * d],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )
        T = T @ Ti
        frames.append(T)
    tool = np.eye(4)
    tool[2, 3] = TOOL_D_MM * 1e-3
    frames.append(T @ tool)
    return frames


# --- kinematics -------------------------------------------------------------------------------


def test_tool_pose_matches_independent_modified_dh_product(arm):
    for q in random_configurations(arm, N_RANDOM, seed=1):
        T_ref = reference_dh_frames(q)[-1]
        p, R = arm.tool_pose(q)
        assert np.max(np.abs(p - T_ref[:3, 3])) < 1e-12, f"position error at q={q}"
        assert np.max(np.abs(R - T_ref[:3, :3])) < 1e-12, f"rotation error at q={q}"
        assert np.linalg.norm(pin.log3(R @ T_ref[:3, :3].T)) < 1e-12


def test_jacobian_matches_central_differences_of_tool_pose(arm):
    h = 1e-6
    for q in random_configurations(arm, 20, seed=2):
        J = arm.jacobian(q)
        J_fd = np.zeros((6, 6))
        for i in range(6):
            e = np.zeros(6)
            e[i] = h
            p_plus, R_plus = arm.tool_pose(q + e)
            p_minus, R_minus = arm.tool_pose(q - e)
            J_fd[:3, i] = (p_plus - p_minus) / (2 * h)
            J_fd[3:, i] = pin.log3(R_plus @ R_minus.T) / (2 * h)
        np.testing.assert_allclose(J, J_fd, atol=1e-8, err_msg=f"Jacobian at q={q}")


def test_tool_velocity_is_jacobian_times_v(arm):
    rng = np.random.default_rng(3)
    q, v = random_configurations(arm, 1, seed=3)[0], rng.normal(size=6)
    np.testing.assert_allclose(arm.tool_velocity(q, v), arm.jacobian(q) @ v, atol=1e-14)


def test_theta_offset_is_added_to_the_joint_angle(cfg):
    offset_deg = [10.0, -20.0, 30.0, 0.0, 5.0, -45.0]
    shifted = KiroArm.from_config(cfg.with_overrides({"robot.dh_theta_offset_deg": offset_deg}))
    plain = KiroArm.from_config(cfg)
    for q in random_configurations(plain, 10, seed=11):
        p_s, R_s = shifted.tool_pose(q)
        p_p, R_p = plain.tool_pose(q + np.deg2rad(offset_deg))
        np.testing.assert_allclose(p_s, p_p, atol=1e-12)
        np.testing.assert_allclose(R_s, R_p, atol=1e-12)


def test_link_inertial_parameters_follow_the_config_layout(cfg):
    """link_inertia_kgm2 is Ixx Iyy Izz Ixy Ixz Iyz per link (about the COM), link_com_m xyz per link."""
    inertia = list(cfg["robot.link_inertia_kgm2"])
    inertia[6:12] = [0.5, 2.0, 2.2, 0.01, -0.02, 0.03]  # link 2
    com = list(cfg["robot.link_com_m"])
    com[3:6] = [0.38, 0.01, -0.02]
    changed = cfg.with_overrides({"robot.link_inertia_kgm2": inertia, "robot.link_com_m": com})
    arm = KiroArm.from_config(changed)
    body = arm.model.inertias[2]
    assert body.mass == cfg["robot.link_mass_kg"][1]
    np.testing.assert_allclose(body.lever, [0.38, 0.01, -0.02], atol=1e-15)
    expected = [[0.5, 0.01, -0.02], [0.01, 2.0, 0.03], [-0.02, 0.03, 2.2]]
    np.testing.assert_allclose(body.inertia, expected, atol=1e-15)  # pin.Inertia stores it about the COM


# --- dynamics ---------------------------------------------------------------------------------


def test_mass_matrix_is_symmetric_positive_definite(arm):
    for q in random_configurations(arm, N_RANDOM, seed=4):
        M = arm.mass_matrix(q)
        np.testing.assert_array_equal(M, M.T)
        assert np.linalg.eigvalsh(M).min() > 0.0, f"M not positive definite at q={q}"


def test_mass_matrix_includes_armature_on_the_diagonal(arm):
    q = random_configurations(arm, 1, seed=5)[0]
    model = arm.model.copy()
    model.armature = np.zeros(6)
    M_rigid = pin.crba(model, model.createData(), q)
    M_rigid = np.triu(M_rigid) + np.triu(M_rigid, 1).T
    np.testing.assert_allclose(arm.mass_matrix(q) - M_rigid, np.diag(arm.params.armature), atol=1e-12)


def test_mdot_minus_2c_is_skew_symmetric(arm):
    """Property 1: with Ṁ from finite differences along v, xᵀ(Ṁ − 2C)x = 0 and N + Nᵀ = 0."""
    rng = np.random.default_rng(6)
    h = 1e-6
    for q in random_configurations(arm, 20, seed=6):
        v = rng.normal(scale=1.0, size=6)
        M_dot = (arm.mass_matrix(q + h * v) - arm.mass_matrix(q - h * v)) / (2 * h)
        N = M_dot - 2 * arm.coriolis(q, v)
        scale = max(1.0, np.abs(M_dot).max())
        assert np.abs(N + N.T).max() < 1e-6 * scale, f"Ṁ − 2C not skew at q={q}, v={v}"
        for _ in range(5):
            x = rng.normal(size=6)
            assert abs(x @ N @ x) < 1e-6 * scale * (x @ x)


def test_coriolis_times_v_plus_gravity_is_nonlinear_effects(arm):
    rng = np.random.default_rng(7)
    for q in random_configurations(arm, 10, seed=7):
        v = rng.normal(size=6)
        np.testing.assert_allclose(
            arm.coriolis(q, v) @ v + arm.gravity(q), arm.nonlinear_effects(q, v), rtol=1e-10, atol=1e-9
        )


def test_forward_dynamics_satisfies_equation_1(arm):
    """M q̈ + C v + G + Jᵀ f = τ (eq. 1, Δ = 0) for random τ and tool wrenches f."""
    rng = np.random.default_rng(8)
    for q in random_configurations(arm, 20, seed=8):
        v = rng.normal(size=6)
        tau = rng.normal(scale=500.0, size=6)
        f = rng.normal(scale=200.0, size=6)
        for f_ext in (None, f):
            qdd = arm.forward_dynamics(q, v, tau, f_ext)
            load = 0.0 if f_ext is None else arm.jacobian(q).T @ f_ext
            lhs = arm.mass_matrix(q) @ qdd + arm.coriolis(q, v) @ v + arm.gravity(q) + load
            np.testing.assert_allclose(lhs, tau, rtol=1e-9, atol=1e-8, err_msg=f"q={q}, f={f_ext}")


def potential_energy(arm: KiroArm, q) -> float:
    """Σ m_i g·(−p_com,i) with the COM positions from the test's own DH product."""
    p = arm.params
    U = 0.0
    for i, T in enumerate(reference_dh_frames(q)[:6]):
        p_com = T[:3, :3] @ p.com[i] + T[:3, 3]
        U -= p.mass[i] * p.gravity @ p_com
    return U


def test_gravity_is_gradient_of_potential_energy(arm):
    h = 1e-6
    for q in random_configurations(arm, 20, seed=9):
        U = [(potential_energy(arm, q + h * e), potential_energy(arm, q - h * e)) for e in np.eye(6)]
        G_fd = np.array([(u_plus - u_minus) / (2 * h) for u_plus, u_minus in U])
        np.testing.assert_allclose(arm.gravity(q), G_fd, atol=1e-6, err_msg=f"q={q}")
        # and the model's own potential energy agrees with the hand-written sum
        U_pin = pin.computePotentialEnergy(arm.model, arm.data, q)
        assert U_pin == pytest.approx(potential_energy(arm, q), abs=1e-9)


# --- initial configuration --------------------------------------------------------------------


def test_initial_configuration_reaches_x_initial_elbow_up_within_limits(arm, cfg):
    p_target = np.asarray(cfg["task.x_initial_mm"]) * 1e-3
    R_target = pin.utils.rpyToMatrix(*np.deg2rad(cfg["task.tool_rpy_deg"]))
    np.testing.assert_allclose(p_target, [2.0, 0.0, 0.15])  # paper, sec. 4.2
    q = arm.inverse_kinematics(p_target, R_target, np.deg2rad(cfg["robot.q_initial_guess_deg"]))
    p, R = arm.tool_pose(q)
    assert np.linalg.norm(p - p_target) < 1e-9
    assert np.linalg.norm(pin.log3(R @ R_target.T)) < 1e-9
    assert np.all(q >= arm.params.lower) and np.all(q <= arm.params.upper), np.rad2deg(q)
    joint3_origin = reference_dh_frames(q)[2][:3, 3]
    assert joint3_origin[2] > 0.3, f"elbow not up: joint-3 origin at z = {joint3_origin[2]:.3f} m"


def test_inverse_kinematics_raises_on_unreachable_target(arm):
    with pytest.raises(RuntimeError, match="did not converge"):
        arm.inverse_kinematics(np.array([10.0, 0.0, 0.0]), np.eye(3), np.zeros(6), max_iter=20)


# --- URDF -------------------------------------------------------------------------------------


def test_committed_urdf_is_up_to_date_with_the_config():
    expected = urdf_from_dh(ArmParams.from_config(load_config()))
    assert URDF_PATH.is_file(), f"{URDF_PATH} is missing; generate it from the repo root with:\n{REGENERATE}"
    assert URDF_PATH.read_text() == expected, (
        f"{URDF_PATH} is stale (it differs from urdf_from_dh of config/kiro.yaml); "
        f"regenerate it from the repo root with:\n{REGENERATE}"
    )


def test_urdf_loaded_by_pinocchio_matches_kiro_arm(arm):
    model = pin.buildModelFromXML(URDF_PATH.read_text())
    assert model.nq == 6
    assert list(model.names) == list(arm.model.names)
    # A URDF carries neither gravity nor reflected actuator inertia: supply them as KiroArm does.
    model.gravity = pin.Motion(arm.params.gravity, np.zeros(3))
    model.armature = np.asarray(arm.params.armature, dtype=float).copy()
    np.testing.assert_allclose(model.lowerPositionLimit, arm.params.lower, atol=1e-8)
    np.testing.assert_allclose(model.upperPositionLimit, arm.params.upper, atol=1e-8)
    data = model.createData()
    tool = model.getFrameId(TOOL_FRAME)
    for q in random_configurations(arm, 20, seed=10):
        pin.framesForwardKinematics(model, data, q)
        p, R = arm.tool_pose(q)
        np.testing.assert_allclose(data.oMf[tool].translation, p, atol=1e-9)
        np.testing.assert_allclose(data.oMf[tool].rotation, R, atol=1e-9)
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        np.testing.assert_allclose(M, arm.mass_matrix(q), atol=1e-9)
        np.testing.assert_allclose(pin.computeGeneralizedGravity(model, data, q), arm.gravity(q), atol=1e-9)


def test_the_engine_packs_the_arm_model_for_the_kernels_once(monkeypatch):
    """Plant, inner loop, outer loop and IK step one arm: its kernel arrays are built once and shared."""
    from kiro_hydraulic.model import rigid_body as rb
    from kiro_hydraulic.sim.engine import Engine

    calls = []
    pack = rb.rigid_body_arrays
    monkeypatch.setattr(rb, "rigid_body_arrays", lambda *a: calls.append(a) or pack(*a))
    engine = Engine(load_config("step_wall", overrides={"scenario.duration_s": 0.01}))
    assert len(calls) == 1
    Rp, pp, *_, tool = engine.arm.arrays
    for kin in (engine.outer._kin, engine.outer.ik._kin):
        assert all(a is b for a, b in zip(kin, (Rp, pp, tool), strict=True))
