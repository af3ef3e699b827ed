"""The contact-loss detector of decision 0008 and the guarded approach, in geometries other than the paper's.

Engine runs (in-process, the same code as the node graph) with the loss moved to 4.0 s so that each run
lasts 4.3 s; every threshold of the detector comes from the run itself (the measured wall at arming), so
these walls, forces and loss shapes use no other parameter than the paper's case 1. Plus unit checks of the
anchor and of the wall measurement against hand-computed values.
"""

from __future__ import annotations

import numpy as np
import pytest

from kiro_hydraulic.config import load_config
from kiro_hydraulic.control.tank import ContactArming, ContactLossDetector, contact_anchor
from kiro_hydraulic.sim.engine import Engine

LOSS = 4.0


def run(**overrides):
    ov = {"scenario.loss_time_s": LOSS, "scenario.duration_s": LOSS + 0.3}
    ov.update(overrides)
    cfg = load_config("step_wall", overrides=ov)
    tr, _ = Engine(cfg).run()
    F_d = cfg["task.force_desired_n"][0]
    beta = tr.switches[:, 1]
    det = np.flatnonzero(beta < 0.5)
    armed = np.flatnonzero(tr.tank_flags[:, 1] > 0.5)
    return dict(t=tr.t, F=tr.wrench[:, 0], x=tr.x[:, 0] * 1e3, F_d=F_d,
                t_det=tr.t[det[0]] if len(det) else None, t_arm=tr.t[armed[0]] if len(armed) else None)


@pytest.fixture(scope="module")
def step_away_30mm():
    """The wall steps 30 mm away at the loss time: the tool follows it, F stays >= 40 % of F_d."""
    return run(**{"scenario.wall_x_after_mm": 2230.0})


def test_first_contact_peaks_below_130_percent_of_F_d_and_never_bounces(step_away_30mm):
    r = step_away_30mm
    before = r["t"] < LOSS
    touch = np.flatnonzero(r["F"] > 0.0)[0]
    assert r["F"][before].max() <= 1.3 * r["F_d"]
    assert (r["F"][touch:][r["t"][touch:] < LOSS] > 0.0).all()  # no loss of contact after the first touch
    assert r["t_arm"] is not None and r["t_arm"] - r["t"][touch] <= 2.0


def test_no_detection_when_the_wall_steps_30mm_away_and_contact_holds(step_away_30mm):
    r = step_away_30mm
    after = r["t"] >= LOSS
    assert r["F"][after].min() >= 0.2 * r["F_d"]  # contact held, as the geometry says (50 mm deep, 30 mm step)
    assert r["t_det"] is None


def lost_at(r):
    """First time after arming the force stays below 5 % of F_d for 20 ms (the issue's physical loss)."""
    low = (r["F"] < 0.05 * r["F_d"]) & (r["t"] >= r["t_arm"])
    run_ = 0
    for k in np.flatnonzero(low | (r["t"] >= r["t_arm"])):
        run_ = run_ + 1 if low[k] else 0
        if run_ >= 20:
            return r["t"][k - 19]
    return None


@pytest.mark.parametrize("overrides", [
    {"scenario.wall_x_mm": 2350.0, "scenario.wall_x_after_mm": 2500.0},  # wall beyond x_d = 2300 mm
    {"task.force_desired_n": [200.0, 0.0, 0.0], "scenario.wall_x_mm": 2240.0},  # crashed at arming before
], ids=["wall_beyond_x_d", "F_d_200_wall_2240"])
def test_loss_is_detected_within_15ms_and_the_tool_stops_within_15mm(overrides):
    r = run(**overrides)
    assert r["t_arm"] is not None and r["F"][r["t"] < LOSS].max() <= 1.3 * r["F_d"]
    t_lost = lost_at(r)
    assert t_lost == pytest.approx(LOSS, abs=2e-3)
    assert r["t_det"] is not None and 0.0 < r["t_det"] - t_lost <= 0.015
    k = np.searchsorted(r["t"], t_lost)
    assert (r["x"][k:] - r["x"][k]).max() <= 15.0


def test_loss_at_the_workspace_box_is_detected_within_15ms():
    """The reach limit: the wall recedes 130 mm over 1 s, the box holds x_ref at 2280 mm, the tool stops
    there and the receding wall leaves it. The box refuses the advance the impedance commands; the
    detector counts it, so the trip comes within 15 ms of the physical loss, not ≈ 50 ms after it."""
    box = [2280.0, 300.0, 700.0]
    r = run(**{"scenario.wall_x_after_mm": 2330.0, "scenario.wall_ramp_s": 1.0,
               "impedance.workspace_max_mm": box, "scenario.duration_s": LOSS + 1.3})
    t_lost = lost_at(r)
    assert t_lost is not None and LOSS < t_lost < LOSS + 1.0  # lost while the wall still recedes
    assert r["t_det"] is not None and r["t_det"] - t_lost <= 0.015
    k = np.flatnonzero(r["t"] >= r["t_det"])[0]
    assert r["F"][k] < 0.2 * r["F_d"]  # not while the contact was held


