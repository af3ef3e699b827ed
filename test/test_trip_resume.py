"""Valves disabled mid-contact and enabled again: the outer and inner loops re-initialise from the measured pose.

The engine's supervisors (runtime/: what the impedance and controller nodes run) stepped in the engine's order,
with the realtime plant's ``ValveWatchdog`` between the controller and the plant: from ``T_TRIP`` to ``T_RESUME``
the controller's commands do not reach the plant (they are lost on the way), so the watchdog centres the valves
once the last one is ``graph.cmd_timeout_s`` old and disables them ``graph.disable_after_s`` later; the first command
after ``T_RESUME`` enables them again. With the protection (the nodes' policy while ``valves_enabled`` is false)
every disabled period is a hold of ``ImpedanceSupervisor`` (``OuterLoop.hold``, the task time stands still) and
``ControllerSupervisor`` restarts the inner law. Without it the loops run on as if the arm were following: the
trajectory and the impedance move the reference on, and at the resume it is tens of millimetres from the tool
(32 mm after the 1 s here; 350 mm after a 4 s trip short of the wall in docs/decisions/0005).
"""

from __future__ import annotations

import numpy as np
import pytest

from kiro_hydraulic.config import load_config
from kiro_hydraulic.runtime.plant import ValveWatchdog
from kiro_hydraulic.sim.engine import Engine

pytestmark = pytest.mark.slow  # full engine runs with a valve trip

T_TRIP, T_RESUME, T_END = 4.0, 5.0, 6.5  # in steady contact; the step wall moves at 7.62 s


def run_with_trip(protect: bool) -> dict[str, np.ndarray]:
    cfg = load_config(scenario="step_wall", overrides={"scenario.duration_s": T_END})
    eng = Engine(cfg, "tank")
    plant, est, ctl, imp, outer, dt = eng.plant, eng.estimator, eng.controller, eng.impedance, eng.outer, eng.dt
    m = plant.reset()
    est.reset()
    ctl.reset()
    outer.reset(plant.q0)
    imp.reset()
    ref = (plant.q0.copy(), np.zeros(6), np.zeros(6))
    n = int(round(T_END / dt)) + 1
    out = {name: np.zeros((n, 3)) for name in ("x", "x_ref", "x_desired", "force")}
    out["t"], out["u_max"], out["armed"] = np.arange(n) * dt, np.zeros(n), np.zeros(n, bool)
    out["enabled"] = np.ones(n, bool)  # valves_enabled as the loops saw it in period k
    out["walls"] = []  # (arming time [s], measured wall stiffness [N/mm], trip advance [mm]) at each arming
    watchdog = ValveWatchdog(float(cfg["graph.cmd_timeout_s"]), float(cfg["graph.disable_after_s"]))
    u_sent, t_sent = None, -np.inf  # the newest command that reached the plant, its send time [s]
    for k in range(n):
        t, ns = k * dt, k * eng.dt_ns
        out["enabled"][k] = watchdog.enabled
        hold = protect and not watchdog.enabled  # the nodes' policy while valves_enabled is false; else none
        z1 = est.step(ns, m.q)[0].z1
        u, _ = ctl.command(m.q, z1, (m.p1, m.p2), m.wrench, ref, faults=(), valves_enabled=not hold)
        new_ref, _ = imp.reference(imp.period(ns, hold), m.wrench, m.q, hold)
        out["x"][k], out["force"][k] = m.tool_position, m.wrench[:3]
        out["x_ref"][k], out["x_desired"][k] = outer.state.x_ref, outer.state.x_desired
        out["u_max"][k] = np.abs(u).max()
        out["armed"][k] = outer.tank.armed
        if outer.tank.armed and (k == 0 or not out["armed"][k - 1]):
            a = outer.detector.arming
            out["walls"].append((t, a.stiffness, a.trip_advance_mm))
        ref = new_ref
        if not T_TRIP <= t < T_RESUME:  # in between the commands are lost on the way
            u_sent, t_sent = u, t
        u_held, _ = watchdog.command(u_sent, t - t_sent, t)
        if k + 1 < n:
            m = plant.step(u_held)
    return out


@pytest.fixture(scope="module")
def runs():
    return {protect: run_with_trip(protect) for protect in (True, False)}


def window(r, t0, t1):
    return (r["t"] >= t0) & (r["t"] < t1)


def disabled_span(r) -> tuple[float, float]:
    """[first, last] time [s] the loops saw valves_enabled false."""
    t_off = r["t"][~r["enabled"]]
    return float(t_off[0]), float(t_off[-1])


