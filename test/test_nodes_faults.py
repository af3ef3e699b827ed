"""Faults of the node graph: malformed messages from a foreign process, the lockstep hold.

* A lockstep graph (real processes, as `kiro run` starts them) gets malformed messages on every
  topic its nodes subscribe to from a separate publisher process (test/publish_bad.py). Every node
  reports exactly what it dropped on /diagnostics (``<node>: inputs``), the run still ends (no
  deadlock), and the valve commands and the plant state stay finite and bounded.
* In-process: a malformed input stamped with the period a lockstep node waits for makes that
  period use the last good value (the graph must not stall); any other stamp is only dropped.
"""

from __future__ import annotations

import sys
import threading
import time

import numpy as np
import pytest
import rclpy
from probe import Probe
from rclpy.serialization import deserialize_message
from ros_procs import ROOT, finish, ros_env, start
from test_nodes_lockstep import bag_messages

from kiro_hydraulic import topics as T
from kiro_hydraulic.bag import cdr, wire
from kiro_hydraulic.bag.msgdefs import message_class
from kiro_hydraulic.cli.main import simulate
from kiro_hydraulic.config import load_config
from kiro_hydraulic.launcher.domain import claim_domain
from kiro_hydraulic.launcher.run import run_graph
from kiro_hydraulic.model.arm import JOINT_NAMES
from kiro_hydraulic.model.plant import Plant

pytestmark = pytest.mark.graph  # starts ROS node processes

ROUNDS = 4
EXPECTED = {  # node -> malformed messages it subscribes to per round (publish_bad.py)
    "kiro_estimator": 3,  # joint_states x3
    "kiro_controller": 3 + 1 + 1 + 1 + 1,  # joint_states x3, wrench, estimate, reference, pressures
    "kiro_impedance": 3 + 1,  # joint_states x3, wrench
    "kiro_plant": 1 + 2,  # reference, valve_command x2
}
TRUSTED = "publish_bad"
"""graph.trusted_writers of the run: the nodes take the bad messages' writer as one of their own (nodes/writers.py), so
that its messages reach the decoders; an untrusted writer's are refused before decoding (test_nodes_hostile.py)."""


def _diag_values(bufs) -> dict[str, list[dict]]:
    out: dict[str, list[dict]] = {}
    cls = message_class("diagnostic_msgs/msg/DiagnosticArray")
    for buf, _ in bufs:
        for st in deserialize_message(buf, cls).status:
            if st.name.endswith(": inputs"):
                out.setdefault(st.name.split(":")[0], []).append(
                    {"level": int.from_bytes(st.level, "little") if isinstance(st.level, bytes) else int(st.level),
                     **{kv.key: kv.value for kv in st.values}})
    return out


