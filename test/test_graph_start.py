"""Starting nodes by hand: the recorder answers `ros2 param get` and takes its run metadata from the
graph's parameters; a node started without its graph says, every few seconds, what it waits for; no node
steps before the status readers are up."""

from __future__ import annotations

import signal
import time

import pytest
from rcl_interfaces.srv import GetParameters
from rclpy.executors import SingleThreadedExecutor
from ros_procs import call_service, node_args, ros_env, start, stop

from kiro_hydraulic import topics as T
from kiro_hydraulic.bag import read_metadata
from kiro_hydraulic.launcher.observer import GraphObserver
from kiro_hydraulic.launcher.processes import MODULES
from kiro_hydraulic.nodes.join import GRAPH_NODES, PEERS, WAIT_REPORT_S

pytestmark = pytest.mark.graph  # starts node processes


def _context(domain: int):
    import rclpy
    from rclpy.node import Node

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    return rclpy, ctx, Node("kiro_test_client", context=ctx, start_parameter_services=False)


def test_recorder_serves_its_parameters_and_records_the_graph_metadata(tmp_path):
    env = ros_env()
    bag = tmp_path / "rec.mcap"
    rec = start(node_args("kiro_hydraulic.nodes.recorder_node", {
        "bag_path": str(bag), "topics": "[wrench]", "scenario.name": "rippled_wall",
        "controller.variant": "conventional", "scenario.duration_s": "3.5"}), env)
    rclpy, ctx, node = _context(int(env["ROS_DOMAIN_ID"]))
    try:
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        try:  # the recorder answers from its take loop (< 0.1 s when idle)
            answer = call_service(node, ex, GetParameters, "/kiro_recorder/get_parameters",
                                  GetParameters.Request(names=["bag_path", "scenario.name"]), timeout=60)
        finally:
            ex.shutdown()
        values = [v.string_value for v in answer.values]
        assert values == [str(bag), "rippled_wall"]
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    rc, _out, err = stop(rec, signal.SIGINT)
    assert rc == 0, err
    meta = read_metadata(bag, "kiro_run")
    assert (meta["scenario"], meta["controller"]) == ("rippled_wall", "conventional")
    assert meta["contact_loss_time_s"] == "7.62" and "duration_s: 3.5" in meta["config_yaml"]


def test_plant_alone_says_what_it_waits_for_on_diagnostics():
    env = ros_env()
    rclpy, ctx, node = _context(int(env["ROS_DOMAIN_ID"]))
    from diagnostic_msgs.msg import DiagnosticArray

    seen: list[tuple[float, int, str]] = []
    node.create_subscription(DiagnosticArray, T.DIAGNOSTICS, lambda m: seen.extend(
        (time.monotonic(), s.level[0] if isinstance(s.level, bytes) else s.level, s.message)
        for s in m.status if s.name == "kiro_plant: graph"), 100)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    plant = start(node_args("kiro_hydraulic.nodes.plant_node", {}), env)
    try:
        deadline = time.monotonic() + 120 + 3 * WAIT_REPORT_S
        while len([s for s in seen if s[1] == 1]) < 2 and time.monotonic() < deadline and plant.poll() is None:
            ex.spin_once(timeout_sec=0.1)
    finally:
        rc, _out, err = stop(plant, signal.SIGINT)
        ex.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    warns = [s for s in seen if s[1] == 1]
    assert len(warns) >= 2, (seen, err[-2000:])
    assert "readers of /joint_states: 0 of 3 (kiro_estimator, kiro_controller, kiro_impedance)" in warns[0][2]
    assert "a publisher of /valve_command" in warns[0][2] and "'graph: ready'" in warns[0][2]
    assert warns[1][0] - warns[0][0] >= 0.8 * WAIT_REPORT_S  # repeated, not a flood
    assert "waiting for readers of /joint_states" in err  # and as a WARN in the log


def test_no_node_steps_before_the_status_readers_are_up_and_each_final_timing_reaches_them():
    """``graph.status_readers`` names a reader of /diagnostics that is not up: every node says it waits for it
    and the plant does not step. Once it is up the run goes, and each node's final timing reaches it (that is
    how kiro run, a status reader of every run, gets the timing it reports)."""
    env = ros_env()
    domain = int(env["ROS_DOMAIN_ID"])
    late_name = "kiro_late_reader"
    params = {"graph.status_readers": late_name, "scenario.duration_s": "0.2"}
    procs = {name: start(node_args(MODULES[name], params), env) for name in GRAPH_NODES}
    watcher = GraphObserver(domain, "kiro_status_test")
    late = None
    try:
        waits = f"readers of /diagnostics: {late_name} (graph.status_readers)"
        assert watcher.wait(lambda: all(waits in watcher.waiting.get(n, "") for n in GRAPH_NODES), 180), \
            watcher.waiting
        watcher.spin(0.1)
        assert watcher.stepping_at is None and procs[T.PLANT].poll() is None
        late = GraphObserver(domain, late_name)
        assert late.wait(lambda: T.PLANT in late.timing, 120), late.statuses.keys()
        assert procs[T.PLANT].wait(timeout=60) == 0
        for name in PEERS:  # the others run until stopped, and then send their final timing
            procs[name].send_signal(signal.SIGINT)
        assert late.wait(lambda: set(GRAPH_NODES) <= set(late.timing), 60), sorted(late.timing)
        assert all(late.timing[n]["cycles"] == 201 for n in GRAPH_NODES), late.timing
        codes = {name: proc.wait(timeout=60) for name, proc in procs.items()}
        assert set(codes.values()) == {0}, codes
    finally:
        watcher.close()
        if late is not None:
            late.close()
        for proc in procs.values():
            stop(proc, signal.SIGINT)
