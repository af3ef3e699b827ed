"""The wall's events beyond the paper's step: recession ramps, steps of any size either way, stiffness.

Checked against the closed-form wall position x_env(t) and the spring force K_e (x − x_env(t)).
"""

from __future__ import annotations

import numpy as np
import pytest

from kiro_hydraulic.config import ConfigError, load_config
from kiro_hydraulic.model import environment as env_mod
from kiro_hydraulic.model.plant import Plant

T_EVENT = 5.0


def env_of(scenario="step_wall", **params):
    return env_mod.environment_vector(load_config(scenario, overrides={
        "scenario.loss_time_s": T_EVENT, **{f"scenario.{k}": v for k, v in params.items()}}))


def analytic_mm(t, wall, after, ramp):
    if t < T_EVENT:
        return wall
    if ramp == 0.0 or t >= T_EVENT + ramp:
        return after
    return wall + (after - wall) * (t - T_EVENT) / ramp


@pytest.mark.parametrize("ramp", [0.2, 0.5, 1.0, 3.0])
@pytest.mark.parametrize("after", [2245.0, 2150.0])  # recedes 45 mm, or advances 50 mm towards the tool
def test_wall_ramps_linearly_from_the_event_to_its_new_position(ramp, after):
    env = env_of(wall_x_mm=2200.0, wall_x_after_mm=after, wall_ramp_s=ramp)
    for t in np.r_[0.0, 4.999, np.linspace(T_EVENT, T_EVENT + ramp, 7), T_EVENT + ramp + 1e-3, 11.0]:
        assert env_mod.wall_position(t, env) * 1e3 == pytest.approx(analytic_mm(t, 2200.0, after, ramp),
                                                                   abs=1e-9), t
    # halfway through the ramp, exactly half the distance
    assert env_mod.wall_position(T_EVENT + ramp / 2, env) * 1e3 == pytest.approx((2200.0 + after) / 2, abs=1e-9)


@pytest.mark.parametrize("step_mm", [5.0, 20.0, 30.0, 45.0, 60.0, 100.0, 330.0, -15.0, -50.0])
def test_wall_steps_by_any_distance_at_the_event_tick(step_mm):
    env = env_of(wall_x_mm=2200.0, wall_x_after_mm=2200.0 + step_mm, wall_ramp_s=0.0)
    plant = Plant(load_config("step_wall", overrides={"scenario.loss_time_s": T_EVENT,
                                                      "scenario.wall_x_after_mm": 2200.0 + step_mm}))
    plant.k = 4999
    assert plant.measure().wall_x * 1e3 == pytest.approx(2200.0, abs=1e-9)
    plant.k = 5000
    assert plant.measure().wall_x * 1e3 == pytest.approx(2200.0 + step_mm, abs=1e-9)
    assert env_mod.wall_position(T_EVENT, env) * 1e3 == pytest.approx(2200.0 + step_mm, abs=1e-9)


def test_ripple_stops_at_an_event_that_comes_before_the_ripple_ends():
    env = env_of("rippled_wall", wall_x_mm=2200.0, wall_x_after_mm=2300.0, wall_ramp_s=1.0, ripple_end_s=7.0)
    A, T = 20.0, 1.75
    assert env_mod.wall_position(4.0, env) * 1e3 == pytest.approx(2200.0 + A * np.sin(2 * np.pi * 4.0 / T), abs=1e-9)
    for t in (5.25, 5.5, 6.9):  # inside the ramp and before ripple_end: no ripple on top
        assert env_mod.wall_position(t, env) * 1e3 == pytest.approx(analytic_mm(t, 2200.0, 2300.0, 1.0), abs=1e-9)


@pytest.mark.parametrize("k_n_per_mm", [1.0, 2.0, 4.0])
def test_contact_force_is_the_wall_spring_during_a_ramp(k_n_per_mm):
    env = env_mod.environment_vector(load_config("step_wall", overrides={
        "scenario.loss_time_s": T_EVENT, "scenario.wall_x_after_mm": 2260.0, "scenario.wall_ramp_s": 0.5,
        "environment.wall_stiffness_n_per_m": k_n_per_mm * 1e3}))
    p = np.array([2.240, 0.0, 0.2])  # a tool held at 2240 mm
    for t, depth_mm in ((4.0, 40.0), (T_EVENT + 0.25, 10.0), (T_EVENT + 0.4, 0.0),  # wall at 2248 mm: off
                        (6.0, 0.0)):
        f = env_mod.contact_force(p, np.zeros(3), t, env)
        assert f[0] == pytest.approx(k_n_per_mm * depth_mm, abs=1e-9), t
        assert f[1] == 0.0 and f[2] == 0.0


def test_ramp_time_outside_its_range_is_refused_with_its_name():
    with pytest.raises(ConfigError, match="scenario.wall_ramp_s"):
        load_config("step_wall", overrides={"scenario.wall_ramp_s": -0.1})
