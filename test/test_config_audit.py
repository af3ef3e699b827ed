"""No legal configuration crashes: a schema value either runs in ``kiro sim`` or is refused at start-up with
one line naming a parameter (tools/config_audit.py audits the whole schema; here a sample of it)."""

from __future__ import annotations

import config_audit  # tools/, on sys.path through conftest
import pytest

from kiro_hydraulic.config import BY_NAME, ConfigError, check_value, load_config


def audit(name: str, side: str, duration: float | None = None) -> dict:
    run = next(r for r in config_audit.runs({name}) if r["side"] == side)
    if duration is not None:
        run["duration"] = duration
    return config_audit.run_one(run, 0.3)


def check_runs_or_refused(r: dict) -> None:
    assert r["status"] in ("ran", "refused"), f"{r['name']} {r['side']}: {r['status']}: {r['message']}"
    if r["status"] in ("refused", "stopped"):
        assert r["lines"] == 1 and "parameter '" in r["message"], r["message"]


def test_extremes_are_the_schema_bounds_or_just_inside_them():
    """Closed bounds exactly; an open bound of a finite range 1e-6 of the range inside; (0, inf) and
    infinite bounds six decades from the default."""
    ends = {r["side"]: r["value"] for r in config_audit.runs({"plant.dt_s"})}
    assert ends == {"min": BY_NAME["plant.dt_s"].lo, "max": BY_NAME["plant.dt_s"].hi}
    ends = {r["side"]: r["value"] for r in config_audit.runs({"tank.contact_fraction"})}
    assert ends["min"] == pytest.approx(1e-6) and ends["max"] == pytest.approx(1.0 - 1e-6)
    default = load_config()["impedance.K_m"]
    ends = {r["side"]: r["value"] for r in config_audit.runs({"impedance.K_m"})}
    assert ends["min"] == pytest.approx([k * 1e-6 for k in default])
    assert ends["max"] == pytest.approx([k * 1e6 for k in default])
    for r in config_audit.runs():
        if not r["not_run"]:
            check_value(BY_NAME[r["name"]], r["value"])  # every audited value is inside the schema


@pytest.mark.parametrize("name, side", [
    ("robot.link_inertia_kgm2", "min"),  # crashed in pinocchio before the cross-check
    ("robot.link_inertia_kgm2", "max"),
    ("hydraulics.mount_phi_deg", "max"),  # a cylinder through its dead point: NaN mid-run before the cross-check
    ("robot.joint_lower_deg", "min"),
    ("robot.dh_d_mm", "max"),
    ("hydraulics.bulk_modulus_pa", "min"),
    ("hydraulics.supply_pressure_pa", "min"),
    ("inner.K1", "max"),
    ("impedance.K_m", "max"),
    ("impedance.D_m", "min"),
    ("sensors.force_noise_n", "max"),
    ("task.force_desired_n", "max"),
    ("scenario.duration_s", "min"),
    ("tank.T_u_j", "min"),
])
def test_schema_extreme_runs_or_is_refused_in_one_line(name, side):
    check_runs_or_refused(audit(name, side))


def test_an_inertia_that_is_no_body_is_refused_naming_the_parameter():
    cfg = load_config()
    flat = list(cfg["robot.link_inertia_kgm2"])
    flat[6 * 2 + 3] = 10.0 * max(flat[12:15])  # link 3: Ixy larger than Ixx, Iyy allow
    with pytest.raises(ConfigError, match=r"parameter 'robot.link_inertia_kgm2' link 3 .*positive semi-definite"):
        load_config(overrides={"robot.link_inertia_kgm2": flat})


@pytest.mark.parametrize("overrides, name", [
    ({"impedance.D_m": [1e-9, 1e-3, 1e-3]}, r"impedance.D_m'\[0\] = 1e-09 .*fastest pole"),  # NaN before
    ({"impedance.B_m": [0.1, 1e5, 0.1]}, r"impedance.D_m'\[1\] .*impedance.B_m\[1\] = 100000"),
    ({"hydraulics.mount_phi_deg": [90.0, 130.0, 27.5, 112.5, -60.0]}, r"hydraulics.mount_phi_deg' .* element 4"),
])
def test_configurations_the_integration_cannot_resolve_are_refused_naming_the_parameter(overrides, name):
    with pytest.raises(ConfigError, match=name):
        load_config(overrides=overrides)


def test_the_impedance_pole_limit_keeps_the_exact_step_accurate():
    """At the limit |Re λ|·dt = 20 the Van Loan step energies still match a quadrature of their integral."""
    import numpy as np
    from scipy.integrate import quad_vec
    from scipy.linalg import expm

    from kiro_hydraulic.config import IMPEDANCE_POLE_DT_MAX
    from kiro_hydraulic.control.impedance import ForceImpedance

    dt, B, K = 1e-3, 0.1, 0.2
    D = B * dt / IMPEDANCE_POLE_DT_MAX  # the fastest pole ≈ B/D (K ≪ B²/D)
    load_config(overrides={"impedance.D_m": [D * 1.001] * 3})  # just inside: accepted
    imp = ForceImpedance([D] * 3, [B] * 3, [K] * 3, [2.0] * 3, [3.0] * 3, [0.0] * 3, dt)
    a = np.array([[0.0, 1.0, 0.0], [-K / D, -B / D, 1.0 / D], [0.0, 0.0, 0.0]])
    gram, _ = quad_vec(lambda s: np.outer(expm(a * s)[1], expm(a * s)[1]), 0.0, dt, epsrel=1e-11)
    assert np.abs(imp._gram[0] - gram).max() <= 1e-7 * np.abs(gram).max()


@pytest.mark.slow
@pytest.mark.parametrize("name, side", [
    ("tank.T_u_j", "max"), ("tank.T_l_j", "min"), ("tank.contact_fraction", "min"), ("tank.arm_dwell_s", "min"),
    ("shaping.fade_time_s", "min"), ("shaping.delay_s", "max"), ("task.force_desired_n", "min"),
])
def test_contact_phase_extreme_runs_through_arming_and_a_loss(name, side):
    """Parameters that act only in contact or after the loss: case 1 with the loss at 3 s, 3.6 s long."""
    check_runs_or_refused(audit(name, side))


def test_a_plant_the_integration_cannot_resolve_is_refused_before_the_run():
    """A bulk modulus of 1.5e15 Pa makes the chambers ~1e6× stiffer than RK4 at 2 substeps resolves: the
    start-up probe (valves centred, from the initial state) diverges and the run is refused, one line."""
    r = audit("hydraulics.bulk_modulus_pa", "max")
    assert r["status"] == "refused" and r["lines"] == 1
    assert "diverged" in r["message"] and "hydraulics.bulk_modulus_pa" in r["message"]


def test_a_run_that_diverges_mid_run_stops_with_one_line_naming_the_changed_parameters():
    """Strokes of 0.2 µm: the closed loop drives the actuators into their end stops and the state diverges
    at ≈ 0.15 s — a ConfigError (exit 2, one line, no traceback), not a run full of NaN."""
    r = audit("hydraulics.cylinder_stroke_mm", "min", duration=0.3)
    assert r["status"] == "stopped" and r["lines"] == 1
    assert "hydraulics.cylinder_stroke_mm" in r["message"]
