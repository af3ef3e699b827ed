"""kiro_impedance's input handling (runtime/impedance_inputs.py) without rclpy: which samples make a period in each
clock mode, the last good value for a dropped one, one period per realtime pass over a backlog, the stale-input
hold and the task time it pauses, and when a period is a hold (valves disabled, a mid-run start, a sensor fault).
The host is a fake that runs the real ``ImpedanceSupervisor``'s task time and records what each period gets; the
bytes are the topic table's own encoders, as the plant sends them."""

from __future__ import annotations

import numpy as np
import pytest
from fake_host import FakeReporter

from kiro_hydraulic import topics as T
from kiro_hydraulic.config import load_config
from kiro_hydraulic.model.plant import Plant
from kiro_hydraulic.runtime.impedance import ImpedanceSupervisor
from kiro_hydraulic.runtime.impedance_inputs import ImpedanceInputs
from kiro_hydraulic.runtime.inputs import InputGuard

CFG = load_config("step_wall")
DT = float(CFG["plant.dt_s"])
DT_NS = int(round(DT * 1e9))
M0 = Plant(CFG).reset()
TIMEOUT_NS = int(float(CFG["graph.input_timeout_s"]) * 1e9)


class Host(FakeReporter):
    """An :class:`~kiro_hydraulic.runtime.impedance_inputs.ImpedanceHost` that keeps what it is given."""

    name = "kiro_impedance"

    def __init__(self, mode: str):
        super().__init__()
        self.mode, self.cfg, self.dt, self.dt_ns = mode, CFG, DT, DT_NS
        self.guard = InputGuard(self, float(CFG["graph.fault_report_period_s"]), CFG)
        self.sup = ImpedanceSupervisor(None, M0.q, DT)  # its task time only: the outer loop is the node's
        self.periods: list[tuple[int, np.ndarray, np.ndarray, bool, int]] = []  # (ns, q, wrench, hold, skipped)
        self.held: list[int] = []  # send_held

    def run_period(self, ns, q, wrench, hold, skipped) -> None:
        self.sup.period(ns, hold)  # as the node does: the task time
        self.periods.append((ns, q, wrench, hold, skipped))

    def send_held(self, ns) -> None:
        self.held.append(ns)


def q_of(k: int) -> np.ndarray:
    return M0.q + 1e-6 * k


def wrench_of(k: int) -> np.ndarray:
    return np.array([50.0 + 0.01 * k, 0, 0, 0, 0, 0])


def joints(inputs, k, q=None) -> None:
    buf = T.ENCODE[T.JOINT_STATES](k * DT_NS, q_of(k) if q is None else q, np.zeros(6))
    inputs.take(T.JOINT_STATES, inputs.host.guard.check(T.JOINT_STATES, buf))


def wrench(inputs, k) -> None:
    buf = T.ENCODE[T.WRENCH](k * DT_NS, wrench_of(k))
    inputs.take(T.WRENCH, inputs.host.guard.check(T.WRENCH, buf))


def make(mode: str, valves: bool | None = True) -> tuple[Host, ImpedanceInputs]:
    host = Host(mode)
    inputs = ImpedanceInputs(host, TIMEOUT_NS)
    if valves is not None:
        inputs.valves(valves)  # the latched value, as discovery brings it
    return host, inputs


def realtime_pass(inputs, ks, topics=(T.JOINT_STATES, T.WRENCH)) -> None:
    """The samples of periods ``ks`` taken in one pass of the wait set, then the pass's end."""
    for k in ks:
        if T.JOINT_STATES in topics:
            joints(inputs, k)
        if T.WRENCH in topics:
            wrench(inputs, k)
    inputs.after_pass()


def test_a_lockstep_period_runs_when_its_second_sample_arrives_in_either_order():
    host, inputs = make("lockstep")
    joints(inputs, 0)
    assert host.periods == []
    wrench(inputs, 0)
    wrench(inputs, 1)
    assert [p[0] for p in host.periods] == [0]
    joints(inputs, 1)
    assert [(p[0], p[3], p[4]) for p in host.periods] == [(0, False, 0), (DT_NS, False, 0)]
    assert np.array_equal(host.periods[1][1], q_of(1)) and np.array_equal(host.periods[1][2], wrench_of(1))
    assert host.statuses == [], "the normal start's valves_enabled true is not reported"


def test_a_malformed_sample_of_the_awaited_lockstep_period_stands_in_with_the_last_good_value():
    host, inputs = make("lockstep")
    joints(inputs, 0)
    wrench(inputs, 0)
    joints(inputs, 1)
    bad = T.ENCODE[T.WRENCH](DT_NS, wrench_of(1))[:-8]  # truncated
    inputs.take(T.WRENCH, host.guard.check(T.WRENCH, bad))
    assert [p[0] for p in host.periods] == [0, DT_NS]
    assert np.array_equal(host.periods[1][2], wrench_of(0)) and host.guard.counts["wrench: held"] == 1
    bad = T.ENCODE[T.WRENCH](5 * DT_NS, wrench_of(5))[:-8]  # not the awaited period: only dropped
    inputs.take(T.WRENCH, host.guard.check(T.WRENCH, bad))
    assert len(host.periods) == 2 and host.guard.counts["wrench: held"] == 1


