"""Verification of the plant (kiro_hydraulic/model/plant.py, hydraulics.py, rigid_body.py, environment.py).

References are independent of the code under test wherever possible:

- rigid body: Pinocchio (``pin.rnea``, ``pin.crba``, ``pin.aba``, frame kinematics) is the model of record;
  the compiled RNEA / mass matrix / forward dynamics must reproduce it;
- integrator: ``scipy.integrate.solve_ivp(method="Radau")`` on the same right-hand side, restarted on each
  1 ms period with the valve input held (the amplifier's zero-order hold);
- hydraulics: eq. (4)–(8) (docs/equations.md §2) evaluated here from the paper's Table 1 / Table 2 numbers,
  which are typed in this file (not read from config/kiro.yaml); the dead volumes and the leakage
  coefficient are not in the paper and come from the config;
- environment: eq. (50)–(52) with the wall numbers typed here (mm, as in the paper).

Units: SI (m, rad, Pa, m³/s) unless a name says otherwise.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

from kiro_hydraulic.config import load_config
from kiro_hydraulic.model import environment as env_mod
from kiro_hydraulic.model import hydraulics as hyd
from kiro_hydraulic.model import rigid_body as rb
from kiro_hydraulic.model.plant import Plant

# --- paper values, typed here ------------------------------------------------------------------
# Table 1
BETA = 1.5e9  # Pa
C_D = 0.62
RHO = 861.0  # kg/m³
P_S = 200.0e5  # Pa
P_T = 3.0e5  # Pa
OMEGA = 0.0024  # m
K_V = 0.333e-3  # m/V
# Table 2: cylinders 1–5 bore / rod / stroke [mm]; rotary actuator 6
BORE_MM = np.array([70.0, 80.0, 80.0, 70.0, 63.0])
ROD_MM = np.array([45.0, 50.0, 50.0, 45.0, 40.0])
STROKE_MM = np.array([192.0, 180.0, 200.0, 175.0, 100.0])
A_R = 1.023e-4  # m³/rad
ROTARY_RANGE_DEG = 280.0
# Table 3
K_E = 2000.0  # N/m
# Eq. 50–52 and sec. 4.2
WALL_MM, LOSS_S, WALL_AFTER_STEP_MM, WALL_AFTER_RIPPLE_MM = 2200.0, 7.62, 2530.0, 2535.0
RIPPLE_MM, RIPPLE_PERIOD_S, RIPPLE_END_S = 20.0, 1.75, 7.0
MU = 0.001
X_INITIAL_MM = np.array([2000.0, 0.0, 150.0])

A1_TABLE = np.append(np.pi / 4 * (BORE_MM * 1e-3) ** 2, A_R)
A2_TABLE = np.append(np.pi / 4 * ((BORE_MM * 1e-3) ** 2 - (ROD_MM * 1e-3) ** 2), A_R)
STROKE_TABLE = np.append(STROKE_MM * 1e-3, np.deg2rad(ROTARY_RANGE_DEG))

N_RANDOM = 40
RB_RTOL = 1e-10
RHS_RTOL = 1e-9
NO_LEAK = {"hydraulics.leakage_m3_per_s_pa": [0.0] * 6}


def assert_close(actual, desired, rtol, what=""):
    """|actual − desired| ≤ rtol · max|desired| elementwise (relative to the magnitude of the quantity)."""
    actual, desired = np.asarray(actual, float), np.asarray(desired, float)
    scale = max(float(np.abs(desired).max()), 1e-300)
    err = float(np.abs(actual - desired).max())
    assert err <= rtol * scale, f"{what}: max error {err:.3e} > {rtol:.0e} × {scale:.3e}"


@pytest.fixture(scope="module")
def hp(cfg):
    return hyd.HydraulicParams.from_config(cfg)


def chamber_without_leakage(hp):
    chamber = hp.chamber().copy()
    chamber[4] = 0.0
    return chamber


# ================================================================================================
# compiled rigid body vs Pinocchio
# ================================================================================================


@pytest.fixture(scope="module")
def rb_samples(arm):
    """Random (q, v, a, f, τ) with q within the joint limits; f is the tool-point force on the environment."""
    rng = np.random.default_rng(20201113)
    out = []
    for _ in range(N_RANDOM):
        q = rng.uniform(arm.params.lower, arm.params.upper)
        v = rng.uniform(-2.0, 2.0, 6)
        a = rng.uniform(-20.0, 20.0, 6)
        f = rng.uniform(-500.0, 500.0, 3)
        tau = rng.uniform(-3000.0, 3000.0, 6)
        out.append((q, v, a, f, tau))
    return out


@pytest.fixture(scope="module")
def rb_arrays(arm):
    return rb.rigid_body_arrays(arm.model, arm.tool_id)


def _compiled_state(q, rb_arrays):
    Rp, pp, mass, com, inertia, armature, gravity, tool = rb_arrays
    R, o = rb.kinematics(q, Rp, pp, tool)
    c, Iw = rb.world_inertia(R, o, com, inertia)
    return R, o, c, Iw


def test_compiled_rnea_equals_pinocchio_rnea_plus_jacobian_transpose_tool_force(arm, rb_arrays, rb_samples):
    _, _, mass, _, _, armature, gravity, _ = rb_arrays
    for q, v, a, f, _ in rb_samples:
        R, o, c, Iw = _compiled_state(q, rb_arrays)
        J = arm.jacobian(q)[0:3]
        expected = pin.rnea(arm.model, arm.data, q, v, a) + J.T @ f
        assert_close(rb.rnea(v, a, f, R, o, c, Iw, mass, armature, gravity), expected, RB_RTOL, "rnea")


def test_compiled_mass_matrix_equals_pinocchio_crba_with_armature(arm, rb_arrays, rb_samples):
    _, _, mass, _, _, armature, _, _ = rb_arrays
    assert np.all(armature > 0.0)  # otherwise the armature part of the comparison is vacuous
    for q, *_ in rb_samples:
        R, o, c, Iw = _compiled_state(q, rb_arrays)
        M_pin = pin.crba(arm.model, arm.data, q)
        M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T
        M = rb.mass_matrix(R, o, c, Iw, mass, armature)
        assert_close(M, M_pin, RB_RTOL, "mass matrix")
        assert np.array_equal(M, M.T)
        M_bare = rb.mass_matrix(R, o, c, Iw, mass, np.zeros(6))
        assert_close(np.diag(M - M_bare), armature, 1e-12, "armature on the diagonal")


def test_compiled_forward_dynamics_equals_pinocchio_aba_with_tool_force(arm, rb_arrays, rb_samples):
    _, _, mass, _, _, armature, gravity, _ = rb_arrays
    for q, v, _, f, tau in rb_samples:
        R, o, c, Iw = _compiled_state(q, rb_arrays)
        J = arm.jacobian(q)[0:3]
        expected = pin.aba(arm.model, arm.data, q, v, tau - J.T @ f)
        acc = rb.forward_dynamics(v, tau, f, R, o, c, Iw, mass, armature, gravity)
        assert_close(acc, expected, RB_RTOL, "forward dynamics")


def test_compiled_kinematics_tool_point_and_velocity_equal_pinocchio(arm, rb_arrays, rb_samples):
    for q, v, *_ in rb_samples:
        R, o, _, _ = _compiled_state(q, rb_arrays)
        p_tool, R_tool = arm.tool_pose(q)
        assert_close(o[6], p_tool, RB_RTOL, "tool point")
        assert_close(R[6], R_tool, RB_RTOL, "tool rotation")
        assert_close(rb.tool_velocity(v, R, o), arm.jacobian(q)[0:3] @ v, RB_RTOL, "tool velocity")


def test_compiled_tool_pose_and_jacobian_equal_pinocchio_to_1e12(arm, rb_arrays, rb_samples):
    Rp, pp, *_, tool = rb_arrays
    for q, v, *_ in rb_samples:
        p, R = rb.tool_pose(q, Rp, pp, tool)
        p_pin, R_pin = arm.tool_pose(q)
        assert np.abs(p - p_pin).max() <= 1e-12 and np.abs(R - R_pin).max() <= 1e-12
        R_all, o_all = rb.kinematics(q, Rp, pp, tool)
        assert np.abs(rb.tool_jacobian(R_all, o_all) - arm.jacobian(q)).max() <= 1e-12
        p2, quat, v_tool = rb.tool_state(q, v, Rp, pp, tool)
        assert np.array_equal(p2, p)
        assert np.abs(quat - pin.Quaternion(R_pin).coeffs()).max() <= 1e-12
        assert np.abs(v_tool - arm.jacobian(q)[0:3] @ v).max() <= 1e-12 * max(1.0, np.abs(v_tool).max())


def test_compiled_joint_space_terms_equal_pinocchio_mass_matrix_gravity_and_jacobian(arm, rb_arrays, rb_samples):
    Rp, pp, mass, com, inertia, armature, gravity, tool = rb_arrays
    for q, *_ in rb_samples:
        M, G, J = rb.joint_space_terms(q, Rp, pp, tool, mass, com, inertia, armature, gravity)
        assert_close(M, arm.mass_matrix(q), 1e-12, "mass matrix")
        assert_close(G, arm.gravity(q), 1e-12, "gravity")
        assert np.abs(J - arm.jacobian(q)).max() <= 1e-12


def test_compiled_rotation_quaternion_equals_pinocchio_on_every_branch():
    rng = np.random.default_rng(11)
    rotations = [pin.exp3(rng.normal(size=3)) for _ in range(50)]
    rotations += [pin.exp3(np.pi * np.eye(3)[i] * (1.0 - 1e-9)) for i in range(3)]  # trace ≈ −1: each axis
    rotations += [np.eye(3), np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0])]
    for R in rotations:
        assert np.abs(rb.rotation_quaternion(R) - pin.Quaternion(R).coeffs()).max() <= 1e-12


def _random_plant_states(plant, rng, n, v_scale):
    lower, upper = plant.arm.params.lower, plant.arm.params.upper
    states = []
    for _ in range(n):
        q = rng.uniform(lower, upper)
        v = rng.uniform(-1.0, 1.0, 6) * v_scale
        p1 = rng.uniform(P_T, P_S, 6)
        p2 = rng.uniform(P_T, P_S, 6)
        u = rng.uniform(-12.0, 12.0, 6)  # includes saturated commands
        t = rng.uniform(0.0, 12.0)
        states.append((t, np.concatenate([q, v, p1, p2]), u))
    return states


@pytest.mark.parametrize(
    ("scenario", "overrides"),
    [
        ("step_wall", {}),  # mostly free motion
        ("step_wall", {"scenario.wall_x_mm": 300.0}),  # mostly in contact with the wall
        ("friction", {"scenario.wall_x_mm": 300.0}),  # in contact, rippled wall, friction along z
    ],
)
def test_plant_rhs_equals_pinocchio_reference_rhs(scenario, overrides):
    plant = Plant(load_config(scenario, overrides=overrides))
    rng = np.random.default_rng(7)
    # v_scale 1: the regularised friction is saturated; 1e-3: tool speeds ~ V_FRICTION, the smooth part of tanh
    states = _random_plant_states(plant, rng, N_RANDOM, 1.0) + _random_plant_states(plant, rng, 10, 1e-3)
    n_contact = n_friction = 0
    for t, y, u in states:
        p_tool, _ = plant.arm.tool_pose(y[0:6])
        f = env_mod.contact_force(p_tool, plant.arm.jacobian(y[0:6])[0:3] @ y[6:12], t, plant.env)
        n_contact += f[0] > 0.0
        n_friction += f[2] != 0.0
        dy, dy_ref = plant.rhs(t, y, u), plant.rhs_pinocchio(t, y, u)
        assert np.array_equal(dy[0:6], dy_ref[0:6])
        assert_close(dy[6:12], dy_ref[6:12], RHS_RTOL, f"joint accelerations at t={t:.3f}")
        assert_close(dy[12:24], dy_ref[12:24], RHS_RTOL, f"pressure rates at t={t:.3f}")
    if overrides:
        assert n_contact >= len(states) // 2, "the wall was meant to be in contact for most states"
    if scenario == "friction":
        assert n_friction >= len(states) // 2, "friction was meant to act for most states"


# ================================================================================================
# plant integrator vs Radau
# ================================================================================================

RADAU_T = 2.0  # s
VALVE_FREQ_HZ = np.array([0.7, 1.1, 1.7, 2.3, 2.9, 3.7])  # distinct per valve
VALVE_AMP_V = 1.5
# friction scenario with the wall moved to 2010 mm: the run makes and loses contact with the rippled wall
RADAU_SCENARIO = ("friction", {"scenario.wall_x_mm": 2010.0})


def valve_input(k, dt):
    """u_i = 1.5 sin(2π f_i t + i) V, sampled at the start of period k and held."""
    return VALVE_AMP_V * np.sin(2.0 * np.pi * VALVE_FREQ_HZ * (k * dt) + np.arange(6))


def _run_plant(substeps):
    plant = Plant(load_config(RADAU_SCENARIO[0], overrides={**RADAU_SCENARIO[1], "plant.substeps": substeps}))
    n = int(round(RADAU_T / plant.dt))
    traj = [plant.y.copy()]
    for k in range(n):
        plant.step(valve_input(k, plant.dt))
        traj.append(plant.y.copy())
    return np.array(traj)


@pytest.fixture(scope="module")
def radau_reference():
    """Radau (rtol 1e-9; atol 1e-10 for q, q̇ and 1e-2 Pa for pressures), restarted on each period."""
    plant = Plant(load_config(RADAU_SCENARIO[0], overrides=RADAU_SCENARIO[1]))
    dt = plant.dt
    n = int(round(RADAU_T / dt))
    atol = np.concatenate([np.full(12, 1e-10), np.full(12, 1e-2)])
    y = plant.initial_state()
    traj = [y.copy()]
    n_contact = 0
    for k in range(n):
        u = valve_input(k, dt)
        sol = solve_ivp(
            lambda t, yy, u=u: plant.rhs(t, yy, u), (k * dt, (k + 1) * dt), y, method="Radau", rtol=1e-9, atol=atol
        )
        assert sol.success, sol.message
        y = sol.y[:, -1].copy()
        traj.append(y)
        p_tool, _ = plant.arm.tool_pose(y[0:6])
        n_contact += p_tool[0] > env_mod.wall_position((k + 1) * dt, plant.env)
    return np.array(traj), n_contact


@pytest.fixture(scope="module")
def integrator_errors(radau_reference, cfg):
    """{substeps: (max |q − q_ref| [rad], max |P − P_ref| [Pa])} over the run."""
    ref, _ = radau_reference
    out = {}
    for s in sorted({2, 4, 8, int(cfg["plant.substeps"])}):
        traj = _run_plant(s)
        out[s] = (float(np.abs(traj[:, 0:6] - ref[:, 0:6]).max()), float(np.abs(traj[:, 12:24] - ref[:, 12:24]).max()))
    return out


@pytest.mark.slow
def test_radau_reference_run_exercises_motion_and_contact(radau_reference):
    ref, n_contact = radau_reference
    assert np.abs(ref[:, 0:6] - ref[0, 0:6]).max() > 0.05  # the arm really moves (rad)
    assert np.abs(ref[:, 12:24] - ref[0, 12:24]).max() > 20e5  # and the pressures swing (Pa)
    assert n_contact >= 50  # periods ending in contact with the wall
    assert np.all(ref[:, 12:24] > P_T) and np.all(ref[:, 12:24] < P_S)


@pytest.mark.slow
def test_plant_integrator_matches_radau_at_configured_substeps(integrator_errors, cfg):
    err_q, err_p = integrator_errors[int(cfg["plant.substeps"])]
    assert err_q <= 1e-4, f"joint angle error {err_q:.3e} rad"
    assert err_p <= 0.5e5, f"chamber pressure error {err_p / 1e5:.3e} bar"


@pytest.mark.slow
def test_plant_integrator_error_shrinks_fourth_order_with_substeps(integrator_errors):
    (q2, p2), (q4, p4), (q8, p8) = integrator_errors[2], integrator_errors[4], integrator_errors[8]
    # RK4: halving the step divides the error by ~16 while it stays well above the Radau tolerance
    assert 8.0 <= q2 / q4 <= 32.0, f"q error ratio 2→4 substeps: {q2 / q4:.1f}"
    assert 8.0 <= p2 / p4 <= 32.0, f"pressure error ratio 2→4 substeps: {p2 / p4:.1f}"
    assert q8 < q4 and p8 < p4


# ================================================================================================
# hydraulic invariants (numba kernels called with hand-built states)
# ================================================================================================


def _mid_state(hp):
    """A state with every actuator inside its stroke and pressures inside [P_t, P_s]."""
    xa = 0.4 * hp.stroke
    p1 = np.array([120.0, 80.0, 150.0, 60.0, 100.0, 90.0]) * 1e5
    p2 = np.array([70.0, 110.0, 40.0, 130.0, 100.0, 50.0]) * 1e5
    return xa, p1, p2


def test_paper_tables_reach_the_hydraulic_parameters(hp):
    assert_close(hp.A1, A1_TABLE, 1e-12, "A1")
    assert_close(hp.A2, A2_TABLE, 1e-12, "A2")
    assert_close(hp.k_orifice, C_D * OMEGA * np.sqrt(2.0 / RHO), 1e-12, "orifice coefficient")
    assert hp.beta == BETA and hp.P_s == P_S and hp.P_t == P_T
    assert np.all(hp.K_v == K_V)


def test_closed_valves_blocked_pistons_without_leakage_keep_pressures_exactly(hp):
    xa, p1, p2 = _mid_state(hp)
    dp1, dp2 = hyd.pressure_rates(
        np.zeros(6), p1, p2, xa, np.zeros(6), hp.geometry(), chamber_without_leakage(hp), hp.scalars()
    )
    assert np.all(dp1 == 0.0) and np.all(dp2 == 0.0)


def test_closed_valves_without_leakage_hold_the_arm_at_its_initial_configuration():
    """u = 0, leakage off, arm free to move: the holding pressures are an equilibrium (drift < 1e-6 rad in 0.5 s).

    With the configured leakage the same run sags (the pressures equalise through the seals), which is
    what makes the zero-leakage hold a non-trivial check of the holding pressures.
    """
    for overrides, sags in ((NO_LEAK, False), ({}, True)):
        plant = Plant(load_config(overrides=overrides))
        y0 = plant.initial_state()
        assert np.array_equal(plant.y, y0)
        drift = 0.0
        for _ in range(500):
            plant.step(np.zeros(6))
            drift = max(drift, float(np.abs(plant.y[0:6] - y0[0:6]).max()))
        if sags:
            assert drift > 1e-4, f"leakage should let the arm sag, drift {drift:.3e} rad"
        else:
            assert drift < 1e-6, f"drift {drift:.3e} rad"
            assert np.abs(plant.y[12:24] - y0[12:24]).max() < 1.0  # Pa


@pytest.mark.parametrize("u", [3.0, -3.0, 10.0, -7.5])
def test_blocked_piston_pressure_rises_at_beta_over_volume_times_valve_flow(hp, cfg, u):
    xa, p1, p2 = _mid_state(hp)
    uu = np.full(6, u)
    dp1, dp2 = hyd.pressure_rates(uu, p1, p2, xa, np.zeros(6), hp.geometry(), chamber_without_leakage(hp), hp.scalars())
    # eq. 7–8 from Table 1; the dead volumes are not in the paper (config)
    xv = K_V * u
    if u > 0:
        Q1 = C_D * OMEGA * xv * np.sqrt(2.0 / RHO * (P_S - p1))
        Q2 = C_D * OMEGA * xv * np.sqrt(2.0 / RHO * (p2 - P_T))
    else:
        Q1 = C_D * OMEGA * xv * np.sqrt(2.0 / RHO * (p1 - P_T))
        Q2 = C_D * OMEGA * xv * np.sqrt(2.0 / RHO * (P_S - p2))
    V1 = np.asarray(cfg["hydraulics.dead_volume_a_m3"]) + A1_TABLE * xa
    V2 = np.asarray(cfg["hydraulics.dead_volume_b_m3"]) + A2_TABLE * (STROKE_TABLE - xa)
    assert_close(dp1, BETA / V1 * Q1, 1e-12, "cap-side rate")
    assert_close(dp2, -BETA / V2 * Q2, 1e-12, "rod-side rate")
    assert np.all(np.sign(dp1) == np.sign(u)) and np.all(np.sign(dp2) == -np.sign(u))


def test_valve_flows_vanish_at_the_pressure_boundaries(hp):
    chamber, scal = hp.chamber(), hp.scalars()
    mid = np.full(6, 100e5)
    full, empty = np.full(6, P_S), np.full(6, P_T)
    pos, neg = np.full(6, 4.0), np.full(6, -4.0)
    # away from the boundaries both flows are non-zero (so the zeros below mean something)
    for u in (pos, neg):
        q1, q2 = hyd.valve_flows(u, mid, mid, chamber, scal)
        assert np.all(q1 != 0.0) and np.all(q2 != 0.0)
    assert np.all(hyd.valve_flows(pos, full, mid, chamber, scal)[0] == 0.0)  # Q1 = 0 at P1 = P_s, u > 0
    assert np.all(hyd.valve_flows(neg, empty, mid, chamber, scal)[0] == 0.0)  # Q1 = 0 at P1 = P_t, u < 0
    assert np.all(hyd.valve_flows(pos, mid, empty, chamber, scal)[1] == 0.0)  # Q2 = 0 at P2 = P_t, u > 0
    assert np.all(hyd.valve_flows(neg, mid, full, chamber, scal)[1] == 0.0)  # Q2 = 0 at P2 = P_s, u < 0
    # beyond the boundary the root is clipped: no reverse flow through a metering edge
    assert np.all(hyd.valve_flows(pos, full + 1e5, mid, chamber, scal)[0] == 0.0)
    assert np.all(hyd.valve_flows(neg, mid, full + 1e5, chamber, scal)[1] == 0.0)


def test_valve_command_saturates_at_u_max(hp):
    chamber, scal = hp.chamber(), hp.scalars()
    assert hp.u_max == 10.0
    p1 = np.array([120.0, 80.0, 150.0, 60.0, 100.0, 90.0]) * 1e5
    p2 = np.array([70.0, 110.0, 40.0, 130.0, 100.0, 50.0]) * 1e5
    for sign in (1.0, -1.0):
        f_max = hyd.valve_flows(np.full(6, sign * 10.0), p1, p2, chamber, scal)
        f_20 = hyd.valve_flows(np.full(6, sign * 20.0), p1, p2, chamber, scal)
        f_5 = hyd.valve_flows(np.full(6, sign * 5.0), p1, p2, chamber, scal)
        for a, b, h in zip(f_max, f_20, f_5, strict=True):
            assert np.array_equal(a, b)
            assert_close(h, 0.5 * a, 1e-14, "flow linear in the spool position below saturation")


def test_leakage_alone_equalises_chamber_pressures_and_conserves_oil_volume(hp):
    xa, _, _ = _mid_state(hp)
    geom, chamber, scal = hp.geometry(), hp.chamber(), hp.scalars()
    C = chamber[4]
    assert np.all(C > 0.0)
    v1, v2 = hyd.chamber_volumes(xa, geom, chamber)
    for high, low in ((150e5, 50e5), (40e5, 160e5)):
        p1, p2 = np.full(6, high), np.full(6, low)
        dp1, dp2 = hyd.pressure_rates(np.zeros(6), p1, p2, xa, np.zeros(6), geom, chamber, scal)
        if high > low:
            assert np.all(dp1 < 0.0) and np.all(dp2 > 0.0)
        else:
            assert np.all(dp1 > 0.0) and np.all(dp2 < 0.0)
        assert_close(dp1, -BETA / v1 * C * (p1 - p2), 1e-12, "cap-side leakage rate")
        # the oil leaving chamber 1 enters chamber 2: V1 Ṗ1 / β + V2 Ṗ2 / β = 0
        np.testing.assert_allclose(v1 * dp1 + v2 * dp2, 0.0, atol=1e-12 * np.abs(v1 * dp1).max())


def test_actuator_force_is_a1_p1_minus_a2_p2_with_table_2_areas(hp):
    _, p1, p2 = _mid_state(hp)
    expected = A1_TABLE * p1 - A2_TABLE * p2
    assert_close(hyd.actuator_force(p1, p2, hp.chamber()), expected, 1e-12, "actuator force")
    assert_close(hyd.actuator_force(p1, p2, hp.chamber())[5], A_R * (p1[5] - p2[5]), 1e-12, "rotary torque")


def test_joint_torque_is_actuator_jacobian_times_force_inside_the_stroke(arm, hp):
    geom, chamber, scal = hp.geometry(), hp.chamber(), hp.scalars()
    q = 0.5 * (arm.params.lower + arm.params.upper)
    xa, ja = hyd.actuator_position(q, geom)
    _, p1, p2 = _mid_state(hp)
    tau = hyd.joint_torque(p1, p2, xa, np.zeros(6), ja, geom, chamber, scal)
    assert_close(tau, ja * (A1_TABLE * p1 - A2_TABLE * p2), 1e-12, "joint torque (eq. 4)")


def test_actuator_jacobian_equals_finite_difference_of_actuator_position(arm, hp):
    geom = hp.geometry()
    rng = np.random.default_rng(3)
    h = 1e-6
    for _ in range(N_RANDOM):
        q = rng.uniform(arm.params.lower + 2 * h, arm.params.upper - 2 * h)
        _, ja = hyd.actuator_position(q, geom)
        fd = np.empty(6)
        for i in range(6):
            dq = np.zeros(6)
            dq[i] = h
            fd[i] = (hyd.actuator_position(q + dq, geom)[0][i] - hyd.actuator_position(q - dq, geom)[0][i]) / (2 * h)
        assert_close(ja, fd, 1e-8, "J_a")
        assert np.all(ja > 0.0)


def test_stroke_spans_table_2_between_the_joint_limits(arm, hp):
    """The mounting (config, assumed) was sized so x_a = 0 at the lower limit and the Table 2 stroke at the upper.

    The mount dimensions are rounded to 0.1 mm, so the upper end is met to within ~0.05 mm; the test allows 0.1 mm
    (rotary actuator: exact). J_a > 0 over the whole range (no dead centre inside the joint range).
    """
    geom = hp.geometry()
    xa_lo, _ = hyd.actuator_position(arm.params.lower, geom)
    xa_hi, _ = hyd.actuator_position(arm.params.upper, geom)
    np.testing.assert_allclose(xa_lo, 0.0, atol=1e-12)
    np.testing.assert_allclose(xa_hi[0:5], STROKE_TABLE[0:5], atol=0.1e-3)
    assert_close(xa_hi[5], STROKE_TABLE[5], 1e-12, "rotary range")
    assert_close(hp.stroke, STROKE_TABLE, 1e-12, "configured strokes")
    for s in np.linspace(0.0, 1.0, 201):
        _, ja = hyd.actuator_position(arm.params.lower + s * (arm.params.upper - arm.params.lower), geom)
        assert np.all(ja > 0.0)


# ================================================================================================
# environment (eq. 50–52)
# ================================================================================================


@pytest.fixture(scope="module")
def envs():
    return {name: env_mod.environment_vector(load_config(name)) for name in ("step_wall", "rippled_wall", "friction")}


def test_wall_force_is_spring_only_in_contact(envs):
    env = envs["step_wall"]
    x_env = WALL_MM * 1e-3
    v = np.array([0.1, 0.0, 0.05])
    for depth in (1e-6, 1e-3, 0.05):
        f = env_mod.contact_force(np.array([x_env + depth, 0.0, 0.2]), v, 1.0, env)
        assert_close(f, [K_E * depth, 0.0, 0.0], 1e-9, "wall force")
    for gap in (0.0, 1e-6, 0.1):
        f = env_mod.contact_force(np.array([x_env - gap, 0.0, 0.2]), v, 1.0, env)
        assert np.all(f == 0.0)


def test_step_wall_moves_at_exactly_7_62_s(envs):
    env = envs["step_wall"]
    assert env_mod.wall_position(0.0, env) == pytest.approx(WALL_MM * 1e-3, abs=1e-15)
    assert env_mod.wall_position(7.619, env) == pytest.approx(WALL_MM * 1e-3, abs=1e-15)
    assert env_mod.wall_position(7.62, env) == pytest.approx(WALL_AFTER_STEP_MM * 1e-3, abs=1e-15)
    assert env_mod.wall_position(7620 * 0.001, env) == pytest.approx(WALL_AFTER_STEP_MM * 1e-3, abs=1e-15)
    assert env_mod.wall_position(11.0, env) == pytest.approx(WALL_AFTER_STEP_MM * 1e-3, abs=1e-15)
    # the plant's integer clock reaches the loss at step 7620
    plant = Plant(load_config("step_wall"))
    plant.k = 7619
    assert plant.measure().wall_x == pytest.approx(WALL_MM * 1e-3, abs=1e-15)
    plant.k = 7620
    assert plant.measure().wall_x == pytest.approx(WALL_AFTER_STEP_MM * 1e-3, abs=1e-15)


@pytest.mark.parametrize("name", ["rippled_wall", "friction"])
def test_rippled_wall_follows_eq_51(envs, name):
    env = envs[name]
    after = WALL_AFTER_RIPPLE_MM
    for t in (0.0, 0.3, 0.4375, 1.0, 2.9, 5.2, 6.99):
        expected_mm = WALL_MM + RIPPLE_MM * np.sin(2.0 * np.pi * t / RIPPLE_PERIOD_S)
        assert env_mod.wall_position(t, env) == pytest.approx(expected_mm * 1e-3, abs=1e-12), t
    for t in (7.0, 7.3, 7.619):
        assert env_mod.wall_position(t, env) == pytest.approx(WALL_MM * 1e-3, abs=1e-15), t
    for t in (7.62, 8.0, 12.0):
        assert env_mod.wall_position(t, env) == pytest.approx(after * 1e-3, abs=1e-15), t


def test_friction_along_z_has_magnitude_mu_fx_and_opposes_sliding(envs):
    env = envs["friction"]
    assert env[env_mod.MU] == MU
    x_env = env_mod.wall_position(2.0, env)
    p = np.array([x_env + 0.04, 0.0, 0.3])
    for vz in (0.2, -0.2, 0.02, -0.05):
        v = np.array([0.0, 0.0, vz])
        f = env_mod.contact_force(p, v, 2.0, env)
        assert f[0] == pytest.approx(K_E * 0.04, rel=1e-9)
        assert abs(f[2]) == pytest.approx(MU * f[0], rel=1e-6)
        # f is what the tool exerts on the wall; the wall pushes the tool with −f, against v_z
        assert np.sign(-f[2]) == -np.sign(vz)
        assert float(-f @ v) < 0.0  # friction dissipates
    # no contact, no friction
    assert np.all(env_mod.contact_force(np.array([x_env - 0.01, 0.0, 0.3]), np.array([0.0, 0.0, 0.2]), 2.0, env) == 0)
    # the non-friction scenarios have none
    f = env_mod.contact_force(p, np.array([0.0, 0.0, 0.2]), 2.0, envs["rippled_wall"])
    assert f[2] == 0.0


# ================================================================================================
# initial state
# ================================================================================================


def test_reset_puts_the_tool_at_x_initial_at_rest_with_holding_pressures_in_range():
    plant = Plant(load_config())
    m = plant.reset()
    assert m.t == 0.0
    np.testing.assert_allclose(m.tool_position, X_INITIAL_MM * 1e-3, atol=1e-9)
    assert np.all(m.wrench == 0.0)
    assert np.all(plant.y[6:12] == 0.0)
    p1, p2 = plant.y[12:18], plant.y[18:24]
    assert np.all((p1 >= P_T) & (p1 <= P_S)) and np.all((p2 >= P_T) & (p2 <= P_S))
    # the holding pressures balance gravity: the joint accelerations vanish
    acc = plant.rhs(0.0, plant.y, np.zeros(6))[6:12]
    assert np.abs(acc).max() < 1e-9
    # measurement reports the same pressures and the force they make
    assert np.array_equal(m.p1, p1) and np.array_equal(m.p2, p2)
    assert_close(m.actuator_force, A1_TABLE * p1 - A2_TABLE * p2, 1e-12, "measured actuator force")


# ================================================================================================
# determinism and sensor noise
# ================================================================================================


def _drive(plant, n=200):
    ms = []
    for k in range(n):
        ms.append(plant.step(valve_input(k, plant.dt)))
    return ms


def test_identical_plants_with_identical_inputs_are_bit_identical():
    a, b = Plant(load_config("friction")), Plant(load_config("friction"))
    ma, mb = _drive(a), _drive(b)
    assert np.array_equal(a.y, b.y)
    assert np.abs(a.y[0:6] - a.initial_state()[0:6]).max() > 1e-3  # it did move
    for x, y in zip(ma, mb, strict=True):
        assert np.array_equal(x.q, y.q) and np.array_equal(x.p1, y.p1) and np.array_equal(x.wrench, y.wrench)
    # reset restarts the same run
    a.reset()
    _drive(a)
    assert np.array_equal(a.y, b.y)


NOISE = {"sensors.encoder_noise_rad": 1e-5, "sensors.pressure_noise_pa": 2e4, "sensors.force_noise_n": 0.5}


def test_sensor_noise_is_seeded_and_never_touches_the_true_state():
    clean = Plant(load_config("step_wall", overrides={"scenario.wall_x_mm": 1990.0}))  # in contact: force noise shows
    noisy = Plant(load_config("step_wall", overrides={"scenario.wall_x_mm": 1990.0, **NOISE, "sensors.seed": 5}))
    again = Plant(load_config("step_wall", overrides={"scenario.wall_x_mm": 1990.0, **NOISE, "sensors.seed": 5}))
    other = Plant(load_config("step_wall", overrides={"scenario.wall_x_mm": 1990.0, **NOISE, "sensors.seed": 6}))
    m_clean, m_noisy, m_again, m_other = _drive(clean, 50), _drive(noisy, 50), _drive(again, 50), _drive(other, 50)
    # the true state is untouched by the noise
    assert np.array_equal(clean.y, noisy.y) and np.array_equal(clean.y, other.y)
    for c, n, a, o in zip(m_clean, m_noisy, m_again, m_other, strict=True):
        assert np.array_equal(n.tool_position, c.tool_position)
        for field in ("q", "p1", "p2", "wrench"):
            assert np.array_equal(getattr(n, field), getattr(a, field)), field  # same seed: same noise
            assert not np.array_equal(getattr(n, field), getattr(o, field)), field  # other seed: other noise
            assert not np.array_equal(getattr(n, field), getattr(c, field)), field  # noise is there
    dq = np.array([n.q - c.q for n, c in zip(m_noisy, m_clean, strict=True)])
    assert 0.3e-5 < dq.std() < 3e-5
    # reset re-seeds: the same noise sequence again
    noisy.reset()
    m_reset = _drive(noisy, 50)
    assert all(np.array_equal(x.q, y.q) for x, y in zip(m_reset, m_again, strict=True))


@pytest.mark.slow
def test_plant_stays_finite_under_bang_bang_saturated_valves_and_the_rotary_stop_holds(cfg):
    """Random ±10 V / 0 V switching drives the joints into their end stops; the fixed-step integrator
    must stay stable there (the rotary stop once had a pole at c/I ≈ 6.5e4 1/s: NaN within 2 s), and
    joint 6 may pass its limit by no more than the static penetration of full differential pressure
    A_r (P_s − P_t) / k plus 1°. (The cylinders' stops are softer against their forces: see docs/model.md.)"""
    lo, hi = np.radians(cfg["robot.joint_lower_deg"][5]), np.radians(cfg["robot.joint_upper_deg"][5])
    static = (float(cfg["hydraulics.rotary_displacement_m3_per_rad"])
              * (float(cfg["hydraulics.supply_pressure_pa"]) - float(cfg["hydraulics.tank_pressure_pa"]))
              / float(cfg["hydraulics.rotary_end_stop_stiffness"]))
    for seed in range(6):
        plant = Plant(cfg)
        rng = np.random.default_rng(seed)
        u = np.zeros(6)
        worst = 0.0
        for k in range(4000):
            if k % int(rng.integers(1, 50)) == 0:
                u = rng.choice([-10.0, 0.0, 10.0], 6)
            plant.step(u)
            assert np.isfinite(plant.y).all(), f"seed {seed}: non-finite state at step {k}"
            worst = max(worst, lo - plant.y[5], plant.y[5] - hi)
        assert worst <= static + np.radians(1.0), f"seed {seed}: joint 6 {np.degrees(worst):.2f} deg beyond its limit"


def _slam_input(k: int) -> np.ndarray:
    """±10 V on every valve, reversed every 50 ms for 0.1 s, then bursts of 7 ms between centred valves: the
    valves close on a moving arm, whose expanding chambers then get no oil."""
    if k < 100:
        return np.full(6, 10.0 if (k // 50) % 2 == 0 else -10.0)
    if (k // 7) % 3 == 0:
        return np.full(6, -10.0 if (k // 21) % 2 else 10.0)
    return np.zeros(6)


def test_chamber_pressures_stay_between_vapour_and_relief_pressure_when_valves_close_on_a_moving_arm():
    """Cavitation and the port relief valves: the floor (``P_VAPOUR``) and the ceiling
    (``hydraulics.relief_pressure_pa``) the right-hand side puts on a chamber pressure hold for the stepped
    state too. Plain RK4 on the same right-hand side (``Plant.rhs``), sub-step for sub-step, overshoots both
    by bars: the test exercises the case the plant's clamp is there for."""
    cfg = load_config("step_wall")
    relief = cfg["hydraulics.relief_pressure_pa"]
    plant = Plant(cfg)
    plant.reset()
    y, h, t = plant.initial_state(), plant.dt / plant.substeps, 0.0
    stepped, plain = [], []
    for k in range(600):
        u = _slam_input(k)
        m = plant.step(u)
        stepped.append(np.concatenate([m.p1, m.p2]))
        for _ in range(plant.substeps):
            k1 = plant.rhs(t, y, u)
            k2 = plant.rhs(t + h / 2, y + h / 2 * k1, u)
            k3 = plant.rhs(t + h / 2, y + h / 2 * k2, u)
            k4 = plant.rhs(t + h, y + h * k3, u)
            y, t = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), t + h
        plain.append(y[12:24].copy())
    stepped, plain = np.array(stepped), np.array(plain)
    print(f"chamber pressures: plant {stepped.min() / 1e5:.3f} .. {stepped.max() / 1e5:.2f} bar, plain RK4 "
          f"{plain.min() / 1e5:.2f} .. {plain.max() / 1e5:.2f} bar")
    assert plain.min() < hyd.P_VAPOUR - 1e5 and plain.max() > relief + 1e5
    assert stepped.min() >= hyd.P_VAPOUR and stepped.max() <= relief
    assert (stepped == hyd.P_VAPOUR).any(axis=1).sum() > 10  # at the floor, not merely above it
    assert (stepped == relief).any(axis=1).sum() > 10
