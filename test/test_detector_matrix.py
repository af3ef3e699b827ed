"""The detector matrix: its file, the acceptance rules, and a few real runs of it on the in-process engine.

The whole matrix is bench/bench_detector_matrix.py (docs/results.md, "Where the detector holds"); here a subset
of four runs (about a minute on 2 cores) checks that the runner, the physical metrics and the
classification agree with what the physics of each case gives independently.
"""

from __future__ import annotations

import numpy as np
import pytest

from kiro_hydraulic.config import ConfigError, load_config
from kiro_hydraulic.sim import acceptance
from kiro_hydraulic.sim.engine import Engine
from kiro_hydraulic.sim.matrix import load_matrix, matrix_points, run_matrix

K_E = 2.0  # N/mm, the scenarios' wall
F_D = 100.0


def test_matrix_file_covers_the_issue_ranges_with_both_controllers_and_noise():
    m = load_matrix()
    assert set(m.controllers) == {"tank", "conventional"}
    assert m.noise == {"sensors.force_noise_n": 0.5, "sensors.encoder_noise_rad": 1e-5,
                       "sensors.pressure_noise_pa": 2e4}
    cfgs = {c["name"]: load_config(c["scenario"], overrides=c["params"]) for c in m.cases}
    walls = {cfg["scenario.wall_x_mm"] for cfg in cfgs.values()}
    assert min(walls) <= 2100 and max(walls) >= 2400  # both sides of x_d = 2300 mm
    forces = {cfg["task.force_desired_n"][0] for cfg in cfgs.values()}
    assert min(forces) <= 40 and max(forces) >= 250
    losses = {cfg["scenario.loss_time_s"] for cfg in cfgs.values()}
    assert min(losses) <= 3 and max(losses) >= 10
    steps = {round(cfg["scenario.wall_x_after_mm"] - cfg["scenario.wall_x_mm"]) for cfg in cfgs.values()
             if cfg["scenario.wall_ramp_s"] == 0 and cfg["scenario.wall_x_mm"] == 2200}
    assert {5, 20, 30, 45, 60, 100, 330, -15, -50} <= steps
    assert {0.2, 0.5, 1.0, 3.0} <= {cfg["scenario.wall_ramp_s"] for cfg in cfgs.values()}
    ripples = {cfg["scenario.ripple_amplitude_mm"] for cfg in cfgs.values()}
    assert min(ripples - {0.0}) <= 10 and max(ripples) >= 35
    assert max(cfg["scenario.friction_ratio"] for cfg in cfgs.values()) >= 0.3
    stiff = {cfg["environment.wall_stiffness_n_per_m"] for cfg in cfgs.values()}
    assert min(stiff) <= 1000 and max(stiff) >= 4000
    points = matrix_points(m)
    assert len(points) == 2 * 2 * len(m.cases)
    # each run ends after_event_s after the wall event has finished
    p = next(p for p in points if p["case"] == "recede 330 mm in 3 s")
    assert p["overrides"]["scenario.duration_s"] == pytest.approx(7.62 + 3.0 + m.after_event_s)


def test_matrix_file_errors_name_the_problem(tmp_path):
    bad = tmp_path / "m.yaml"
    bad.write_text("cases:\n  - {name: a, scenario: step_wall, params: {scenario.wall_xx_mm: 1}}\n")
    with pytest.raises(ConfigError, match="scenario.wall_xx_mm"):
        load_matrix(bad)
    with pytest.raises(ConfigError, match="not found"):
        load_matrix(tmp_path / "none.yaml")


def result(controller="tank", wall=2200.0, after=2530.0, **summary):
    base = {"point": {"case": "c", "noise": False, "controller": controller}, "wall_x_mm": wall,
            "wall_x_after_mm": after, "error": None, "refused": None, "first_contact_time_s": 0.3,
            "arm_time_s": 1.9 if controller == "tank" else None, "detection_time_s": None,
            "false_detection": False, "contact_lost_time_s": None, "contact_lost_duration_ms": None,
            "detection_lag_ms": None, "forward_travel_after_loss_mm": None, "min_contact_force_frac": 0.9}
    return {**base, **summary}