def test_malformed_messages_from_another_process_are_dropped_counted_and_reported(tmp_path):
    # long enough that the graph still runs when every bad message is acknowledged (a reader that matches the
    # publisher late gets its messages by repair, at the writer's next heartbeat: up to 3 s later). 6 s ran out
    # once (a fresh-clone make test, load 4.5): the faster the lockstep graph, the less wall time a sim second is
    duration = 10.0
    cfg = load_config("step_wall", overrides={"scenario.duration_s": duration, "graph.extra_subscribers": 1,
                                              "graph.fault_report_period_s": 0.2, "graph.trusted_writers": TRUSTED})
    result: dict = {}
    with claim_domain() as domain, Probe(domain) as probe:
        th = threading.Thread(target=lambda: result.update(run_graph(cfg, None, tmp_path, domain=domain)),
                              daemon=True)
        th.start()
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and not any(wire.stamp_ns(b) > 50_000_000 for b, _ in
                                                      probe.messages[T.CLOCK][-5:]):
            time.sleep(0.1)
        pub = start([str(ROOT / "test" / "publish_bad.py"), str(ROUNDS), "0.05"], ros_env(domain))
        out, err = finish(pub, 90)
        assert pub.returncode == 0 and '"sent"' in out and '"acked": true' in out, (out, err)
        assert th.is_alive(), "the run ended before every reader had acknowledged the bad messages"
        th.join(timeout=120)
        assert not th.is_alive() and result, "the graph did not finish (deadlock?)"
        assert probe.settle(), "the probe did not take its last messages"  # the nodes' final reports
    assert result["returncodes"]["kiro_plant"] == 0
    # the run reached its end: every period was stepped despite the bad input
    steps = result["timing"]["kiro_plant"]["steps"]
    assert steps == int(round(duration / cfg["plant.dt_s"])) + 1
    reports = _diag_values(probe.messages[T.DIAGNOSTICS])
    for node, per_round in EXPECTED.items():
        assert node in reports, f"{node}: no inputs status on /diagnostics"
        dropped = max(int(r["dropped"]) for r in reports[node])
        assert dropped == per_round * ROUNDS, f"{node}: {dropped} dropped, sent {per_round * ROUNDS}"
        assert all(r["level"] == 1 for r in reports[node] if int(r["dropped"]))
    plant = max(reports["kiro_plant"], key=lambda r: int(r["dropped"]))
    assert int(plant.get("valve_command: non-finite", 0)) + int(plant.get("valve_command: wrong length", 0)) == \
        2 * ROUNDS, plant
    ctl = max(reports["kiro_controller"], key=lambda r: int(r["dropped"]))
    assert int(ctl["joint_states: wrong joint names"]) == ROUNDS and int(ctl["joint_states: wrong length"]) == ROUNDS
    assert int(ctl["chamber_pressures: wrong length"]) == ROUNDS and int(ctl["wrench: non-finite"]) == ROUNDS
    # the probe sees the injected commands too (all NaN, or 5 values): the rest are the controller's
    cmds = [wire.joint_state(b)[3] for b, _ in probe.messages[T.VALVE_COMMAND]]
    graph = [c for c in cmds if len(c) == 6 and not np.isnan(c).all()]
    assert len(cmds) - len(graph) == 2 * ROUNDS and len(graph) == steps
    u = np.array(graph)
    assert np.isfinite(u).all() and np.abs(u).max() <= cfg["hydraulics.valve_voltage_limit_v"]
    good = [wire.joint_state(b) for b, _ in probe.messages[T.JOINT_STATES]]
    q = np.array([g[1] for g in good if len(g[1]) == 6 and g[0] > 0])  # the plant's (the injected are stamped 0)
    assert len(q) == steps - 1 and np.isfinite(q).all()
    lo, hi = np.radians(cfg["robot.joint_lower_deg"]), np.radians(cfg["robot.joint_upper_deg"])
    assert ((q >= lo - 0.05) & (q <= hi + 0.05)).all()
    # nothing of the bad input reached the maths: the graph reproduces the engine's run exactly
    sim = bag_messages(simulate_to(tmp_path / "sim.mcap", cfg))
    u_sim = np.array([wire.joint_state(b)[3] for b in sim[T.VALVE_COMMAND]])
    assert u_sim.shape == u.shape and np.allclose(u, u_sim, rtol=1e-9, atol=1e-12)
    pose = np.array([np.frombuffer(b, "<f8", 3, len(b) - 56) for b, _ in probe.messages[T.EE_POSE]])
    pose_sim = np.array([np.frombuffer(b, "<f8", 3, len(b) - 56) for b in sim[T.EE_POSE]])
    assert np.isfinite(pose).all() and np.allclose(pose, pose_sim, rtol=1e-9, atol=1e-12)


def simulate_to(path, cfg):
    overrides = {"scenario.duration_s": cfg["scenario.duration_s"]}
    simulate("step_wall", cfg["controller.variant"], overrides, out=str(path))
    return path


@pytest.fixture(scope="module")
def ros_context():
    ctx_args = ["--ros-args", "-p", "graph.mode:=lockstep"]
    rclpy.init(args=ctx_args, domain_id=int(ros_env()["ROS_DOMAIN_ID"]))
    yield
    rclpy.shutdown()


