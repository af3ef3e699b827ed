"""The physical contact metrics, on synthetic F/T and position traces whose answers are known by construction."""

from __future__ import annotations

import numpy as np
import pytest

from kiro_hydraulic.sim.contact_metrics import contact_metrics, steady_contact_time

DT = 1e-3
F_D = np.array([100.0, 0.0, 0.0])


def trace(force_x, x_mm=None, duration=10.0):
    """t [s], F (n, 3) with F_x = force_x(t), x (n, 3) [mm] = x_mm(t) along x (0 if None)."""
    t = np.round(np.arange(0.0, duration + DT / 2, DT), 9)
    F = np.zeros((len(t), 3))
    F[:, 0] = force_x(t)
    x = np.zeros((len(t), 3))
    if x_mm is not None:
        x[:, 0] = x_mm(t)
    return t, F, x


def step_loss(t, t_touch=1.0, t_loss=7.62, level=100.0):
    """No force before the touch, ``level`` N in contact, 0 from ``t_loss``."""
    return np.where((t >= t_touch) & (t < t_loss), level, 0.0)


def test_loss_time_is_where_force_drops_below_5_percent_and_stays_20_ms():
    t, F, x = trace(step_loss)
    m = contact_metrics(t, F, x, F_D, arm_time_s=2.0)
    assert m["first_contact_time_s"] == pytest.approx(1.0)
    assert m["contact_lost_time_s"] == pytest.approx(7.62)
    assert m["contact_lost_duration_ms"] == pytest.approx(1e3 * (10.0 - 7.62))


def test_a_dip_shorter_than_20_ms_is_not_a_loss_but_a_19_ms_plus_one_sample_dip_is():
    def dips(t):
        f = step_loss(t, t_loss=100.0)
        f[(t >= 4.0) & (t < 4.019)] = 2.0  # 19 samples: last − first = 18 ms
        f[(t >= 6.0) & (t < 6.021)] = 4.9  # 21 samples: last − first = 20 ms, below 5 N
        return f

    t, F, x = trace(dips)
    m = contact_metrics(t, F, x, F_D, arm_time_s=2.0)
    assert m["contact_lost_time_s"] == pytest.approx(6.0)
    assert m["contact_lost_duration_ms"] == pytest.approx(20.0)
    assert m["recontact_time_s"] == pytest.approx(6.021)


def test_no_loss_before_arming_counts_and_a_held_contact_gives_nulls():
    def early_gap(t):  # bounces off at first touch (loss of 200 ms before arming), then held to the end
        f = step_loss(t, t_loss=100.0)
        f[(t >= 1.2) & (t < 1.4)] = 0.0
        return f

    t, F, x = trace(early_gap)
    m = contact_metrics(t, F, x, F_D, arm_time_s=2.4)
    for key in ("contact_lost_time_s", "detection_lag_ms", "forward_travel_after_loss_mm", "recontact_time_s"):
        assert m[key] is None, key
    assert m["false_detection"] is False
    assert m["min_contact_force_frac"] == pytest.approx(1.0)


def test_detection_lag_is_detection_minus_the_physical_loss_in_ms():
    t, F, x = trace(step_loss)
    m = contact_metrics(t, F, x, F_D, detection_time_s=7.633, arm_time_s=2.0)
    assert m["detection_lag_ms"] == pytest.approx(13.0)
    assert m["false_detection"] is False


def test_forward_travel_is_the_largest_advance_along_F_d_after_the_loss():
    # the tool sits at 2200 mm, then after the loss runs 40 mm forward over 0.2 s and comes back to 2210 mm
    def x_mm(t):
        s = np.clip((t - 7.62) / 0.2, 0.0, None)
        return 2200.0 + np.where(s <= 1.0, 40.0 * s, 40.0 - 30.0 * np.clip(s - 1.0, 0.0, 1.0))

    t, F, x = trace(step_loss, x_mm)
    m = contact_metrics(t, F, x, F_D, detection_time_s=7.7, arm_time_s=2.0)
    assert m["forward_travel_after_loss_mm"] == pytest.approx(40.0)


def test_forward_travel_is_measured_along_F_d_for_a_force_along_minus_y():
    F_d = np.array([0.0, -60.0, 0.0])
    t = np.round(np.arange(0.0, 10.0, DT), 9)
    F = np.zeros((len(t), 3))
    F[:, 1] = np.where((t >= 1.0) & (t < 5.0), -60.0, 0.0)
    x = np.zeros((len(t), 3))
    x[:, 1] = np.where(t >= 5.0, -1000.0 - 12.0 * np.clip(t - 5.0, 0.0, 1.0), -1000.0)  # 12 mm along −y
    x[:, 0] = np.where(t >= 5.0, 50.0, 0.0)  # motion across F_d does not count
    m = contact_metrics(t, F, x, F_d, arm_time_s=2.0)
    assert m["contact_lost_time_s"] == pytest.approx(5.0)
    assert m["forward_travel_after_loss_mm"] == pytest.approx(12.0)