LOST = {"contact_lost_time_s": 7.62, "contact_lost_duration_ms": 800.0, "min_contact_force_frac": 0.0}


@pytest.mark.parametrize("summary, cls, passed", [
    ({**LOST, "detection_time_s": 7.63, "detection_lag_ms": 10.0, "forward_travel_after_loss_mm": 8.0}, "lost", True),
    ({**LOST, "detection_time_s": 7.64, "detection_lag_ms": 20.0, "forward_travel_after_loss_mm": 8.0}, "lost", False),
    ({**LOST, "detection_time_s": 7.63, "detection_lag_ms": 10.0, "forward_travel_after_loss_mm": 16.0}, "lost", False),
    ({**LOST, "forward_travel_after_loss_mm": 290.0}, "lost", False),  # never detected
    ({**LOST, "contact_lost_duration_ms": 40.0}, "5-20 %", True),  # a short loss: either answer
    ({"min_contact_force_frac": 0.47}, "held", True),
    ({"min_contact_force_frac": 0.47, "detection_time_s": 7.66, "false_detection": True,
      "force_at_detection_frac": 0.79}, "held", False),
    ({"min_contact_force_frac": 0.12, "detection_time_s": 7.7, "force_at_detection_frac": 0.12}, "5-20 %", True),
    ({"min_contact_force_frac": 0.12}, "5-20 %", True),
    ({"arm_time_s": 2.5}, "held", False),  # armed 2.2 s after the first touch
    ({"arm_time_s": None}, "held", False),  # never armed
    ({"detection_time_s": 1.0, "min_contact_force_frac": 0.0, "force_at_detection_frac": 0.0}, "5-20 %", False),
])
def test_acceptance_classifies_by_the_physics_and_applies_the_limits(summary, cls, passed):
    j = acceptance.judge(result(**summary))
    assert (j["class"], j["passed"]) == (cls, passed), j


def test_acceptance_takes_the_class_from_the_conventional_run_of_the_case():
    # the tank tripped while the contact was held and retracted, losing contact: still a held case
    conv = result("conventional", min_contact_force_frac=0.47)
    tank = result(detection_time_s=7.66, false_detection=True, force_at_detection_frac=0.79,
                  contact_loss_time_s=7.62, **{**LOST, "contact_lost_time_s": 7.70})
    assert acceptance.judge(tank)["class"] == "lost"  # on its own physics
    j = acceptance.judge(tank, conv)
    assert (j["class"], j["passed"]) == ("held", False), j
    assert acceptance.references([tank, conv]) == [conv, conv]


def test_a_detection_before_the_loss_counts_only_once_the_force_is_below_20_percent():
    conv = result("conventional", **{**LOST, "contact_lost_time_s": 7.80})  # a receding wall from 7.62 s
    early = result(detection_time_s=7.79, force_at_detection_frac=0.1, false_detection=False,
                   contact_loss_time_s=7.62, forward_travel_after_loss_mm=0.0)
    j = acceptance.judge(early, conv)
    assert (j["class"], j["passed"]) == ("lost", True), j
    held = {**early, "detection_time_s": 7.70, "force_at_detection_frac": 0.6, "false_detection": True}
    j = acceptance.judge(held, conv)
    assert (j["class"], j["passed"]) == ("lost", False) and "still held" in j["why"], j


def test_acceptance_of_impacts_refusals_and_errors():
    assert acceptance.judge(result(after=2150.0))["class"] == "impact"
    assert acceptance.judge(result(after=2150.0))["passed"]
    j = acceptance.judge(result(after=2150.0, detection_time_s=7.63, force_at_detection_frac=0.01))
    assert (j["class"], j["passed"]) == ("impact", False)
    assert acceptance.judge(result(refused="parameter 'x' ..."))["class"] == "refused"
    j = acceptance.judge(result(error="ValueError: stores only H"))
    assert (j["class"], j["passed"]) == ("error", False) and "stores only H" in j["why"]
    # the conventional variant has no arming to check
    assert acceptance.judge(result("conventional"))["passed"]


