"""Tests of the ZOH impedance (control/impedance.py) and the energy tank (control/tank.py).

Units: mm, N, s inside the impedance; J for every energy.
"""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from kiro_hydraulic.control.impedance import ForceImpedance
from kiro_hydraulic.control.shaping import FadingSetpoint, shaping_phi
from kiro_hydraulic.control.tank import ContactArming, EnergyTank, TankSwitch, initial_tank_energy

DT = 1e-3
D_M, B_M, K_M, K_PF, K_IF = 1e-3, 0.1, 0.2, 2.0, 3.0  # Table 3, N-mm units
T_U, T_L = 32.0, 0.1


def make_impedance(eta_f=0.0):
    return ForceImpedance(D_M, B_M, K_M, K_PF, K_IF, eta_f, DT)


def random_inputs(rng, n):
    return rng.normal(0.0, 150.0, size=(n, 3))


# ---------------------------------------------------------------- impedance
def test_zoh_step_matches_solve_ivp():
    rng = np.random.default_rng(1)
    imp = make_impedance()
    imp.reset([300.0, -20.0, 5.0], [0.0, 400.0, -1000.0])
    x, v = imp.dx.copy(), imp.dxdot.copy()
    for u in random_inputs(rng, 60):
        dx, dxdot, dxddot = imp.integrate(u)
        for i in range(3):
            def f(_t, y, i=i, u=u):
                return [y[1], (u[i] - B_M * y[1] - K_M * y[0]) / D_M]

            sol = solve_ivp(f, (0.0, DT), [x[i], v[i]], method="DOP853", rtol=1e-13, atol=1e-12)
            np.testing.assert_allclose([dx[i], dxdot[i]], sol.y[:, -1], rtol=1e-10, atol=1e-9)
            np.testing.assert_allclose(dxddot[i], f(0.0, sol.y[:, -1])[1], rtol=1e-8, atol=1e-6)
        x, v = dx, dxdot


def test_compiled_zoh_step_equals_the_numpy_matrix_form_and_its_energy_integrals():
    """zoh_step (numba) against the batched numpy expressions it replaces (Φ w, wᵀ G w, energy changes)."""
    from kiro_hydraulic.control.impedance import MM_TO_J, zoh_step

    rng = np.random.default_rng(7)
    imp = ForceImpedance([1e-3, 2e-3, 5e-4], [0.1, 0.2, 0.05], [0.2, 0.0, 1.0], K_PF, K_IF, 0.0, DT)
    for u in random_inputs(rng, 50):
        dx, dxdot = rng.normal(0.0, 100.0, 3), rng.normal(0.0, 500.0, 3)
        w0 = np.stack([dx, dxdot, u], axis=1)
        w1 = np.matmul(imp._phi, w0[:, :, None])[:, :, 0]
        vel_sq = (w0 * np.matmul(imp._gram, w0[:, :, None])[:, :, 0]).sum(axis=1)
        disp = w1[:, 0] - dx

        def ke(v):
            return 0.5 * float(imp.D_m @ (v * v)) * MM_TO_J

        def pe(x):
            return 0.5 * float(imp.K_m @ (x * x)) * MM_TO_J

        expected = (float(u @ disp) * MM_TO_J, float(imp.B_m @ vel_sq) * MM_TO_J, ke(w1[:, 1]) - ke(dxdot),
                    pe(w1[:, 0]) - pe(dx))
        dx1, dxdot1, dxddot1, disp1, energies = zoh_step(imp._phi, imp._gram, dx, dxdot, u, imp.D_m, imp.B_m,
                                                         imp.K_m)
        np.testing.assert_allclose(dx1, w1[:, 0], rtol=1e-13, atol=1e-10)
        np.testing.assert_allclose(dxdot1, w1[:, 1], rtol=1e-13, atol=1e-10)
        np.testing.assert_allclose(dxddot1, (u - imp.B_m * w1[:, 1] - imp.K_m * w1[:, 0]) / imp.D_m, rtol=1e-12,
                                   atol=1e-6)
        np.testing.assert_allclose(disp1, disp, rtol=1e-12, atol=1e-10)
        np.testing.assert_allclose(energies, expected, rtol=1e-11, atol=1e-12)


