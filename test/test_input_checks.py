"""Sensor plausibility and time sanity of the nodes' input checks (runtime/inputs.py), in-process.

The bounds come from the schema; the rate bound is checked against what the plant itself can do at
full valve opening (the physics it stands for), and the clean case-1 run against the F/T range.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from kiro_hydraulic import topics as T
from kiro_hydraulic.bag import cdr
from kiro_hydraulic.bag.wire import float64_multi_array, joint_state, wrench_stamped
from kiro_hydraulic.config import ConfigError, load_config, parse_faults
from kiro_hydraulic.model.arm import JOINT_NAMES
from kiro_hydraulic.model.plant import Plant
from kiro_hydraulic.nodes.faults import offset_message
from kiro_hydraulic.runtime import inputs

CFG = load_config("step_wall")
DT = 1_000_000
CLEAR = round(CFG["sensors.fault_clear_s"] * 1e9 / DT)
"""Plausible periods after a sensor lie that still belong to the fault (runtime/inputs.py, the hysteresis)."""
Q0 = Plant(CFG).initial_state()[:6]


class _Logger:
    def error(self, _m):
        pass

    info = warning = error


class FakeNode:
    """What InputGuard needs of a NodeAdapter: name, logger, /diagnostics, the clock."""

    name = "test_node"

    def __init__(self):
        self.log = _Logger()
        self.diag: list = []
        self.now_ns = 0

    def publish_diag(self, statuses):
        self.diag.extend(statuses)

    def clock_ns(self):
        return self.now_ns


def _js(ns, q):
    return cdr.encode_joint_state(ns, "", JOINT_NAMES, q, (), np.zeros(6))


def _wrench(ns, f):
    return cdr.encode_wrench_stamped(ns, "base_link", f, np.zeros(3))


def test_the_joint_rate_bound_is_above_anything_the_plant_can_do_at_full_valve_opening():
    limit = float(CFG["sensors.joint_rate_limit_rad_s"])
    fastest = 0.0
    for sign in (1.0, -1.0):
        plant = Plant(CFG)
        q_prev = plant.reset().q
        for _ in range(300):  # 0.3 s at +-10 V on every valve: each actuator reaches its top speed
            q = plant.step(np.full(6, sign * CFG["hydraulics.valve_voltage_limit_v"])).q
            fastest = max(fastest, float(np.abs(q - q_prev).max()) / CFG["plant.dt_s"])
            q_prev = q
    assert 0 < fastest < 0.75 * limit, (fastest, limit)


def test_wrench_beyond_the_rated_range_is_a_sensor_fault_reported_once_and_cleared_by_good_data():
    g = FakeNode()
    guard = inputs.InputGuard(g, 1.0, CFG)
    g.now_ns = 10 * DT
    assert guard.check("wrench", _wrench(1 * DT, [100.0, 0, 0])) is not None
    for k in (2, 3, 4):
        assert guard.check("wrench", _wrench(k * DT, [1e9, 0, 0])) is None
        assert isinstance(guard.bad, inputs.Implausible) and guard.bad.stamp_ns == k * DT
    assert guard.faults == {"wrench": "force beyond rated range"}
    clear = round(CFG["sensors.fault_clear_s"] * 1e9 / DT)  # the fault ends after this long of plausible stamps
    assert clear == 20
    for k in range(5, 5 + clear):  # plausible (at the rated range): used, but the fault holds until the run is long
        assert guard.check("wrench", _wrench(k * DT, [1999.0, 0, 0])) is not None
        assert guard.faults == {"wrench": "force beyond rated range"}, k
    assert guard.check("wrench", _wrench((5 + clear) * DT, [1999.0, 0, 0])) is not None
    assert guard.faults == {} and guard.counts["wrench: force beyond rated range"] == 3 and guard.dropped == 3
    faults = [st for st in g.diag if st[1] == "test_node: sensor fault"]
    assert [st[0] for st in faults] == [2, 0], faults  # one ERROR when it starts, one OK when it ends
    assert guard.check("wrench", cdr.encode_wrench_stamped(99 * DT, "base_link", np.zeros(3), [0, 201.0, 0])) is None
    assert guard.bad.reason == "torque beyond rated range"


def test_a_stream_that_alternates_lie_and_truth_stays_in_one_sensor_fault_until_20_ms_of_truth():
    """Hysteresis: every plausible sample of a faulty stream is used, but only a run of them spanning
    sensors.fault_clear_s ends the fault; a lie in between starts the run again. One ERROR, one OK."""
    g = FakeNode()
    guard = inputs.InputGuard(g, 1.0, CFG)
    g.now_ns = 10**12
    assert guard.check("wrench", _wrench(0, [100.0, 0, 0])) is not None
    for k in range(1, 1000):  # 1 s of lie, truth, lie, truth ... (the last lie at 999 ms)
        lie = k % 2 == 1
        got = guard.check("wrench", _wrench(k * DT, [1e9 if lie else 100.0, 0, 0]))
        assert (got is None) == lie
        assert guard.faults, k
    for k in range(1000, 1020):
        guard.check("wrench", _wrench(k * DT, [100.0, 0, 0]))
        assert guard.faults, k
    guard.check("wrench", _wrench(1020 * DT, [100.0, 0, 0]))
    assert not guard.faults
    assert [st[0] for st in g.diag if st[1] == "test_node: sensor fault"] == [2, 0]
    assert guard.counts["wrench: force beyond rated range"] == 500


def test_an_unstamped_faulty_stream_ends_its_fault_after_as_many_plausible_samples_as_periods():
    g = FakeNode()
    guard = inputs.InputGuard(g, 1.0, CFG)
    ok = np.full(12, 0.5 * CFG["hydraulics.supply_pressure_pa"])
    assert guard.check("chamber_pressures", cdr.encode_float64_multi_array(np.full(12, 1e12))) is None
    for n in range(1, 22):
        assert guard.check("chamber_pressures", cdr.encode_float64_multi_array(ok)) is not None
        assert bool(guard.faults) == (n < 21), n


def test_with_fault_clear_s_zero_the_first_plausible_sample_ends_the_fault():
    g = FakeNode()
    guard = inputs.InputGuard(g, 1.0, load_config("step_wall", overrides={"sensors.fault_clear_s": 0.0}))
    g.now_ns = 10 * DT
    assert guard.check("wrench", _wrench(1 * DT, [1e9, 0, 0])) is None and guard.faults
    assert guard.check("wrench", _wrench(2 * DT, [100.0, 0, 0])) is not None and not guard.faults


def test_pressures_below_the_floor_or_above_one_and_a_half_supply_are_sensor_faults():
    g = FakeNode()
    guard = inputs.InputGuard(g, 1.0, CFG)
    ps = CFG["hydraulics.supply_pressure_pa"]
    ok = np.full(12, 0.5 * ps)
    assert guard.check("chamber_pressures", cdr.encode_float64_multi_array(ok)) is not None
    for bad in (CFG["sensors.pressure_min_pa"] - 1e3, 1.5 * ps * 1.001):
        p = ok.copy()
        p[7] = bad
        assert guard.check("chamber_pressures", cdr.encode_float64_multi_array(p)) is None
        assert guard.bad.reason == "pressure out of range"


def test_joint_states_30_degrees_off_are_rejected_until_the_real_angles_return():
    g = FakeNode()
    guard = inputs.InputGuard(g, 1.0, CFG)
    g.now_ns = 10**12
    q = Q0.copy()
    assert guard.check("joint_states", _js(0, q)) is not None
    off = q + np.radians([0, 30, 0, 0, 0, 0])  # inside the joint limits: only the rate check can tell
    for k in range(1, 201):  # 200 ms of a sustained offset: never taken for motion
        assert guard.check("joint_states", _js(k * DT, off)) is None, k
        assert guard.bad.reason == "angle jump beyond joint rate limit"
    back = q + 1e-4  # the held arm barely moved meanwhile
    for k in range(201, 222):  # 20 ms of plausible samples end the fault
        assert guard.check("joint_states", _js(k * DT, back)) is not None
        assert bool(guard.faults) == (k < 221), k
    assert guard.counts == {"joint_states: angle jump beyond joint rate limit": 200}
    beyond = back.copy()
    beyond[4] = np.radians(CFG["robot.joint_upper_deg"][4] + CFG["sensors.joint_limit_margin_deg"] + 0.1)
    assert guard.check("joint_states", _js(222 * DT, beyond)) is None
    assert guard.bad.reason == "angle beyond joint limit"


def test_a_self_consistent_faulty_stream_is_accepted_again_after_the_reaccept_time():
    """The documented limit of a rate check: a constant offset that lasts is indistinguishable from a pose."""
    g = FakeNode()
    guard = inputs.InputGuard(g, 1.0, CFG)
    g.now_ns = 10**13
    guard.check("joint_states", _js(0, Q0))
    off = Q0 + np.radians([0, 30, 0, 0, 0, 0])
    n = int(inputs.REACCEPT_S * 1e9 / DT)
    results = [guard.check("joint_states", _js(k * DT, off)) is not None for k in range(1, n + 2)]
    assert not any(results[:n]) and results[n]


def test_stamps_ahead_of_the_clock_or_behind_the_newest_accepted_are_dropped_and_counted():
    g = FakeNode()
    guard = inputs.InputGuard(g, 1.0, CFG)
    tol = int(CFG["graph.stamp_tolerance_s"] * 1e9)
    g.now_ns = 5 * 10**9
    assert guard.check("joint_states", _js(g.now_ns, Q0)) is not None
    assert guard.check("joint_states", _js(g.now_ns + 10_000 * 10**9, Q0)) is None
    assert guard.bad.reason == "stamp ahead"
    assert guard.check("joint_states", _js(g.now_ns + tol + 1, Q0)) is None
    assert guard.check("joint_states", _js(g.now_ns - DT, Q0)) is None
    assert guard.bad.reason == "stamp behind"
    # -10 000 s from 5 s is a negative stamp: not even a time
    neg = bytearray(_js(0, Q0))
    neg[4:8] = (-9995).to_bytes(4, "little", signed=True)
    assert guard.check("joint_states", bytes(neg)) is None and guard.bad.reason == "bad stamp"
    assert guard.check("joint_states", _js(g.now_ns + tol, Q0)) is not None
    assert guard.counts == {"joint_states: stamp ahead": 2, "joint_states: stamp behind": 1,
                            "joint_states: bad stamp": 1}


def test_payloads_that_are_not_plain_cdr_or_carry_trailing_bytes_are_undecodable():
    good = _js(0, Q0)
    for bad in (b"\x00\x00\x00\x00" + good[4:], good + bytes(9), good[:-9], good[:20], b"", bytes(3)):
        with pytest.raises(inputs.Malformed):
            T.DECODE[T.JOINT_STATES](bad)
    full = cdr.encode_joint_state(0, "", JOINT_NAMES, Q0, np.zeros(6), np.zeros(6))  # ends without padding
    T.DECODE[T.JOINT_STATES](full + bytes(8))  # the padding a serializer may add
    with pytest.raises(inputs.Malformed):
        T.DECODE[T.VALVES_ENABLED](cdr.encode_bool(True) + bytes(8))


@pytest.mark.graph  # in-process nodes: an rclpy context
def test_the_estimator_survives_stamps_ten_thousand_seconds_ahead_and_behind(ros_context):
    from kiro_hydraulic.nodes.estimator_node import EstimatorNode

    node = EstimatorNode(None)
    sent = []
    node.pub["joint_states_estimated"].publish = lambda buf: sent.append(joint_state(buf)[0])
    clock = {"ns": 0}
    node.clock_ns = lambda: clock["ns"]
    for k in range(200):
        clock["ns"] = k * DT
        node.on_joint_states(_js(k * DT, Q0 + k * 1e-5), {})  # moving (a still arm would be a frozen sensor)
        if k == 100:
            node.on_joint_states(_js(k * DT + 10_000 * 10**9, Q0), {})
            neg = bytearray(_js(0, Q0))
            neg[4:8] = (-9999).to_bytes(4, "little", signed=True)
            node.on_joint_states(bytes(neg), {})
            node.on_joint_states(_js((k - 50) * DT, Q0 + k * 1e-5), {})
    assert sent == [k * DT for k in range(200)]  # every period estimated, nothing missed
    assert node.guard.counts == {"joint_states: stamp ahead": 1, "joint_states: bad stamp": 1,
                                 "joint_states: stamp behind": 1}
    node.loop.close()
    node.node.destroy_node()


def test_offset_fault_adds_its_value_to_every_angle_force_and_pressure():
    (f,) = parse_faults("offset:wrench@2:1e9:0.1")
    assert (f.kind, f.value, f.duration_s) == ("offset", 1e9, 0.1)
    with pytest.raises(ConfigError):
        parse_faults("offset:joint_reference@2:1")
    with pytest.raises(ConfigError):
        parse_faults("offset:wrench@2")
    ns, w = wrench_stamped(offset_message("wrench", _wrench(7 * DT, [100.0, 1, 2]), 1e9))
    assert ns == 7 * DT and np.array_equal(w, [100 + 1e9, 1 + 1e9, 2 + 1e9, 0, 0, 0])
    ns, q, _, eff = joint_state(offset_message("joint_states", _js(3 * DT, Q0), 0.5))
    assert ns == 3 * DT and np.allclose(q, Q0 + 0.5, rtol=0, atol=1e-15) and not eff.any()
    p = np.arange(12.0) * 1e5
    assert np.array_equal(float64_multi_array(offset_message("chamber_pressures", cdr.encode_float64_multi_array(p),
                                                             2e5)), p + 2e5)


@pytest.fixture(scope="module")
def ros_context():
    import rclpy
    from ros_procs import ros_env

    rclpy.init(args=["--ros-args"], domain_id=int(ros_env()["ROS_DOMAIN_ID"]))
    yield
    rclpy.shutdown()


@pytest.mark.graph  # in-process nodes: an rclpy context
def test_every_fuzzed_payload_is_dropped_and_counted_by_the_controller(ros_context):
    """The graph test's payloads (test/publish_hostile.py), fed straight into the controller's handlers after
    a few good periods: none is used, none raises, every one is counted (test_nodes_hostile.py counts the same
    payloads through DDS in a running graph)."""
    import sys

    sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
    import publish_hostile

    from kiro_hydraulic.nodes.controller_node import ControllerNode

    node = ControllerNode(None)
    node.clock_ns = lambda: 2_003 * DT  # as in the graph test: fuzzing after 2 s of the run
    node.publish_u = lambda u, src: None
    p1, p2 = Plant(CFG).initial_state().reshape(4, 6)[[2, 3]]
    for k in range(2_000, 2_003):
        src = {"source_timestamp": k}
        node.inputs.on_joint_states(_js(k * DT, Q0), src)
        node.inputs.on_pressures(cdr.encode_float64_multi_array(np.concatenate([p1, p2])), src)
        node.inputs.on_estimate(cdr.encode_joint_state(k * DT, "", JOINT_NAMES, Q0, np.zeros(6), np.zeros(6)), {})
        node.inputs.on_reference(cdr.encode_joint_state(k * DT, "", JOINT_NAMES, Q0, np.zeros(6), np.zeros(6)), {})
        node.inputs.on_wrench(_wrench(k * DT, [100.0, 0, 0]), {})
    assert node.inputs.k == 2_003 and node.guard.dropped == 0
    handlers = {"joint_states": node.inputs.on_joint_states, "chamber_pressures": node.inputs.on_pressures,
                "wrench": node.inputs.on_wrench, "joint_states_estimated": node.inputs.on_estimate,
                "joint_reference": node.inputs.on_reference, "valves_enabled": node.on_valves_enabled}
    rng = np.random.default_rng(14)
    fed = 0
    for topic, handler in handlers.items():
        for _kind, buf in publish_hostile.mutations(topic, rng, 450):
            handler(buf, {"source_timestamp": 10})
            fed += 1
    assert node.guard.dropped == fed and node.inputs.k == 2_003 and node.valves_enabled
    node.loop.close()
    node.node.destroy_node()


@pytest.mark.graph  # in-process nodes: an rclpy context
def test_a_fault_on_any_sensor_the_law_reads_centres_the_valves_until_that_sensor_is_plausible(ros_context):
    """Lockstep controller, a joint reference 0.05 rad off so the law commands something: a period whose wrench
    (1e9 N), chamber pressures (10x supply) or encoder angles (+30 deg) are implausible gets u = 0 exactly (the
    valves centred) although the period is computed with the last good values, and so do the plausible periods
    until the fault ends (sensors.fault_clear_s: 20 of them); the next one gets the law's command again."""
    from kiro_hydraulic.nodes.controller_node import ControllerNode
    from kiro_hydraulic.runtime.controller import SENSORS

    assert set(SENSORS) == {T.JOINT_STATES, T.WRENCH, T.CHAMBER_PRESSURES}
    node = ControllerNode(None)
    node.clock_ns = lambda: 10**12
    us: list[np.ndarray] = []
    node.publish_u = lambda u, src: us.append(np.array(u))
    p_good = np.concatenate(Plant(CFG).initial_state().reshape(4, 6)[[2, 3]])
    q_ref = Q0 + 0.05

    def period(k, q=Q0, force=100.0, p=p_good):
        src = {"source_timestamp": k * DT}
        node.inputs.on_joint_states(_js(k * DT, q), src)
        node.inputs.on_pressures(cdr.encode_float64_multi_array(p), src)
        node.inputs.on_estimate(cdr.encode_joint_state(k * DT, "", JOINT_NAMES, Q0, np.zeros(6), np.zeros(6)), {})
        node.inputs.on_reference(cdr.encode_joint_state(k * DT, "", JOINT_NAMES, q_ref, np.zeros(6), np.zeros(6)),
                                 {})
        node.inputs.on_wrench(_wrench(k * DT, [force, 0, 0]), {})
        assert node.inputs.k == k + 1, "the period was not computed"
        return us[-1]

    k = 0
    for lie in ({"force": 1e9}, {"p": 10 * p_good}, {"q": Q0 + np.radians(30)}):
        for _ in range(3):
            assert np.abs(period(k)).max() > 1e-3, "the law commands nothing: the test would show nothing"
            k += 1
        assert not np.any(period(k, **lie)), (lie, us[-1])
        k += 1
        for _ in range(CLEAR):  # the fault lasts until sensors.fault_clear_s of plausible samples: still centred
            assert not np.any(period(k)), (lie, k, us[-1])
            k += 1
        assert np.abs(period(k)).max() > 1e-3, lie
        k += 1
    node.loop.close()
    node.node.destroy_node()


