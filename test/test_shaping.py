"""Tests of the shaping function φ and the fading set point (kiro_hydraulic/control/shaping.py)."""

import numpy as np
import pytest

from kiro_hydraulic.control.shaping import FadingSetpoint, shaping_phi

DX_S, D_MAX = 0.01, 0.1  # Table 3, mm


def phi_x(dp, F=100.0):
    return shaping_phi([dp, 0.0, 0.0], [F, 0.0, 0.0], DX_S, D_MAX)[0]


def test_phi_regions_and_boundaries():
    # ζ = Δp − Δx_s for F_d > 0
    assert phi_x(DX_S) == 1.0  # ζ = 0: F_d ζ = 0 ≥ 0
    assert phi_x(5.0) == 1.0  # tool well behind the set point
    assert phi_x(DX_S - D_MAX / 2) == pytest.approx(0.5)  # cos(π/2)
    assert phi_x(DX_S - D_MAX) == 0.0  # |ζ| = d_max: "otherwise"
    assert phi_x(DX_S - 3 * D_MAX) == 0.0
    assert 0.0 < phi_x(DX_S - D_MAX + 1e-6) < 1e-9  # blend → 0 at |ζ| → d_max (≈ 2.5e-10)
    assert 1.0 - 1e-9 < phi_x(DX_S - 1e-6) < 1.0  # blend → 1 at ζ → 0⁻


def test_phi_negative_force_mirrors_and_zero_force_axes_open():
    # F_d < 0: ζ = −(Δp − Δx_s); the port closes when the tool passes the set point in −x
    for dp in np.linspace(-0.3, 0.3, 61):
        assert phi_x(dp, F=-100.0) == pytest.approx(phi_x(dp, F=100.0))  # F_d ζ = |F_d|(Δp − Δx_s)
    phi = shaping_phi([-5.0, -5.0, -5.0], [100.0, 0.0, 0.0], DX_S, D_MAX)
    np.testing.assert_array_equal(phi, [0.0, 1.0, 1.0])


def test_phi_is_continuous_and_monotone_in_delta_p():
    dp = np.linspace(DX_S - 1.5 * D_MAX, DX_S + 0.5 * D_MAX, 20001)
    phi = np.array([phi_x(d) for d in dp])
    step = dp[1] - dp[0]
    assert np.all(np.diff(phi) >= -1e-15)  # non-decreasing as the tool falls back behind x_c
    assert np.abs(np.diff(phi)).max() <= np.pi / (2 * D_MAX) * step * 1.001  # max slope of the blend
    with pytest.raises(ValueError):
        shaping_phi([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], DX_S, 0.0)


# ---------------------------------------------------------------- fading set point
DT = 1e-3
F_D = np.array([100.0, 0.0, 0.0])


def desired(t):
    """x: wavy along the force axis, y: fixed, z: 20 mm/s ramp (docs/equations.md §6)."""
    x = np.array([2300.0 + 5.0 * np.sin(3.0 * t), 0.0, 200.0 + 20.0 * t])
    xd = np.array([15.0 * np.cos(3.0 * t), 0.0, 20.0])
    xdd = np.array([-45.0 * np.sin(3.0 * t), 0.0, 0.0])
    return x, xd, xdd


def run_fade(meas, t_det=1.0, t_end=1.6, fade_time=0.2):
    fs = FadingSetpoint(F_D, eps_set_mm=2.0, fade_time_s=fade_time, dt=DT, delay_s=0.010)
    rows = []
    for k in range(int(round(t_end / DT))):
        t = k * DT
        beta = 0 if t >= t_det - 1e-12 else 1
        rows.append((t, *fs.update(t, beta, *desired(t), meas(t))))
    t = np.array([r[0] for r in rows])
    return fs, t, *(np.array([r[i] for r in rows]) for i in (1, 2, 3))


def test_passthrough_before_detection():
    fs, t, x, xd, xdd = run_fade(lambda t: np.array([2250.0, 0.0, 0.0]), t_det=5.0, t_end=0.5)
    ref = np.array([desired(tk)[0] for tk in t])
    np.testing.assert_array_equal(x, ref)
    assert not fs.detected


def test_fade_is_smooth_and_ends_exactly_at_x_fade():
    at_rest = lambda t: np.array([2250.0, 1.0, 2.0])  # noqa: E731  (in contact, not moving)
    fs, t, x, xd, xdd = run_fade(at_rest)
    x_det = desired(1.0)[0]
    np.testing.assert_array_equal(fs.x_contact[0], 2250.0)  # not running away: current position
    np.testing.assert_array_equal(fs.x_fade, [2248.0, x_det[1], x_det[2]])  # non-force axes frozen
    end = t > 1.0 + 0.2 + DT / 2
    np.testing.assert_array_equal(x[end], np.broadcast_to(fs.x_fade, x[end].shape))
    np.testing.assert_array_equal(xd[end], 0.0)
    np.testing.assert_array_equal(xdd[end], 0.0)
    # C¹: the returned ẋ_c, ẍ_c are the derivatives of the returned path (central differences:
    # error ≤ τ²/6·max|x⃛| ≈ 0.07 mm/s; ≈ τ/8·(jerk step) ≈ 50–100 mm/s² where the quintic's jerk
    # steps at the fade ends, against max|ẍ_c| ≈ 7.4e3 mm/s²) ...
    np.testing.assert_allclose(np.gradient(x, DT, axis=0)[2:-2], xd[2:-2], atol=0.1)
    acc_max = np.abs(xdd).max()
    np.testing.assert_allclose(np.gradient(xd, DT, axis=0)[2:-2], xdd[2:-2], atol=0.02 * acc_max)
    # ... and ẋ_c never changes by more than the returned ẍ_c allows: no jump at t_det or at the end
    # (a position-only blend from the frozen x_d would drop ż_c from 20 mm/s to 0 at t_det)
    assert np.abs(np.diff(xd, axis=0)).max() <= 1.01 * DT * acc_max


def test_running_away_latches_the_delayed_position():
    # tool moving at +0.5 m/s along the force direction: x_contact is the sample 10 ms earlier
    runaway = lambda t: np.array([2250.0 + 500.0 * max(0.0, t - 0.9), 0.0, 0.0])  # noqa: E731
    fs, *_ = run_fade(runaway)
    assert fs.x_contact[0] == pytest.approx(2250.0 + 500.0 * (1.0 - 0.010 - 0.9))
    assert fs.x_fade[0] == pytest.approx(fs.x_contact[0] - 2.0)
    # moving back (against F_d): the current position is kept
    backing = lambda t: np.array([2250.0 - 500.0 * max(0.0, t - 0.9), 0.0, 0.0])  # noqa: E731
    fs, *_ = run_fade(backing)
    assert fs.x_contact[0] == pytest.approx(2250.0 - 500.0 * (1.0 - 0.9))
