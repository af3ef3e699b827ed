"""The controller's and the impedance node's supervision (runtime/controller.py, runtime/impedance.py), the
publish-side faults without ROS (runtime/faults.py) and the lockstep input checks the engine runs
(runtime/inputs.py ``CheckedSensors``), without rclpy. References: a freshly reset law stepped by hand, the outer
loop's own ``hold``, and the node's byte-level fault wrapper (nodes/faults.py) on the same messages."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from kiro_hydraulic import topics as T
from kiro_hydraulic.config import load_config, parse_faults
from kiro_hydraulic.control.inner import inner_law
from kiro_hydraulic.control.outer import OuterLoop
from kiro_hydraulic.model.plant import Plant
from kiro_hydraulic.nodes.faults import FaultyPublisher
from kiro_hydraulic.runtime.controller import SENSORS, ControllerSupervisor
from kiro_hydraulic.runtime.faults import MeasurementFaults
from kiro_hydraulic.runtime.impedance import ImpedanceSupervisor
from kiro_hydraulic.runtime.inputs import CheckedSensors

CFG = load_config("step_wall")
DT = float(CFG["plant.dt_s"])
DT_NS = int(round(DT * 1e9))
PLANT = Plant(CFG)
M0 = PLANT.reset()
Q0 = PLANT.q0
CLEAR = int(round(float(CFG["sensors.fault_clear_s"]) / DT))  # plausible periods that end a fault


def law():
    return inner_law(CFG, PLANT.arm, PLANT.hp)


def inputs(k: int):
    """Period k's inputs of the controller: angles, velocity, pressures, wrench, and a reference 0.05 rad off."""
    q = Q0 + 1e-4 * np.sin(k * 0.01 + np.arange(6))
    ref = (Q0 + 0.05, np.zeros(6), np.zeros(6))
    return q, np.zeros(6), (M0.p1, M0.p2), np.array([100.0, 0, 0, 0, 0, 0]), ref


# --- the controller ----------------------------------------------------------------------------------------------
def test_the_command_is_the_law_s_own_without_a_fault():
    sup, bare = ControllerSupervisor(law()), law()
    for k in range(20):
        q, z1, p, w, r = inputs(k)
        u, events = sup.command(q, z1, p, w, r, faults=())
        assert not events and np.array_equal(u, bare.step(q, z1, *p, w, *r))


@pytest.mark.parametrize("sensor", SENSORS)
def test_a_sensor_fault_centres_the_valves_and_the_law_starts_afresh_when_it_ends(sensor):
    sup, fresh = ControllerSupervisor(law()), law()
    for k in range(30):  # the law has wound up its adaptive estimates
        sup.command(*inputs(k), faults=())
    for k in range(30, 40):
        u, events = sup.command(*inputs(k), faults={sensor: "lie"})
        assert not events and np.array_equal(u, np.zeros(6))
    for k in range(40, 45):  # after the fault: the commands of a law started at period 40
        q, z1, p, w, r = inputs(k)
        u, _ = sup.command(q, z1, p, w, r, faults=())
        assert np.array_equal(u, fresh.step(q, z1, *p, w, *r))
        assert np.abs(u).max() > 0


def test_a_fault_on_a_topic_the_law_does_not_read_as_a_sensor_leaves_the_command_alone():
    sup, bare = ControllerSupervisor(law()), law()
    q, z1, p, w, r = inputs(0)
    u, _ = sup.command(q, z1, p, w, r, faults={T.JOINT_REFERENCE: "stamp ahead"})
    assert np.array_equal(u, bare.step(q, z1, *p, w, *r))


def test_valves_disabled_restart_the_law_every_period():
    sup = ControllerSupervisor(law())
    for k in range(30):
        sup.command(*inputs(k), faults=())
    for k in range(30, 35):  # each command is a fresh law's first
        q, z1, p, w, r = inputs(k)
        u, _ = sup.command(q, z1, p, w, r, faults=(), valves_enabled=False)
        assert np.array_equal(u, law().step(q, z1, *p, w, *r))


class _NanLaw:
    def __init__(self):
        self.resets = 0

    def reset(self):
        self.resets += 1

    def step(self, *_args):
        return np.full(6, np.nan)


def test_a_non_finite_command_is_never_sent_the_valves_centre_and_the_law_restarts():
    bad = _NanLaw()
    u, events = ControllerSupervisor(bad).command(*inputs(0), faults=())
    assert np.array_equal(u, np.zeros(6)) and events == ["non-finite output"] and bad.resets == 1