@pytest.mark.graph  # in-process nodes: an rclpy context
def test_realtime_controller_reports_a_faulty_wrench_as_a_sensor_fault_not_as_stale_input(ros_context):
    """A wrench stream that goes on arriving, implausible (1e9 N), for longer than the 50 ms staleness timeout:
    ERROR ``sensor fault`` once, the law runs on the last good wrench, no stale-input WARN. A wrench that stops
    arriving for as long is stale (WARN, valves centred)."""
    from kiro_hydraulic.nodes.controller_node import ControllerNode

    node = ControllerNode(["--ros-args", "-p", "graph.mode:=realtime"])
    node.clock_ns = lambda: 10**12  # no /clock here: a clock far ahead of every stamp (time sanity not tested)
    diags = []
    node.publish_diag = lambda statuses: diags.extend(statuses)
    p = np.concatenate(Plant(CFG).initial_state().reshape(4, 6)[[2, 3]])
    timeout = int(round(float(CFG["graph.input_timeout_s"]) * 1e9 / DT))

    def period(k, force=None):
        src = {"source_timestamp": k * DT}
        if force is not None:
            node.inputs.on_wrench(_wrench(k * DT, [force, 0, 0]), {})
        node.inputs.on_joint_states(_js(k * DT, Q0), src)
        node.inputs.on_estimate(cdr.encode_joint_state(k * DT, "", JOINT_NAMES, Q0, np.zeros(6), np.zeros(6)), {})
        node.inputs.on_reference(cdr.encode_joint_state(k * DT, "", JOINT_NAMES, Q0, np.zeros(6), np.zeros(6)), {})
        node.inputs.on_pressures(cdr.encode_float64_multi_array(p), src)  # last: their age is wall time
        node.t_ns = k * DT
        return node.inputs.check_fresh()

    assert all(period(k, 100.0) for k in range(100))
    faulty = [period(k, 1e9) for k in range(100, 100 + 3 * timeout)]
    assert all(faulty)
    events = [(lv, name) for lv, name, *_ in diags if "stale" in name or "sensor fault" in name]
    assert events == [(2, "kiro_controller: sensor fault")], events
    assert node.guard.counts["wrench: force beyond rated range"] == 3 * timeout
    assert all(period(k, 100.0) for k in range(100 + 3 * timeout, 101 + 3 * timeout + CLEAR))  # fresh throughout
    assert diags[-1][:2] == (0, "kiro_controller: sensor fault")  # plausible for fault_clear_s: OK
    k0 = 101 + 3 * timeout + CLEAR
    silent = [period(k) for k in range(k0, k0 + 2 * timeout)]  # no wrench at all: stale after the timeout
    assert silent.index(False) == timeout, silent.index(False)
    assert diags[-1][:2] == (1, "kiro_controller: stale input") and node.guard.counts["wrench: stale"] == 1
    node.loop.close()
    node.node.destroy_node()