def test_held_advance_is_booked_as_spring_energy_keeping_the_tank_invariant():
    """x_ref held on the box with no contact force: u_cl = −150 N, Δx = −200 mm, K_m = 0.2, B_m = 0.1:
    the impedance commands ẋ_ref = (150 − 40)/0.1 = 1100 mm/s, i.e. 1.1 mm per 1 ms period; the tank gains
    ½K_m(a² − (a − 1.1)²) with a = Δx − c and T + ½K_m(Δx − c)² is unchanged."""
    det = ContactLossDetector([100.0, 0.0, 0.0], 32.0, 0.1)
    dx = np.array([-200.0, 0.0, 0.0])
    K_m = np.full(3, 0.2)
    det.tank.arm(31.0)
    det.tank.anchor(contact_anchor(dx, det.F_d, [95.0, 0.0, 0.0], K_m, 5.0, 32.0, 0.1), K_m)  # a = ℓ = 475 mm

    def stored():
        return det.tank.T + 0.5 * float(K_m @ (dx - det.tank.offset) ** 2) * 1e-3

    before, T0 = stored(), det.tank.T
    det.count_held_advance([True, False, False], [-150.0, 0.0, 0.0], dx, np.zeros(3), K_m, np.full(3, 0.1), 1e-3)
    assert det.tank.T - T0 == pytest.approx(0.5 * 0.2 * (475.0**2 - 473.9**2) * 1e-3)
    assert stored() == pytest.approx(before)
    det.confirmed = True  # the F/T sensor confirms the contact: nothing is counted
    T1 = det.tank.T
    det.count_held_advance([True, False, False], [-150.0, 0.0, 0.0], dx, np.zeros(3), K_m, np.full(3, 0.1), 1e-3)
    assert det.tank.T == T1


def test_anchor_preloads_the_spring_with_the_contact_force():
    """ℓ = F/K_m along sign(F_d): an advance δ releases ½K_m(ℓ² − (ℓ − δ)²) = Fδ − ½K_mδ² [N·mm]."""
    a = contact_anchor([-100.0, 3.0, 0.0], [100.0, 0.0, 0.0], [95.0, 0.0, 0.0], 0.2, 5.0, 32.0, 0.1)
    assert a.preload_mm == pytest.approx(475.0) and not a.fallback
    np.testing.assert_allclose(a.offset, [-100.0 - 475.0, 3.0, 0.0])
    assert a.trip_energy == pytest.approx((95.0 * 5.0 - 0.5 * 0.2 * 25.0) * 1e-3)
    assert a.T0 == pytest.approx(32.0 - a.trip_energy)
    down = contact_anchor([0.0, 0.0, 0.0], [-50.0, 0.0, 0.0], [50.0, 0.0, 0.0], 0.2, 2.0, 32.0, 0.1)
    assert down.offset[0] == pytest.approx(250.0)  # F_d along −x: the spring is preloaded towards −x


def test_anchor_falls_back_instead_of_raising_when_the_budget_exceeds_the_tank():
    """1000 N held 500 mm deep on a soft wall: F δ ≈ 50 J > the tank's 32 J range. The preload is cut to
    ℓ = 2δ, T0 stays inside (T_l, T_u); a budget that still does not fit is capped at half the range."""
    a = contact_anchor([0.0, 0.0, 0.0], [1000.0, 0.0, 0.0], [1000.0, 0.0, 0.0], 0.2, 50.0, 32.0, 0.1)
    assert a.fallback and 0.1 < a.T0 < 32.0 and a.preload_mm == pytest.approx(100.0)
    assert a.trip_energy == pytest.approx(0.5 * 0.2 * (100.0**2 - 50.0**2) * 1e-3)
    stiff = contact_anchor([0.0, 0.0, 0.0], [100.0, 0.0, 0.0], [100.0, 0.0, 0.0], 1e3, 5.0, 32.0, 0.1)
    assert stiff.fallback and stiff.trip_energy == pytest.approx(0.5 * (32.0 - 0.1))


def test_arming_measures_the_wall_stiffness_and_the_trip_advance():
    """A 2 N/mm wall touched at 2200 mm: the force reaches 10 N at 2205 mm; armed at 2250 mm, 100 N:
    K̂_e = (100 − 10) / 45 = 2 N/mm, trip advance = 0.1 · 100 / 2 = 5 mm."""
    arm = ContactArming([100.0, 0.0, 0.0], dwell_s=0.5, contact_fraction=0.1)
    for k, x in enumerate(np.linspace(2195.0, 2250.0, 56)):
        arm.update([2.0 * max(0.0, x - 2200.0), 0.0, 0.0], k * 1e-3, [x, 0.0, 0.0])
    t = 0.056
    while not arm.update([100.0, 0.0, 0.0], t, [2250.0, 0.0, 0.0]):
        t += 1e-3
    assert arm.stiffness == pytest.approx(2.0)
    assert arm.trip_advance_mm == pytest.approx(5.0)


@pytest.mark.parametrize("overrides, name", [
    ({"tank.contact_fraction": 0.5}, "tank.contact_fraction"),  # = arm_band[0]: steady contact unconfirmed
    ({"tank.arm_band": [1.2, 0.8]}, "tank.arm_band"),
])
def test_inconsistent_detector_thresholds_are_refused_naming_the_parameter(overrides, name):
    from kiro_hydraulic.config import ConfigError

    with pytest.raises(ConfigError, match=rf"parameter '{name}'"):
        load_config("step_wall", overrides=overrides)