def test_lockstep_controller_holds_the_last_good_input_for_the_awaited_period(ros_context):
    from kiro_hydraulic.nodes.controller_node import ControllerNode

    node = ControllerNode(None)
    dt = node.dt_ns
    q0, p1, p2 = Plant(node.cfg).initial_state().reshape(4, 6)[[0, 2, 3]]
    p = cdr.encode_float64_multi_array(np.concatenate([p1, p2]))

    def period(k, wrench_force):
        node.inputs.on_joint_states(cdr.encode_joint_state(k * dt, "", JOINT_NAMES, q0, (), np.zeros(6)),
                             {"source_timestamp": time.time_ns()})
        node.inputs.on_pressures(p, {"source_timestamp": time.time_ns()})
        node.inputs.on_estimate(cdr.encode_joint_state(k * dt, "", JOINT_NAMES, q0, np.zeros(6), np.zeros(6)), {})
        node.inputs.on_reference(cdr.encode_joint_state(k * dt, "", JOINT_NAMES, q0, np.zeros(6), np.zeros(6)), {})
        node.inputs.on_wrench(cdr.encode_wrench_stamped(k * dt, "base_link", wrench_force, np.zeros(3)), {})

    period(0, np.zeros(3))
    assert node.inputs.k == 1
    period(1, [np.nan, 0, 0])  # the awaited period's wrench is NaN: held, the period is computed
    assert node.inputs.k == 2
    assert node.guard.counts == {"wrench: non-finite": 1, "wrench: held": 1}
    node.inputs.on_wrench(cdr.encode_wrench_stamped(9 * dt, "base_link", [np.inf, 0, 0], np.zeros(3)), {})
    node.inputs.on_wrench(cdr.encode_wrench_stamped(1 * dt, "base_link", np.zeros(3), np.zeros(3)), {})  # late: ignored
    assert node.guard.counts == {"wrench: non-finite": 2, "wrench: held": 1} and 9 * dt not in node.inputs.w
    assert 1 * dt not in node.inputs.w
    node.loop.close()
    node.node.destroy_node()