# --- the impedance node ------------------------------------------------------------------------------------------
def outer():
    return OuterLoop(CFG, PLANT.arm, Q0, "tank")


def test_without_holds_the_task_time_is_the_period_and_the_reference_the_outer_loop_s():
    sup, bare = ImpedanceSupervisor(outer(), Q0, DT), outer()
    w = np.array([50.0, 0, 0, 0, 0, 0])
    for k in range(50):
        t = sup.period(k * DT_NS, hold=False)
        assert t == k * DT
        (q_d, qd_d, qdd_d), events = sup.reference(t, w, Q0, hold=False)
        want = bare.step(k * DT, w, Q0)
        assert not events and all(np.array_equal(a, b) for a, b in zip((q_d, qd_d, qdd_d), want, strict=True))


def test_a_hold_stops_the_task_time_and_the_reference_is_the_outer_loop_s_hold():
    sup, bare = ImpedanceSupervisor(outer(), Q0, DT), outer()
    w = np.array([50.0, 0, 0, 0, 0, 0])
    for k in range(10):
        sup.reference(sup.period(k * DT_NS, False), w, Q0, False)
        bare.step(k * DT, w, Q0)
    for k in range(10, 15):  # held: the task time stands at period 9's
        t = sup.period(k * DT_NS, hold=True)
        assert t == pytest.approx(9 * DT, abs=1e-12)
        ref, _ = sup.reference(t, w, Q0, hold=True)
        assert all(np.array_equal(a, b) for a, b in zip(ref, bare.hold(t, Q0), strict=True))
    assert sup.paused_ns == 5 * DT_NS
    assert sup.period(15 * DT_NS, hold=False) == pytest.approx(10 * DT, abs=1e-12)  # goes on from there


class _NanOuter:
    def step(self, *_args):
        return np.full(6, np.nan), np.zeros(6), np.zeros(6)

    hold = step


def test_a_non_finite_reference_is_never_sent_the_last_good_q_d_is_held():
    sup = ImpedanceSupervisor(_NanOuter(), Q0, DT)
    (q_d, qd_d, qdd_d), events = sup.reference(sup.period(0, False), np.zeros(6), Q0, False)
    assert events == ["non-finite output (reference held)"]
    assert np.array_equal(q_d, Q0) and not qd_d.any() and not qdd_d.any()


# --- the faults, on values and on bytes --------------------------------------------------------------------------
class _Wire:
    """What FaultyPublisher needs of a publisher and of its node."""

    name = "kiro_plant"
    dt_ns = DT_NS

    def __init__(self):
        self.sent: list[bytes] = []
        self.t_ns = 0

    def publish(self, buf):
        self.sent.append(bytes(buf))

    def publish_diag(self, _statuses):
        pass


def measurements(n: int):
    """n periods of a moving plant's (q, actuator force), (P1, P2) and wrench."""
    out = []
    for k in range(n):
        s = np.sin(0.05 * k + np.arange(6))
        out.append(([Q0 + 1e-3 * s, 10 * s], [M0.p1 + 1e3 * s, M0.p2 - 1e3 * s], [np.r_[100 + s[:3], 0.1 * s[3:]]]))
    return out


@pytest.mark.parametrize("spec", ["freeze:joint_states@0.01:0.02", "offset:joint_states@0.01:0.5236:0.02",
                                  "freeze:wrench@0.012", "offset:wrench@0.01:1e9:0.005",
                                  "freeze:chamber_pressures@0.01:0.01", "offset:chamber_pressures@0.01:-2e5:0.01",
                                  "offset:wrench@0.01:5:0.01,freeze:wrench@0.015:0.01"])
def test_the_engine_falsifies_the_values_exactly_as_the_plant_node_its_messages(spec):
    faults = parse_faults(spec)
    engine = MeasurementFaults(faults, DT_NS)
    wires = {t: _Wire() for t in (T.JOINT_STATES, T.CHAMBER_PRESSURES, T.WRENCH)}
    node = {t: FaultyPublisher(wires[t], t, [f for f in faults if f.topic == t], wires[t], t != T.CHAMBER_PRESSURES)
            for t in wires}
    changed = 0
    for k, per_topic in enumerate(measurements(40)):
        ns = k * DT_NS
        for topic, values in zip((T.JOINT_STATES, T.CHAMBER_PRESSURES, T.WRENCH), per_topic, strict=True):
            wires[topic].t_ns = ns
            clean = T.ENCODE[topic](ns, *values)
            node[topic].publish(clean)
            mine = T.ENCODE[topic](ns, *engine.publish(ns, topic, values))
            assert mine == wires[topic].sent[-1], (topic, k)
            changed += mine != clean
    assert changed >= 5  # the faults acted
    order = [T.JOINT_STATES, T.CHAMBER_PRESSURES, T.WRENCH]
    assert engine.summaries() == sorted((a.summary("kiro_plant") for p in node.values() for a in p.faults),
                                        key=lambda s: (order.index(s["topic"]), s["at_s"]))