@pytest.mark.graph  # in-process nodes: an rclpy context
def test_realtime_latency_is_counted_once_per_encoder_sample_at_its_first_command(ros_context, monkeypatch):
    """Ticks that find no new joint_states reuse the last sample and send a command each, but add no
    sensor-to-command latency (else the ticks after the plant stops would read as 1-100 ms latencies);
    each new sample adds one, its wall age at that first command."""
    from kiro_hydraulic.nodes.controller_node import ControllerNode
    from kiro_hydraulic.runtime import controller_inputs

    monkeypatch.setattr(controller_inputs, "STALE_S", 600.0)  # a stalled test process must not read as run end
    node = ControllerNode(["--ros-args", "-p", "graph.mode:=realtime"])
    node.clock_ns = lambda: 10**12
    node.publish_diag = lambda statuses: None
    sent = []
    node.send = lambda topic, ns, u: sent.append(ns)
    p = np.concatenate(Plant(CFG).initial_state().reshape(4, 6)[[2, 3]])

    def sample(k):
        src = {"source_timestamp": time.time_ns()}
        node.inputs.on_wrench(_wrench(k * DT, [100.0, 0, 0]), {})
        node.inputs.on_joint_states(_js(k * DT, Q0), src)
        node.inputs.on_estimate(cdr.encode_joint_state(k * DT, "", JOINT_NAMES, Q0, np.zeros(6), np.zeros(6)), {})
        node.inputs.on_reference(cdr.encode_joint_state(k * DT, "", JOINT_NAMES, Q0, np.zeros(6), np.zeros(6)), {})
        node.inputs.on_pressures(cdr.encode_float64_multi_array(p), src)
        return src["source_timestamp"]

    def ticks(n):
        """Run the node's loop until it has sent ``n`` more commands."""
        goal, deadline = len(sent) + n, time.monotonic() + 60
        while len(sent) < goal:
            assert time.monotonic() < deadline, f"{len(sent)} commands sent, {goal} awaited"
            node.after_pass()
            time.sleep(max(0.0, node.timeout()))

    sample(1)
    ticks(20)
    assert len(node.stats.latencies) == 1
    src = sample(2)
    before = time.time_ns()
    ticks(1)
    _, second_s = node.stats.latencies.values()
    assert (before - src) * 1e-9 <= second_s <= (time.time_ns() - src) * 1e-9
    ticks(20)
    assert len(node.stats.latencies) == 2 and len(sent) == 41
    node.loop.close()
    node.node.destroy_node()