def test_lockstep_controller_goes_on_from_the_newest_complete_period_when_the_awaited_one_cannot_complete(
        ros_context):
    """A restarted impedance node (or the plant stepping on with its valves tripped): the references of
    periods 2-4 never come; once period 6 is complete the controller computes it and goes on from there."""
    from kiro_hydraulic.nodes.controller_node import ControllerNode

    node = ControllerNode(None)
    dt = node.dt_ns
    q0, p1, p2 = Plant(node.cfg).initial_state().reshape(4, 6)[[0, 2, 3]]
    sent = []
    node.publish_u = lambda u, src: sent.append(node.t_ns // dt)

    def period(k, reference=True):
        node.inputs.on_joint_states(cdr.encode_joint_state(k * dt, "", JOINT_NAMES, q0, (), np.zeros(6)),
                             {"source_timestamp": time.time_ns()})
        node.inputs.on_pressures(cdr.encode_float64_multi_array(np.concatenate([p1, p2])),
                          {"source_timestamp": time.time_ns()})
        node.inputs.on_estimate(cdr.encode_joint_state(k * dt, "", JOINT_NAMES, q0, np.zeros(6), np.zeros(6)), {})
        if reference:
            node.inputs.on_reference(cdr.encode_joint_state(k * dt, "", JOINT_NAMES, q0, np.zeros(6), np.zeros(6)), {})
        node.inputs.on_wrench(cdr.encode_wrench_stamped(k * dt, "base_link", np.zeros(3), np.zeros(3)), {})

    period(0)
    period(1)
    for k in (2, 3, 4, 5):
        period(k, reference=False)
    assert sent == [0, 1] and node.inputs.k == 2
    period(6)
    period(7)
    assert sent == [0, 1, 6, 7] and node.inputs.k == 8
    assert node.guard.counts == {"joint_states: periods skipped": 4}
    i = node.inputs
    assert not [ns for store in (i.q, i.w, i.z, i.r) for ns in store if ns < 8 * dt]
    node.loop.close()
    node.node.destroy_node()


def test_lockstep_estimator_goes_on_with_the_last_good_angles(ros_context):
    from kiro_hydraulic.nodes.estimator_node import EstimatorNode

    node = EstimatorNode(None)
    dt = node.dt_ns
    q = np.radians(node.cfg["robot.q_initial_guess_deg"])  # inside the joint limits (plausible)
    node.on_joint_states(cdr.encode_joint_state(0, "", JOINT_NAMES, q, (), ()), {})
    node.on_joint_states(cdr.encode_joint_state(dt, "", ["x"] * 6, q, (), ()), {})
    assert node.sup.last_ns == dt
    assert node.guard.counts == {"joint_states: wrong joint names": 1, "joint_states: held": 1}
    node.on_joint_states(cdr.encode_joint_state(7 * dt, "", JOINT_NAMES, [np.nan] * 6, (), ()), {})
    assert node.sup.last_ns == dt  # not the awaited period: only dropped
    node.loop.close()
    node.node.destroy_node()


def test_realtime_impedance_holds_the_reference_on_a_stale_wrench_and_resumes_where_it_stopped(ros_context):
    from sensor_msgs.msg import JointState

    from kiro_hydraulic.nodes.impedance_node import ImpedanceNode

    node = ImpedanceNode(["--ros-args", "-p", "graph.mode:=realtime"])
    dt, q0 = node.dt_ns, node.q0
    node.clock_ns = lambda: 10**12  # no /clock here: a clock far ahead of every stamp (time sanity not tested)
    refs, diags = [], []
    node.pub[T.JOINT_REFERENCE].publish = lambda buf: refs.append(deserialize_message(buf, JointState))
    node.publish_diag = lambda statuses: diags.extend(statuses)

    def joints(k):  # one sample per pass of the wait set (realtime steps after a pass: after_pass)
        node.on_joint_states(cdr.encode_joint_state(k * dt, "", JOINT_NAMES, q0, (), np.zeros(6)), {})
        node.after_pass()

    def wrench(k):
        node.on_wrench(cdr.encode_wrench_stamped(k * dt, "base_link", np.zeros(3), np.zeros(3)), {})
        node.after_pass()

    for k in range(100):
        joints(k)
        wrench(k)
    x_d_before = node.outer.state.x_desired.copy()
    n_before = len(refs)
    for k in range(100, 200):  # the F/T sensor stops: 100 ms without a wrench
        joints(k)
    held = refs[n_before:]
    timeout_steps = int(round(node.inputs.input_timeout_ns / dt))
    assert len(held) == 200 - (99 + timeout_steps + 1), len(held)  # from the first period beyond the timeout
    assert all(np.array_equal(r.position, refs[n_before - 1].position) and not np.any(r.velocity)
               and not np.any(r.effort) for r in held)
    assert [r.header.stamp.nanosec for r in held] == [(k + 1) * dt for k in range(200 - len(held), 200)]
    assert [(lv, name) for lv, name, *_ in diags if "stale" in name] == [(1, "kiro_impedance: stale input")]
    assert node.guard.counts.get("wrench: stale") == 1
    for k in range(200, 203):  # back: the outer loop resumes with its task time paused over the gap
        joints(k)
        wrench(k)
    v_d = np.asarray(node.cfg["task.x_desired_velocity_mm_s"]) * 1e-3
    x_d_expected = x_d_before + 3 * v_d * dt * 1e-9
    assert np.allclose(node.outer.state.x_desired, x_d_expected, atol=1e-12), (node.sup.paused_ns, diags[-1])
    assert diags[-1][0] == 0 and "paused 0.100 s" in diags[-1][2], diags[-1]
    assert len(refs) == len([r for r in refs if np.isfinite(r.position).all()])
    node.loop.close()
    node.node.destroy_node()


def test_realtime_impedance_holds_every_faulty_period_even_when_the_fault_ended_first_and_is_never_stale(
        ros_context):
    """A sensor fault's periods are holds (zero velocity and acceleration) however the two topics' samples
    interleave: in realtime the wrench of a faulty period can arrive after the next, plausible, joint_states
    has already ended the fault. A faulty stream is alive, not stale: no stale-input WARN while it lasts."""
    from sensor_msgs.msg import JointState

    from kiro_hydraulic.nodes.impedance_node import ImpedanceNode

    node = ImpedanceNode(["--ros-args", "-p", "graph.mode:=realtime"])
    dt, q0 = node.dt_ns, node.q0
    node.clock_ns = lambda: 10**12
    refs, diags = [], []
    node.pub[T.JOINT_REFERENCE].publish = lambda buf: refs.append(deserialize_message(buf, JointState))
    node.publish_diag = lambda statuses: diags.extend(statuses)

    def joints(k, off=0.0):  # one sample per pass of the wait set (realtime steps after a pass: after_pass)
        node.on_joint_states(cdr.encode_joint_state(k * dt, "", JOINT_NAMES, q0 + off, (), np.zeros(6)), {})
        node.after_pass()

    def wrench(k, f=0.0):
        node.on_wrench(cdr.encode_wrench_stamped(k * dt, "base_link", (f, 0.0, 0.0), np.zeros(3)), {})
        node.after_pass()

    for k in range(100):
        joints(k)
        wrench(k)
    for k in range(100, 189):  # encoders +30 deg for 89 ms (beyond the 50 ms stale timeout), each after its wrench
        wrench(k)
        joints(k, 0.5236)
    joints(189, 0.5236)  # the last faulty period's wrench comes after the next, plausible, joint_states
    joints(190)
    wrench(189)
    wrench(190)
    clear = round(float(node.cfg["sensors.fault_clear_s"]) * 1e9 / dt)  # plausible periods the fault still holds
    for k in range(191, 191 + clear + 5):
        joints(k)
        wrench(k)
    by_stamp = {r.header.stamp.sec * 10**9 + r.header.stamp.nanosec: r for r in refs}
    for k in range(100, 190 + clear):  # the reference for period k is stamped k + 1
        r = by_stamp[(k + 1) * dt]
        assert not np.any(r.velocity) and not np.any(r.effort), (k, r.velocity)
    again = by_stamp[(191 + clear) * dt]  # the fault ended at 190 + clear: running again
    assert np.any(again.velocity) or np.any(again.effort)
    assert not [d for d in diags if "stale" in d[1]], [d[:3] for d in diags if "stale" in d[1]]
    counts = node.guard.counts
    assert counts.get("joint_states: angle beyond joint limit", 0) + counts.get(
        "joint_states: angle jump beyond joint rate limit", 0) == 90, counts
    node.loop.close()
    node.node.destroy_node()


@pytest.mark.graph  # in-process nodes: an rclpy context
@pytest.mark.parametrize("cpu_budget", [1e6, 0.0])
def test_realtime_impedance_steps_a_backlog_once_over_its_gap_not_period_by_period(ros_context, monkeypatch,
                                                                                   cpu_budget):
    """After a stall 30 periods of both inputs are queued: one pass takes them all and the node publishes one
    reference, for the newest period; the 29 before it are stepped over at dt with the newest inputs held, as far
    as the CPU budget of a step-over allows (runtime/impedance.py STEP_OVER_CPU), and the rest pause the task time: so
    the desired trajectory has advanced by the periods stepped, and stepped + paused = 29. With no budget limit
    all 29 are stepped over (the task time is not paused); with none at all, all 29 pause it."""
    from sensor_msgs.msg import JointState

    from kiro_hydraulic.nodes.impedance_node import ImpedanceNode
    from kiro_hydraulic.runtime import impedance

    monkeypatch.setattr(impedance, "STEP_OVER_CPU", cpu_budget)
    node = ImpedanceNode(["--ros-args", "-p", "graph.mode:=realtime"])
    dt, q0 = node.dt_ns, node.q0
    node.clock_ns = lambda: 10**12
    refs = []
    node.pub[T.JOINT_REFERENCE].publish = lambda buf: refs.append(deserialize_message(buf, JointState))
    node.publish_diag = lambda statuses: None

    def take(ks):  # the samples of one pass
        for k in ks:
            node.on_joint_states(cdr.encode_joint_state(k * dt, "", JOINT_NAMES, q0, (), np.zeros(6)), {})
        for k in ks:
            node.on_wrench(cdr.encode_wrench_stamped(k * dt, "base_link", np.zeros(3), np.zeros(3)), {})
        node.after_pass()

    for k in range(20):
        take([k])
    x_d0, n0 = node.outer.state.x_desired.copy(), len(refs)
    take(range(20, 50))
    assert len(refs) == n0 + 1 and refs[-1].header.stamp.nanosec == 50 * dt  # one reference, for period 49 + 1
    v_d = np.asarray(node.cfg["task.x_desired_velocity_mm_s"]) * 1e-3
    want = 29 if cpu_budget > 1 else 0
    assert node.stepped_over == want and node.sup.paused_ns == (29 - want) * dt
    assert np.allclose(node.outer.state.x_desired, x_d0 + (1 + want) * v_d * dt * 1e-9, atol=1e-12)
    assert node.guard.counts.get("joint_states: periods stepped over", 0) == want
    assert node.guard.counts.get("joint_states: periods paused (not stepped over)", 0) == 29 - want
    node.loop.close()
    node.node.destroy_node()


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-v"]))