@pytest.mark.parametrize("spec", ["drop:wrench@1:0.3", "delay:wrench@1:0.1", "freeze:ee_pose@1",
                                  "offset:joint_states@1:0.1,freeze:valve_command@2"])
def test_the_engine_refuses_a_fault_it_cannot_reproduce_naming_it(spec):
    with pytest.raises(ValueError, match="the engine injects only freeze and offset on"):
        MeasurementFaults(parse_faults(spec), DT_NS)


# --- the lockstep checks the engine runs -------------------------------------------------------------------------
def published(k: int, force: float = 100.0):
    """The plant at rest as published in period k, its F/T sensor reading ``force`` [N] along x."""
    return replace(M0, t=k * DT, wrench=np.r_[force, 0, 0, 0, 0, 0])


def test_a_lying_sensor_is_held_on_its_last_good_value_and_the_hold_lasts_until_it_has_been_plausible_for_20_ms():
    checks = CheckedSensors(CFG)
    k = 0
    for k in range(5):
        _q, _p, w, hold = checks.period(k * DT_NS, published(k))
        assert not hold and w[0] == 100.0
    for k in range(5, 15):  # the F/T sensor lies: the laws get the last good wrench, the outer loop holds
        _q, _p, w, hold = checks.period(k * DT_NS, published(k, force=1e9))
        assert hold and w[0] == 100.0 and T.WRENCH in checks.guard.faults
    holds = []
    for k in range(15, 15 + CLEAR + 3):  # plausible again (101 N): used at once, the hold until the run is long enough
        _q, _p, w, hold = checks.period(k * DT_NS, published(k, force=101.0))
        assert w[0] == 101.0
        holds.append(hold)
    assert holds == [True] * CLEAR + [False] * 3
    assert checks.guard.counts["wrench: held"] == 10 and checks.guard.counts["wrench: force beyond rated range"] == 10
    levels = [(level, name) for _ns, level, name, _msg in checks.reports.statuses if name.endswith("sensor fault")]
    assert levels == [(2, "engine: sensor fault"), (0, "engine: sensor fault")]


def test_a_lie_in_the_first_period_has_no_good_value_to_stand_in_and_is_refused():
    with pytest.raises(ValueError, match="before any good sample"):
        CheckedSensors(CFG).period(0, published(0, force=1e9))


# --- the plant's realtime valve watchdog -------------------------------------------------------------------------
def test_the_valve_watchdog_centres_stale_commands_disables_after_a_long_trip_and_resumes_on_a_fresh_one():
    from kiro_hydraulic.runtime.plant import ValveWatchdog

    timeout, disable_after = float(CFG["graph.cmd_timeout_s"]), float(CFG["graph.disable_after_s"])
    w, u = ValveWatchdog(timeout, disable_after), np.full(6, 0.5)
    log = []

    def period(k, age, cmd=u):
        out, events = w.command(cmd, age, k * DT)
        log.append((k, events))
        return out

    assert not period(0, np.inf, None).any() and log[-1][1] == ["tripped"]  # nothing yet: centred
    assert np.array_equal(period(1, 0.0), u) and log[-1][1] == ["fresh"]
    assert np.array_equal(period(2, timeout), u) and log[-1][1] == []  # at the limit: still fresh
    n_stale = int(np.ceil(disable_after / DT)) + 5
    outs = [period(3 + j, timeout * 2) for j in range(n_stale)]
    assert not np.any(outs) and w.trips == 1 + n_stale
    events = [(k, e) for k, e in log[3:] if e]
    assert events[0] == (3, ["tripped"]) and events[1][1] == ["disabled"] and len(events) == 2
    assert (events[1][0] - 3) * DT == pytest.approx(disable_after, abs=DT)  # disabled after disable_after_s
    assert not w.enabled
    k = 3 + n_stale
    assert np.array_equal(period(k, 0.0), u) and log[-1][1] == ["enabled"] and w.resumes == 1 and w.enabled
    assert not period(k + 1, timeout * 2).any() and log[-1][1] == ["tripped"]  # a short trip: centred, enabled
    assert np.array_equal(period(k + 2, 0.0), u) and log[-1][1] == ["fresh"] and w.resumes == 1