SUBSET = [("paper case 1", "tank"), ("paper case 1", "conventional"), ("step towards 15 mm", "tank"),
          ("step away 5 mm", "conventional")]


@pytest.fixture(scope="module")
def subset():
    m = load_matrix()
    points = [p for p in matrix_points(m, noise=(False,), cases=sorted({c for c, _ in SUBSET}))
              if (p["case"], p["controller"]) in SUBSET]
    assert len(points) == len(SUBSET)
    return {(r["point"]["case"], r["point"]["controller"]): r for r in run_matrix(points, jobs=2, progress=False)}


@pytest.mark.slow  # the subset: engine runs of several cases
@pytest.mark.timeout(600)
def test_a_step_loss_is_lost_at_the_wall_event_and_the_conventional_runs_to_the_moved_wall(subset):
    for ctl in ("tank", "conventional"):
        r = subset[("paper case 1", ctl)]
        assert r["error"] is None and acceptance.judge(r)["class"] == "lost"
        assert r["contact_lost_time_s"] == pytest.approx(7.62, abs=1e-9)  # the step leaves the tool at once
    conv = subset[("paper case 1", "conventional")]
    # at the loss the tool sits F_d/K_e = 50 mm inside the 2200 mm wall; it meets the wall again at 2530 mm
    assert conv["forward_travel_after_loss_mm"] >= 2530.0 - (2200.0 + F_D / K_E)
    assert conv["recontact_time_s"] > 7.62 and not acceptance.judge(conv)["passed"]
    tank = subset[("paper case 1", "tank")]
    assert tank["detection_lag_ms"] == pytest.approx(1e3 * (tank["detection_time_s"] - 7.62), abs=1e-3)
    assert tank["arm_time_s"] - tank["first_contact_time_s"] <= 2.0 and not tank["false_detection"]


@pytest.mark.slow  # the subset: engine runs of several cases
@pytest.mark.timeout(600)
def test_small_steps_keep_contact_and_impacts_are_impacts(subset):
    held = subset[("step away 5 mm", "conventional")]
    # 5 mm away on a 2 N/mm wall: the force falls by at most 10 N of 100 N before the loop restores it
    j = acceptance.judge(held)
    assert j["class"] == "held" and held["contact_lost_time_s"] is None
    assert 0.85 <= held["min_contact_force_frac"] <= 1.0
    imp = subset[("step towards 15 mm", "tank")]
    assert acceptance.judge(imp)["class"] == "impact" and imp["contact_lost_time_s"] is None
    table = acceptance.table(list(subset.values()))
    assert table.count("\n") == 2 + len(SUBSET) and "step towards 15 mm" in table


@pytest.mark.timeout(600)
def test_the_engine_wall_follows_the_ramp_and_pushes_with_its_spring():
    """A run with a 0.5 s, 60 mm recession at 3 s: wall_x is the closed-form ramp, F_x = K_e (x − x_env)⁺."""
    cfg = load_config("step_wall", overrides={"scenario.loss_time_s": 3.0, "scenario.wall_x_after_mm": 2260.0,
                                              "scenario.wall_ramp_s": 0.5, "scenario.duration_s": 4.0})
    tr, _ = Engine(cfg, "conventional").run()
    t = tr.t
    expected = 2200.0 + 60.0 * np.clip((t - 3.0) / 0.5, 0.0, 1.0)
    assert np.max(np.abs(tr.wall_x * 1e3 - expected)) < 1e-9
    # the measured force (no noise) is the wall spring of the true tool position at each period
    spring = K_E * np.clip(tr.x[:, 0] * 1e3 - tr.wall_x * 1e3, 0.0, None)
    assert np.max(np.abs(tr.wrench[:, 0] - spring)) < 1e-6
    during = (t > 3.0) & (t < 3.5)
    assert np.ptp(tr.wall_x[during]) > 0.05  # and it did move during the ramp