@pytest.mark.parametrize("kinetic", [True, False])
def test_compiled_tank_step_equals_modulate_integrate_absorb(kinetic):
    """EnergyTank.step (one compiled call) against modulate → ForceImpedance.integrate → absorb on a twin,
    through disarmed, armed, α = 0 (empty tank), γ switching, shaping φ and the β = 0 latch."""
    rng = np.random.default_rng(9)
    imps = [make_impedance(eta_f=0.3) for _ in range(2)]
    tanks = [EnergyTank(T_U, T_L, 5.0, kinetic=kinetic, armed=False) for _ in range(2)]
    for imp in imps:
        imp.reset([40.0, -3.0, 1.0], [10.0, 0.0, -5.0])
    seen = set()
    for k in range(600):
        u_imp = rng.normal(0.0, 30.0, 3) * (0.01 if k >= 250 else 1.0)  # from 250: the loaded spring unloads
        phi = rng.uniform(0.0, 1.0, 3) if k % 3 else 1.0
        if k in (100, 250):
            for tank in tanks:
                tank.arm(T_L if k == 100 else T_U - 0.05, k * DT)  # empty (α = 0 until refilled), then nearly full
            if k == 250:
                for imp in imps:
                    imp.reset([300.0, 0.0, 0.0], [0.0, 0.0, 0.0], imp.integral)
        fused = tanks[0].step(imps[0], u_imp, phi, k * DT)
        seen.add(fused[1])
        u_cl = tanks[1].modulate(imps[1].dxdot, u_imp, phi, k * DT)
        imps[1].integrate(u_cl[0])
        tanks[1].absorb(imps[1].last_step)
        assert fused[1] == u_cl[1]
        np.testing.assert_allclose(fused[0], u_cl[0], rtol=1e-13, atol=1e-12)
        for name in ("dx", "dxdot", "dxddot"):
            np.testing.assert_allclose(getattr(imps[0], name), getattr(imps[1], name), rtol=1e-12, atol=1e-9)
        for name in ("T", "lost", "supplied", "dissipated"):
            assert getattr(tanks[0], name) == pytest.approx(getattr(tanks[1], name), rel=1e-12, abs=1e-12)
        assert (tanks[0].detected, tanks[0].detection_time) == (tanks[1].detected, tanks[1].detection_time)
        for a, b in zip(vars(imps[0].last_step).values(), vars(imps[1].last_step).values(), strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
    assert tanks[0].detected  # the run reached the latch
    assert {sw.alpha for sw in seen} == {0, 1} and {sw.gamma for sw in seen} == {0, 1}


def test_steady_state_spring_balances_input():
    imp = make_impedance()
    imp.reset([300.0, 0.0, -40.0])
    u = np.array([10.0, -3.0, 0.0])
    for _ in range(int(6.0 / DT)):  # slow pole K/B = 2/s: e^{-12} left
        imp.integrate(u)
    np.testing.assert_allclose(K_M * imp.dx, u, atol=1e-3)
    np.testing.assert_allclose(imp.dxdot, 0.0, atol=1e-2)
    np.testing.assert_allclose(imp.dxddot, 0.0, atol=1e-2)


def test_tiny_mass_is_unconditionally_stable():
    """D_m = 1e-6 makes the fast pole 1e5/s (100x the sample rate): explicit Euler would blow up."""
    imp = ForceImpedance(1e-6, B_M, K_M, K_PF, K_IF, 0.0, DT)
    imp.reset([50.0, 0.0, 0.0])
    for _ in range(2000):
        imp.integrate([10.0, 0.0, 0.0])
    assert np.all(np.isfinite(imp.dx)) and abs(imp.dx[0] - 10.0 / K_M) < 2.0


def test_force_law_integral_timing_and_sign_term():
    imp = make_impedance(eta_f=0.5)
    F_d = np.array([100.0, 0.0, 0.0])
    F = np.array([60.0, 0.0, 1.0])  # e = (-40, 0, 1)
    us = [imp.force_law(F, F_d) for _ in range(3)]
    e = F - F_d
    for k, u in enumerate(us):  # integral of the held error up to t_k = k dt (excludes e_k)
        np.testing.assert_allclose(u, K_PF * e + K_IF * e * k * DT + 0.5 * np.sign(e), rtol=1e-14)
    assert us[0][1] == 0.0  # sign(0) = 0
    np.testing.assert_allclose(imp.integral, 3 * DT * e)


def test_reference_sign_convention():
    imp = make_impedance()
    imp.reset([50.0, 0.0, 0.0], [5.0, 0.0, 0.0])
    x_ref, xdot_ref, xddot_ref = imp.reference([2300.0, 0.0, 200.0], [0.0, 0.0, 20.0], [1.0, 0.0, 0.0])
    np.testing.assert_allclose(x_ref, [2250.0, 0.0, 200.0])
    np.testing.assert_allclose(xdot_ref, [-5.0, 0.0, 20.0])
    np.testing.assert_allclose(xddot_ref, [1.0, 0.0, 0.0])


def test_step_energy_closes_and_dissipation_matches_quadrature():
    """H(k+1) − H(k) = supplied − dissipated every step: ΔH comes from the propagated state, the
    dissipation from the Van Loan integral, the supply from u·ΔΔx — three independent computations."""
    rng = np.random.default_rng(2)
    imp = make_impedance()
    imp.reset([300.0, 10.0, -5.0], [-200.0, 0.0, 50.0])
    for u in random_inputs(rng, 300):
        H0, x0, v0 = imp.energy, imp.dx.copy(), imp.dxdot.copy()
        imp.integrate(u)
        st = imp.last_step
        assert st.dissipated >= 0.0
        assert abs((imp.energy - H0) - (st.supplied - st.dissipated)) <= 1e-12 * max(1.0, H0)
    # quadrature check of ∫B Δẋ² dt on the last step (dense solve_ivp output, fine Simpson grid)
    vsq = 0.0
    for i in range(3):
        sol = solve_ivp(lambda _t, y, i=i: [y[1], (u[i] - B_M * y[1] - K_M * y[0]) / D_M], (0.0, DT),
                        [x0[i], v0[i]], method="DOP853", rtol=1e-13, atol=1e-12, dense_output=True)
        ts = np.linspace(0.0, DT, 2001)
        v2 = sol.sol(ts)[1] ** 2
        vsq += B_M * (DT / 6000.0) * (v2[0] + v2[-1] + 4 * v2[1:-1:2].sum() + 2 * v2[2:-1:2].sum())
    np.testing.assert_allclose(st.dissipated, vsq * 1e-3, rtol=1e-8)


# ---------------------------------------------------------------- tank
def run_random(tank, imp, rng, n, phi=1.0):
    out = []
    for k, u in enumerate(random_inputs(rng, n)):
        u_cl, sw = tank.step(imp, u, phi, t=k * DT)
        out.append((u, u_cl, sw, tank.stored(imp), tank.lost))
    return out


def test_tank_plus_impedance_energy_is_invariant():
    """α = β = φ = 1: u_cl = u_imp and T + H is constant to round-off although γ toggles."""
    rng = np.random.default_rng(3)
    imp = make_impedance()
    imp.reset([200.0, -50.0, 10.0], [100.0, 0.0, -300.0])
    tank = EnergyTank(T_u=1e6, T_l=-1e6, T0=50.0)
    c0 = tank.stored(imp)
    gammas = set()
    for u, u_cl, sw, stored, _ in run_random(tank, imp, rng, 2000):
        assert sw.alpha == 1 and sw.beta == 1
        gammas.add(sw.gamma)
        np.testing.assert_array_equal(u_cl, u)
        assert abs(stored - c0) <= 1e-9 * abs(c0)
    assert gammas == {0, 1}
    assert abs(tank.energy - 50.0) > 1.0  # the tank did move


def test_ledger_closes_through_a_trip_and_after():
    """stored(t) − stored(0) + lost(t) = 0 every step, before and after β = 0 (lost > 0 after),
    also with a shaping φ ≠ 1 on the tank port."""
    alphas = set()
    for kinetic, phi in ((True, 1.0), (False, 1.0), (True, [0.3, 1.0, 0.7])):
        rng = np.random.default_rng(4)
        imp = make_impedance()
        imp.reset([100.0, 0.0, 0.0])
        tank = EnergyTank(T_u=3.0, T_l=0.1, T0=2.5, kinetic=kinetic)
        c0 = tank.stored(imp)
        rows = run_random(tank, imp, rng, 3000, phi=phi)
        for _, _, _, stored, lost in rows:
            assert abs(stored - c0 + lost) <= 1e-9 * abs(c0)
        assert tank.detected and tank.lost > 0.0
        alphas.update(r[2].alpha for r in rows)
    assert alphas == {0, 1}  # the α limit was exercised as well


def test_kinetic_false_keeps_tank_plus_spring_energy():
    rng = np.random.default_rng(5)
    imp = make_impedance()
    imp.reset([50.0, 0.0, 0.0])
    tank = EnergyTank(T_u=1e6, T_l=-1e6, T0=1.0, kinetic=False)
    c0 = tank.energy + imp.potential_energy
    for _ in run_random(tank, imp, rng, 500):
        assert abs(tank.energy + imp.potential_energy - c0) <= 1e-9 * abs(c0)


def test_switches_flip_exactly_at_their_thresholds():
    v, u = np.array([1.0, 0.0, 0.0]), np.array([-5.0, 0.0, 0.0])  # P_u < 0
    below_u, below_l = np.nextafter(T_U, -np.inf), np.nextafter(T_L, np.inf)
    cases = [(T_U, 0, 1), (below_u, 1, 1), (T_L, 1, 0), (below_l, 1, 1)]
    for T, beta, alpha in cases:
        tank = EnergyTank(T_U, T_L, T, latch=False)
        _, sw = tank.modulate(v, u)
        assert (sw.beta, sw.alpha) == (beta, alpha), T
    tank = EnergyTank(T_U, T_L, 10.0)
    assert tank.modulate(v, np.zeros(3))[1].gamma == 1  # P_u = 0 → γ = 1
    assert tank.modulate(v, [1e-300, 0.0, 0.0])[1].gamma == 0
    assert tank.modulate(v, [-1e-300, 0.0, 0.0])[1].gamma == 1
    # γ = 0 with α = 0: the injection is blocked; γ = 1: passed through
    empty = EnergyTank(T_U, T_L, T_L)
    np.testing.assert_array_equal(empty.modulate(v, -u)[0], 0.0)
    np.testing.assert_array_equal(empty.modulate(v, u)[0], u)


def test_latch_holds_beta_and_cuts_the_force_port():
    v, u = np.array([-3.0, 0.0, 0.0]), np.array([-50.0, 0.0, 0.0])  # P_u > 0
    for latch, beta_after in ((True, 0), (False, 1)):
        tank = EnergyTank(T_U, T_L, T_U, latch=latch)
        u_cl, sw = tank.modulate(v, u, t=7.63)
        assert sw.beta == 0 and tank.detected and tank.detection_time == 7.63
        np.testing.assert_array_equal(u_cl, 0.0)
        tank.T = 20.0  # energy fell back
        u_cl, sw = tank.modulate(v, u, phi=[1.0, 1.0, 1.0], t=7.7)
        assert sw.beta == beta_after and tank.detection_time == 7.63
        assert np.all(u_cl == 0.0) == (beta_after == 0)
    tank.reset(1.0)
    assert not tank.detected and tank.detection_time is None and tank.modulate(v, u)[1].beta == 1


def test_phi_scales_only_the_tank_port():
    v, u = np.array([-1.0, 0.0, 0.0]), np.array([-50.0, 20.0, 0.0])  # P_u > 0 → tank port
    tank = EnergyTank(T_U, T_L, 10.0)
    u_cl, _ = tank.modulate(v, u, phi=[0.25, 1.0, 1.0])
    np.testing.assert_allclose(u_cl, [-12.5, 20.0, 0.0])
    u_cl, _ = tank.modulate(-v, u, phi=[0.0, 0.0, 0.0])  # P_u < 0 → direct port, φ not applied
    np.testing.assert_allclose(u_cl, u)


def test_disarmed_tank_is_transparent_until_armed():
    v, u = np.array([-3.0, 0.0, 0.0]), np.array([-50.0, 0.0, 0.0])
    tank = EnergyTank(T_U, T_L, 40.0, armed=False)
    u_cl, sw = tank.modulate(v, u, phi=0.0, t=0.1)
    assert sw == TankSwitch(1, 1, 0) and not tank.detected
    np.testing.assert_array_equal(u_cl, u)
    tank.arm(40.0, t=3.0)
    assert tank.arm_time == 3.0 and tank.modulate(v, u, t=3.0)[1].beta == 0 and tank.detection_time == 3.0


def test_initial_tank_energy():
    T0 = initial_tank_energy(T_U, 0.05, [300.0, 0.0, 0.0], [0.0, 0.0, 0.0], D_M, K_M)
    assert T0 == pytest.approx(T_U + 0.05 - 9.0)
    T0 = initial_tank_energy(T_U, 0.05, [50.0, 0, 0], [100.0, 0, 0], D_M, K_M)
    assert T0 == pytest.approx(T_U + 0.05 - 0.25 - 0.005)
    with pytest.raises(ValueError, match="600.0 mm"):
        initial_tank_energy(T_U, 0.05, [600.0, 0.0, 0.0], [0.0, 0.0, 0.0], D_M, K_M)
    with pytest.raises(ValueError, match="immediate trip"):
        initial_tank_energy(T_U, 0.05, [10.0, 0.0, 0.0], [0.0, 0.0, 0.0], D_M, K_M)


def test_contact_arming_needs_an_unbroken_dwell():
    arm = ContactArming([100.0, 0.0, 0.0], dwell_s=0.5)
    assert not arm.update([100.0, 0, 0], 0.0)
    assert not arm.update([20.0, 0, 0], 0.3)  # break: restart
    assert not arm.update([90.0, 0, 0], 0.4)
    assert not arm.update([140.0, 0, 0], 0.85)
    assert arm.update([140.0, 0, 0], 0.9) and arm.arm_time == 0.9
    assert arm.update([0.0, 0, 0], 1.0)  # latched


# ---------------------------------------------------------------- 1-D end-to-end (docs/equations.md §8)
K_E = 2.0  # N/mm (2000 N/m)
X_D, X_START = 2300.0, 2000.0
F_D = np.array([100.0, 0.0, 0.0])
LAG, VMAX = 0.010, 500.0  # tool lag [s], speed limit [mm/s]
T_LOSS = 7.62


def wall(t, ripple):
    if not ripple:
        return 2200.0 if t < T_LOSS else 2530.0
    if t < 7.0:
        return 2200.0 + 20.0 * np.sin(2.0 * np.pi * t / 1.75)
    return 2200.0 if t < T_LOSS else 2535.0


def run_1d(mode, t_end=9.0, ripple=False, kinetic=False, arming=True, margin=0.05, fade=None):
    """mode 'conventional' (u_cl = u_imp) or 'tank'. Tool: first-order lag on x_ref with speed limit."""
    imp = make_impedance()
    imp.reset([X_D - X_START, 0.0, 0.0])
    tank = arm = None
    if mode == "tank":
        d_m = D_M if kinetic else 0.0
        T0 = initial_tank_energy(T_U, margin, imp.dx, imp.dxdot, d_m, K_M)
        tank = EnergyTank(T_U, T_L, T0, kinetic=kinetic, armed=not arming)
        arm = ContactArming(F_D, dwell_s=1.0) if arming else None
    x, log = X_START, []
    zero = np.zeros(3)
    for k in range(int(round(t_end / DT))):
        t = k * DT
        F = K_E * max(0.0, x - wall(t, ripple))
        F_ext = np.array([F, 0.0, 0.0])
        u_imp = imp.force_law(F_ext, F_D)
        x_d = np.array([X_D, 0.0, 0.0])
        phi, beta = 1.0, 1
        if tank is not None:
            if arm is not None and not tank.armed and arm.update(F_ext, t):
                tank.arm(initial_tank_energy(T_U, margin, imp.dx, imp.dxdot, D_M if kinetic else 0.0, K_M), t)
            beta = tank.beta  # β of this step, known before φ and u_cl are formed
            if fade is not None:
                x_d = fade.update(t, beta, x_d, zero, zero, [x, 0.0, 0.0])[0]
                phi = shaping_phi(x_d - [x, 0.0, 0.0], F_D, 0.01, 0.1)
            u_cl, sw = tank.step(imp, u_imp, phi, t)
        else:
            imp.integrate(u_imp)
            u_cl = u_imp
        log.append((t, x, F, u_cl[0], imp.energy, tank.energy if tank else 0.0))  # values at t
        x_ref = x_d[0] - imp.dx[0]
        x += np.clip((x_ref - x) * (1.0 - np.exp(-DT / LAG)), -VMAX * DT, VMAX * DT)
    return np.array(log), tank, arm


def recontact_time(log):
    after = (log[:, 0] > T_LOSS) & (log[:, 2] > 0.0)
    return log[np.argmax(after), 0] if after.any() else None


def test_conventional_impedance_runs_on_to_the_moved_wall():
    """280 mm to the moved wall at the 0.5 m/s limit take 0.56 s, the lag adds ~LAG: 8.18–8.20 s
    (measured 8.186 s; the paper reports ≈ 8.2 s)."""
    log, _, _ = run_1d("conventional")
    steady = log[(log[:, 0] > 6.0) & (log[:, 0] < T_LOSS)]
    np.testing.assert_allclose(steady[:, 2], 100.0, atol=0.5)  # F = F_d, 50 mm into the wall
    np.testing.assert_allclose(steady[:, 1], 2250.0, atol=0.3)
    assert 7.62 + 0.56 <= recontact_time(log) <= 7.62 + 0.56 + 0.03


@pytest.mark.parametrize("ripple", [False, True])
def test_armed_spring_tank_detects_the_loss_within_40ms(ripple):
    """Deployment setting (kinetic=False, armed at steady contact, margin 0.05 J): no trip before the
    loss, trip 20–30 ms after it (measured 23 ms), then no force command and no run-away."""
    log, tank, arm = run_1d("tank", ripple=ripple)
    assert arm.armed and arm.arm_time < 5.0
    assert tank.detected
    assert T_LOSS < tank.detection_time <= T_LOSS + 0.04
    after = log[log[:, 0] >= tank.detection_time]
    np.testing.assert_array_equal(after[:, 3], 0.0)  # u_cl = 0 after detection
    # without a fade the impedance relaxes to x_d = 2300 mm, far from the moved wall (2530/2535 mm)
    assert recontact_time(log) is None and after[:, 1].max() < X_D + 1.0


def test_fade_holds_the_tool_near_the_contact_point():
    """Same run with the fading set point (ε = 2 mm, 50 ms fade): x_contact is the position 10 ms
    before the trip (the tool was running away), the tool overshoots by what it travels at 0.5 m/s
    while the trip and the fade happen (measured peak 2271.4 mm; 2288 mm with a 0.2 s fade) and comes
    to rest at x_fade (the residual is Δx decaying with K_m/B_m = 2/s)."""
    fade = FadingSetpoint(F_D, eps_set_mm=2.0, fade_time_s=0.05, dt=DT)
    log, tank, _ = run_1d("tank", fade=fade, t_end=9.0)
    assert T_LOSS < tank.detection_time <= T_LOSS + 0.04 and fade.t_detect == tank.detection_time
    x_at = np.interp([tank.detection_time - 0.010, tank.detection_time], log[:, 0], log[:, 1])
    assert fade.x_contact[0] == pytest.approx(x_at[0], abs=1e-9) and x_at[1] > x_at[0]
    assert fade.x_fade[0] == pytest.approx(fade.x_contact[0] - 2.0)
    after = log[log[:, 0] > tank.detection_time]
    assert after[:, 1].max() < 2275.0
    assert np.abs(log[log[:, 0] > 8.5, 1] - fade.x_fade[0]).max() < 1.0


# -- the two failure modes of a detector started at t = 0 / counting the virtual mass's energy --
def test_failure_mode_false_trip_when_started_on_the_approach():
    """The brief's own set-up (kinetic=True, T0 = initial_tank_energy at the start, no arming): T + H is
    invariant, so β trips as soon as H ≤ margin — which happens in the contact-settling transient when
    Δx crosses 0 slowly (measured trip at 1.805 s). With kinetic=False it trips on the approach."""
    _, tank, _ = run_1d("tank", kinetic=True, arming=False)
    assert tank.detected and 1.0 < tank.detection_time < T_LOSS
    _, tank, _ = run_1d("tank", kinetic=False, arming=False)
    assert tank.detected and tank.detection_time < 0.3  # measured 0.121 s: Δx crosses 0


def test_failure_mode_missed_loss_when_kinetic_energy_is_counted():
    """kinetic=True, even armed in steady contact: after the loss the force loop accelerates the
    virtual mass to Δẋ ≈ −u/B ≈ −2000 mm/s, ½D_mΔẋ² ≈ 2 J ≫ H_ss = 0.25 J, so H rises, T falls and
    β never trips; the tool runs on to the wall like conventional impedance."""
    log, tank, _ = run_1d("tank", kinetic=True, arming=True)
    assert not tank.detected
    loss = (log[:, 0] > T_LOSS) & (log[:, 0] < T_LOSS + 0.1)
    assert log[loss, 4].max() > 1.5 and log[loss, 4].min() > 0.25 - 0.01  # H never drops below H_ss
    assert 8.15 < recontact_time(log) < 8.25