@pytest.mark.graph  # in-process nodes: an rclpy context
def test_the_plant_refuses_a_command_beyond_the_valve_limit_as_a_counted_warn(ros_context):
    """plant_node.on_command, in-process: a command of kiro_controller's writer beyond ±hydraulics.valve_voltage_limit_v
    is not applied (not just saturated): counted, WARN on /diagnostics. (Who may write it: test_writer_trust.py.)"""
    from kiro_hydraulic.nodes.plant_node import PlantNode

    node = PlantNode(None)
    diags = []
    node.publish_diag = diags.extend
    node.k = 5
    limit = CFG["hydraulics.valve_voltage_limit_v"]

    def command(u, k=5):
        node.on_command(cdr.encode_joint_state(k * DT, "", JOINT_NAMES, (), (), np.full(6, u)),
                        {"publisher_gid": b"\x01" * 16, "source_timestamp": 1})

    command(2 * limit)
    command(-limit * 1.001)
    assert node.cmd is None and not node.heard_cmd
    assert node.guard.counts == {"valve_command: beyond valve limit": 2}
    assert diags and diags[0][0] == 1 and diags[0][1] == "kiro_plant: inputs"  # WARN at the first one
    command(limit)  # at the limit: applied
    assert node.heard_cmd and np.array_equal(node.cmd[0], np.full(6, limit))
    node.loop.close()
    node.node.destroy_node()