def test_the_lockstep_watchdog_disables_on_a_missed_command_at_once_and_resumes_on_the_next_one():
    from kiro_hydraulic.runtime.plant import LockstepWatchdog

    w = LockstepWatchdog()
    assert w.awaited(True) == [] and w.status(0.0, 0)[:3] == (0, "kiro_plant: valve watchdog", "commands fresh")
    assert w.awaited(False) == ["disabled"] and w.tripped and not w.enabled and w.trips == 1
    level, name, msg, _hw, values = w.status(0.5, 7)
    assert level == 2 and "lockstep_cmd_timeout (500.00 ms): valves centred and disabled" in msg
    assert dict(values) == {"trips": "1", "resumes": "0", "step": "7", "valves_enabled": "false"}
    assert w.awaited(False) == [] and w.trips == 1  # still tripped: one trip, however many periods it lasts
    assert w.awaited(True) == ["enabled"] and w.enabled and not w.tripped and w.resumes == 1
    assert w.status(0.0, 9)[:3] == (0, "kiro_plant: valve watchdog", "commands resumed: valves enabled")
    assert w.awaited(False) == ["disabled"] and w.trips == 2


def test_a_realtime_trip_reports_centred_while_enabled_and_centred_and_disabled_after_disable_after():
    from kiro_hydraulic.runtime.plant import ValveWatchdog

    w = ValveWatchdog(0.002, 0.01)
    w.command(np.ones(6), 0.0, 0.0)
    w.command(np.ones(6), 0.005, 0.001)
    assert w.status(0.005, 1)[2] == "no command newer than cmd_timeout (5.00 ms): valves centred"
    w.command(np.ones(6), 0.02, 0.02)
    assert w.status(0.02, 2)[2].endswith("valves centred and disabled")


# --- the impedance node's step over a gap ------------------------------------------------------------------------
def stepped_supervisor():
    """An ImpedanceSupervisor after 20 ordinary periods, and its x_d then."""
    outer = OuterLoop(CFG, PLANT.arm, Q0, "tank")
    sup = ImpedanceSupervisor(outer, Q0, DT)
    for k in range(20):
        sup.reference(sup.period(k * DT_NS, False), M0.wrench, Q0, False)
    return sup, outer.state.x_desired.copy()


class CpuClock:
    """A thread-CPU clock [s] that advances ``per_call`` every reading: each outer step costs that much."""

    def __init__(self, per_call: float):
        self.t, self.per_call = 0.0, per_call

    def __call__(self) -> float:
        self.t += self.per_call
        return self.t


@pytest.mark.parametrize("per_step, skipped, stepped", [(1e-7, 29, 29), (1e-3, 29, 7), (1e-7, 80, 50)])
def test_a_gap_is_stepped_over_within_its_cpu_budget_and_at_most_max_step_over_the_rest_pauses(per_step, skipped,
                                                                                                stepped):
    """29 periods missed at 0.1 us a step: all stepped over; at 1 ms a step the budget (a quarter of the 29 ms gap,
    7.25 ms) takes 7; 80 missed: at most MAX_STEP_OVER (50). The desired trajectory advances by the periods stepped
    (over and this one), the task time pauses for the rest."""
    from kiro_hydraulic.runtime import impedance

    sup, x_d0 = stepped_supervisor()
    ns = (20 + skipped) * DT_NS
    t = sup.period(ns, False)
    t, done = sup.step_over(skipped, t, M0.wrench, Q0, cpu=CpuClock(per_step))
    sup.reference(t, M0.wrench, Q0, False)
    assert done == stepped and impedance.MAX_STEP_OVER == 50
    assert sup.paused_ns == (skipped - stepped) * DT_NS and t == pytest.approx((20 + stepped) * DT)
    v_d = np.asarray(CFG["task.x_desired_velocity_mm_s"]) * 1e-3
    assert np.allclose(sup.outer.state.x_desired, x_d0 + (1 + stepped) * v_d * DT, atol=1e-12)