def test_a_tool_that_retracts_after_the_loss_travels_zero():
    t, F, x = trace(step_loss, lambda t: 2200.0 - 5.0 * np.clip(t - 7.62, 0.0, None))
    m = contact_metrics(t, F, x, F_D, detection_time_s=7.63, arm_time_s=2.0)
    assert m["forward_travel_after_loss_mm"] == 0.0


@pytest.mark.parametrize("level, expected", [(40.0, True), (20.0, True), (19.0, False), (0.0, False)])
def test_false_detection_means_beta_switched_while_20_percent_of_F_d_was_held(level, expected):
    def f(t):
        out = step_loss(t, t_loss=100.0)
        out[t >= 7.0] = level  # the wall steps away at 7 s; the force settles at `level`
        return out

    t, F, x = trace(f)
    m = contact_metrics(t, F, x, F_D, detection_time_s=7.5, arm_time_s=2.0)
    assert m["false_detection"] is expected
    assert m["force_at_detection_frac"] == pytest.approx(level / 100.0)


def test_recontact_is_reported_only_after_a_real_loss():
    # conventional-like: loss at 7.62 s, the tool meets the moved wall again at 8.40 s
    t, F, x = trace(lambda t: step_loss(t) + np.where(t >= 8.40, 60.0, 0.0))
    m = contact_metrics(t, F, x, F_D, arm_time_s=None, arm_band=(0.5, 1.5), arm_dwell_s=1.0)
    assert m["steady_contact_time_s"] == pytest.approx(2.0)
    assert m["contact_lost_time_s"] == pytest.approx(7.62)
    assert m["recontact_time_s"] == pytest.approx(8.40)
    # the force dips to 40 % and recovers: never lost, so no re-contact either
    t, F, x = trace(lambda t: np.where((t >= 7.62) & (t < 7.8), 40.0, step_loss(t, t_loss=100.0)))
    assert contact_metrics(t, F, x, F_D, arm_time_s=2.0)["recontact_time_s"] is None


def test_first_contact_peak_is_the_largest_force_in_the_2_s_after_first_touch():
    def overshoot(t):  # 267 N at 1.1 s, a second 150 N bounce at 1.5 s, a later 300 N impact at 4 s
        f = step_loss(t, t_loss=100.0)
        f += 167.0 * np.exp(-(((t - 1.1) / 0.02) ** 2)) + 50.0 * np.exp(-(((t - 1.5) / 0.02) ** 2))
        f += 200.0 * np.exp(-(((t - 4.0) / 0.02) ** 2))
        return f

    t, F, x = trace(overshoot)
    m = contact_metrics(t, F, x, F_D, arm_time_s=2.0, event_time_s=7.62)
    assert m["first_contact_peak_force_N"] == pytest.approx(267.0, abs=0.1)
    # a wall event earlier than 2 s after the touch ends the window there
    m = contact_metrics(t, F, x, F_D, arm_time_s=2.0, event_time_s=1.05)
    assert m["first_contact_peak_force_N"] == pytest.approx(100.0 + 167.0 * np.exp(-(2.5**2)), abs=0.1)


def test_steady_contact_time_follows_the_arming_rule_band_and_dwell():
    def f(t):  # in band from 1 s, out of band (160 N) at 1.5 s, in band again from 1.6 s
        out = step_loss(t, t_loss=100.0)
        out[(t >= 1.5) & (t < 1.6)] = 160.0
        return out

    t, F, _ = trace(f)
    assert steady_contact_time(t, F, F_D, (0.5, 1.5), 1.0) == pytest.approx(2.6)
    assert steady_contact_time(t, F, F_D, (0.5, 1.7), 1.0) == pytest.approx(2.0)
    assert steady_contact_time(t, F, F_D, (0.5, 1.5), 20.0) is None


def test_min_contact_force_fraction_averages_noise_over_20_ms():
    rng = np.random.default_rng(0)

    def f(t):
        out = step_loss(t, t_loss=100.0) + rng.normal(0.0, 0.5, len(t))
        out[(t >= 7.0) & (t < 8.0)] = 12.0 + rng.normal(0.0, 0.5, int(np.sum((t >= 7.0) & (t < 8.0))))
        return out

    t, F, x = trace(f)
    m = contact_metrics(t, F, x, F_D, arm_time_s=2.0)
    assert m["min_contact_force_frac"] == pytest.approx(0.12, abs=0.005)  # 20-sample mean: σ 0.11 N
    assert m["contact_lost_time_s"] is None


def test_zero_desired_force_gives_no_contact_metrics():
    t, F, x = trace(step_loss)
    m = contact_metrics(t, F, x, np.zeros(3), detection_time_s=7.63, arm_time_s=2.0)
    assert m["contact_lost_time_s"] is None and m["first_contact_peak_force_N"] is None