def test_the_watchdog_disables_the_valves_after_its_timeouts_and_enables_them_on_the_first_command(runs):
    cfg = load_config(scenario="step_wall")
    dt = runs[True]["t"][1]
    expect_off = T_TRIP + float(cfg["graph.cmd_timeout_s"]) + float(cfg["graph.disable_after_s"])
    for protect, r in runs.items():
        off, last = disabled_span(r)
        assert off == pytest.approx(expect_off, abs=2.5 * dt), (protect, off)
        assert last == pytest.approx(T_RESUME, abs=1.5 * dt), (protect, last)
        assert not (~r["enabled"])[window(r, last + dt / 2, T_END + 1)].any(), "enabled again for good"


def test_held_reference_follows_the_measured_tool_while_the_valves_are_disabled(runs):
    r = runs[True]
    off, last = disabled_span(r)
    w = window(r, off + 0.01, last)
    gap = np.abs(r["x_ref"][w] - r["x"][w]).max() * 1e3
    assert gap < 0.5, f"x_ref is {gap:.2f} mm from the tool while disabled"
    assert not r["armed"][w].any(), "the tank must be disarmed while the valves are disabled"


def at(r, t):
    return int(np.searchsorted(r["t"], t - 1e-9))


def test_resume_after_disable_is_gentle_and_force_tracking_recovers(runs):
    r, F_d, k = runs[True], 100.0, at(runs[True], T_RESUME)
    after = window(r, T_RESUME, T_RESUME + 1.0)
    jump = np.abs(r["x_ref"][k] - r["x"][k]).max() * 1e3
    lag = np.abs(r["x_ref"][after] - r["x"][after]).max() * 1e3
    peak = r["force"][after, 0].max()
    f_late = r["force"][window(r, T_END - 0.5, T_END + 1.0), 0].mean()
    print(f"protected resume: x_ref {jump:.2f} mm from the tool at the resume, tracking error after it "
          f"<= {lag:.1f} mm, peak F_x {peak:.1f} N, F_x over the last 0.5 s {f_late:.1f} N")
    assert jump < 1.0, "the reference starts where the tool is"
    # the centred valves let leakage bleed the load pressure and the arm sags: the IK resumes from the measured
    # orientation and turns back to the held one slowly (decision 0014), the tool stays within 1.7 mm of the
    # reference (restarted at the held orientation it rose ~10 mm above it; the unprotected run: 49 mm, next test)
    assert lag < 5.0
    assert peak < 1.5 * F_d
    assert abs(f_late - F_d) < 5.0, "contact force back at F_d"
    assert r["armed"][-1], "the tank re-arms on the steady contact"


def test_task_time_stands_still_while_the_valves_are_disabled(runs):
    r = runs[True]
    x_d_trip, x_d_resume = (r["x_desired"][at(r, t)] for t in disabled_span(r))
    assert np.abs(x_d_resume - x_d_trip).max() * 1e3 < 0.1


def test_without_the_hold_the_wound_up_reference_jumps_at_the_resume(runs):
    good, bad = runs[True], runs[False]
    after = window(bad, T_RESUME, T_RESUME + 1.0)
    k = at(bad, T_RESUME)
    jump = np.abs(bad["x_ref"][k] - bad["x"][k]).max() * 1e3
    lag_bad = np.abs(bad["x_ref"][after] - bad["x"][after]).max() * 1e3
    lag_good = np.abs(good["x_ref"][after] - good["x"][after]).max() * 1e3
    print(f"unprotected: x_ref {jump:.0f} mm from the tool at the resume, tracking error after it {lag_bad:.0f} mm "
          f"(protected {lag_good:.1f} mm)")
    assert jump > 20.0
    assert lag_bad > 3.0 * lag_good


def test_the_detector_re_armed_after_the_hold_measures_the_same_wall(runs):
    """The contact went on through the hold: the re-armed detector measures the wall from the touch point of
    the first contact, so its stiffness is the configured wall's and its trip advance the first arming's (a
    touch point taken in the wall after the hold measured 83 N/mm and a 0.12 mm trip advance: a hair trigger)."""
    walls = runs[True]["walls"]
    cfg = load_config(scenario="step_wall")
    K_e = cfg["environment.wall_stiffness_n_per_m"] * 1e-3  # [N/mm]
    print("armings (t [s], measured wall [N/mm], trip advance [mm]):", [tuple(round(v, 4) for v in w) for w in walls])
    assert len(walls) == 2 and walls[0][0] < T_TRIP and walls[1][0] > T_RESUME
    for _t, stiffness, _adv in walls:
        assert stiffness == pytest.approx(K_e, rel=0.05)
    assert walls[1][2] == pytest.approx(walls[0][2], rel=0.1)