def test_a_realtime_backlog_runs_once_for_its_newest_period_with_the_gap_skipped():
    host, inputs = make("realtime")
    for k in range(5):
        realtime_pass(inputs, [k])
    realtime_pass(inputs, range(5, 35))  # a stall: 30 periods queued, taken in one pass
    assert [p[0] for p in host.periods] == [k * DT_NS for k in range(5)] + [34 * DT_NS]
    assert host.periods[-1][4] == 29 and inputs.q == {} and inputs.w == {}


def test_a_stale_wrench_holds_the_reference_then_its_gap_pauses_the_task_time():
    host, inputs = make("realtime")
    for k in range(100):
        realtime_pass(inputs, [k])
    timeout = TIMEOUT_NS // DT_NS
    for k in range(100, 200):  # the F/T sensor stops
        realtime_pass(inputs, [k], (T.JOINT_STATES,))
    assert host.held == [k * DT_NS for k in range(100 + timeout, 200)]  # each period beyond the timeout
    stale = [s for s in host.statuses if s[1] == "kiro_impedance: stale input"]
    assert [s[0] for s in stale] == [1] and host.guard.counts["wrench: stale"] == 1
    realtime_pass(inputs, [200])
    assert host.periods[-1][0] == 200 * DT_NS and host.periods[-1][4] == 0, "the held gap is paused, not skipped"
    assert host.sup.paused_ns == 100 * DT_NS and host.sup.task_t == pytest.approx(100 * DT)
    stale = [s for s in host.statuses if s[1] == "kiro_impedance: stale input"]
    assert [s[0] for s in stale] == [1, 0] and "paused 0.100 s" in stale[-1][2]


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_every_period_holds_while_the_valves_are_disabled_and_the_change_is_reported(mode):
    host, inputs = make(mode)
    feed = (lambda k: realtime_pass(inputs, [k])) if mode == "realtime" else \
        (lambda k: (joints(inputs, k), wrench(inputs, k)))
    for k in range(3):
        feed(k)
    inputs.valves(False)
    for k in range(3, 6):
        feed(k)
    inputs.valves(True)
    feed(6)
    assert [p[3] for p in host.periods] == [False] * 3 + [True] * 3 + [False]
    assert [s[:2] for s in host.statuses] == [(1, "kiro_impedance: valves"), (0, "kiro_impedance: valves")]
    assert host.sup.paused_ns == 3 * DT_NS, "the task time stood still over the three held periods"


def test_a_node_started_mid_run_holds_until_it_has_heard_the_valves_are_enabled():
    host, inputs = make("realtime", valves=None)
    for k in range(500, 503):
        realtime_pass(inputs, [k])
    inputs.valves(True)
    assert host.statuses[-1][:2] == (0, "kiro_impedance: valves"), "a mid-run enable is reported"
    realtime_pass(inputs, [503])
    assert [p[3] for p in host.periods] == [True, True, True, False]


def test_an_implausible_sample_holds_its_period_with_the_last_good_value_and_the_fault_holds_until_it_clears():
    host, inputs = make("realtime")
    for k in range(50):
        realtime_pass(inputs, [k])
    joints(inputs, 50, q_of(50) + 0.5236)  # +30 degrees in one period: beyond the joint rate limit
    wrench(inputs, 50)
    inputs.after_pass()
    ns, q, _w, hold, _ = host.periods[-1]
    assert ns == 50 * DT_NS and hold and np.array_equal(q, q_of(49)), "held, on the last good angles"
    assert host.guard.counts["joint_states: held"] == 1 and T.JOINT_STATES in host.guard.faults
    clear = round(float(CFG["sensors.fault_clear_s"]) / DT)
    for k in range(51, 51 + clear + 3):
        realtime_pass(inputs, [k])
    holds = [p[3] for p in host.periods[51:]]
    assert all(holds[:clear]) and not any(holds[clear + 1:]), holds
    assert not [s for s in host.statuses if "stale" in s[1]], "a faulty stream is alive, not stale"


def test_a_faulty_period_holds_even_when_a_later_plausible_sample_ended_the_fault_first():
    """Realtime, ``sensors.fault_clear_s`` 0 (the fault ends at the first plausible sample): period 50's wrench
    arrives after period 51's plausible joint_states has already ended the encoder fault; period 50 still holds."""
    host, inputs = make("realtime")
    host.guard = InputGuard(host, float(CFG["graph.fault_report_period_s"]),
                            load_config("step_wall", overrides={"sensors.fault_clear_s": 0.0}))
    for k in range(50):
        realtime_pass(inputs, [k])
    joints(inputs, 50, q_of(50) + 0.5236)
    inputs.after_pass()
    joints(inputs, 51)
    inputs.after_pass()
    assert T.JOINT_STATES not in host.guard.faults, "the fault ended at the plausible sample"
    realtime_pass(inputs, [50], (T.WRENCH,))
    realtime_pass(inputs, [51], (T.WRENCH,))
    assert [(p[0] // DT_NS, p[3]) for p in host.periods[-2:]] == [(50, True), (51, False)]
