"""Inner loop (eq. 11-27) against the plant: tracking, and the adaptive laws stay bounded."""

from __future__ import annotations

import numpy as np
import pytest

from kiro_hydraulic.config import load_config
from kiro_hydraulic.control.backstepping import CLEAK_MAX, DELTA_MAX, BacksteppingController
from kiro_hydraulic.control.soed import LevantDifferentiator
from kiro_hydraulic.model.plant import Plant


def track(overrides: dict, seconds: float = 3.0, amplitude: float = 0.05, hz: float = 0.5):
    """Joint sinusoids around q0 (no wall contact); returns errors, Δ̂ and Ĉ histories."""
    cfg = load_config("step_wall", overrides={"scenario.wall_x_mm": 4000.0, **overrides})
    plant = Plant(cfg)
    ctl = BacksteppingController(cfg, plant.arm, plant.hp)
    soed = LevantDifferentiator(6, np.asarray(cfg["estimator.lipschitz_rad_s3"]), plant.dt)
    m = plant.reset()
    soed.reset(m.q)
    q0, w = plant.q0.copy(), 2 * np.pi * hz
    err, dhat, chat = [], [], []
    for k in range(int(seconds / plant.dt)):
        t = k * plant.dt
        ref = (q0 + amplitude * np.sin(w * t), amplitude * w * np.cos(w * t) * np.ones(6),
               -amplitude * w * w * np.sin(w * t) * np.ones(6))
        _, v, _ = soed.step(m.q)
        u = ctl.step(m.q, v, m.p1, m.p2, m.wrench, *ref)
        m = plant.step(u)
        err.append(m.q - ref[0])
        dhat.append(ctl.delta_hat.copy())
        chat.append(ctl.cleak_hat.copy())
    return np.array(err), np.array(dhat), np.array(chat)


@pytest.fixture(scope="module")
def ideal():
    """Δ = 0 and no leakage: the plant is exactly the controller's model."""
    return track({"hydraulics.leakage_m3_per_s_pa": [0.0] * 6, "hydraulics.viscous_friction": [0.0] * 6})


@pytest.mark.slow
def test_adaptive_estimates_stay_bounded_without_uncertainty_or_leakage(ideal):
    _, dhat, chat = ideal
    assert np.all(np.isfinite(dhat)) and np.all(np.isfinite(chat))
    # bounded by the dynamics, not by the projection
    assert np.abs(dhat).max() < 0.05 * DELTA_MAX, np.abs(dhat).max(axis=0)
    assert chat.max() < 0.5 * CLEAK_MAX, chat.max(axis=0)
    # no drift: the last second's excursion is no larger than the first second's
    assert np.abs(dhat[-1000:]).max() <= np.abs(dhat[:1000]).max() + 1.0


@pytest.mark.slow
def test_inner_loop_tracks_joint_sinusoids_within_a_milliradian(ideal):
    err, _, _ = ideal
    rms = np.sqrt(np.mean(err[-1000:] ** 2, axis=0))
    assert np.all(rms < 1e-3), rms


def test_lumped_uncertainty_estimate_compensates_unmodelled_friction():
    """With seal friction (part of Δ) Δ̂ grows to oppose it and tracking stays within a milliradian."""
    err, dhat, _ = track({})
    rms = np.sqrt(np.mean(err[-1000:] ** 2, axis=0))
    assert np.all(rms < 1e-3), rms
    assert np.abs(dhat[-1]).max() > 1.0  # it did adapt


def test_every_inner_law_of_the_schema_has_a_class_with_the_interface():
    """controller.inner names a class of control.inner.LAWS; the engine steps the one configured."""
    from kiro_hydraulic.config import INNER_LAWS
    from kiro_hydraulic.control.inner import LAWS, inner_law
    from kiro_hydraulic.sim.engine import Engine

    assert set(LAWS) == set(INNER_LAWS)
    for name in INNER_LAWS:
        cfg = load_config("step_wall", overrides={"controller.inner": name, "scenario.duration_s": 0.01})
        plant = Plant(cfg)
        law = inner_law(cfg, plant.arm, plant.hp)
        assert isinstance(law, LAWS[name]) and callable(law.reset) and callable(law.step)
        m = plant.reset()
        u = law.step(m.q, np.zeros(6), m.p1, m.p2, m.wrench, plant.q0, np.zeros(6), np.zeros(6))
        assert u.shape == (6,) and np.isfinite(u).all()
        assert isinstance(Engine(cfg).inner, LAWS[name])
