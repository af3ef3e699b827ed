"""A node dies mid-contact: the valve watchdog keeps the arm in place when it is the controller, the
controller bridges a dead estimator (issue 7, items 1 and 2).

* Node graph (real processes, lockstep): the controller is SIGKILLed at sim time 3.0 s of case 1, in
  steady contact. The plant's lockstep watchdog (``graph.lockstep_cmd_timeout_s``) centres the
  valves, says so with an ERROR on /diagnostics (in the bag), and steps on; over the next simulated
  second the tool moves ≤ 5 mm. Without the watchdog the lockstep plant waits forever for the dead
  controller's command: the run never ends and the test fails.
* In-process, same plant and same instant: holding the last command instead (what an amplifier
  without a watchdog does) moves the tool more than 5 mm in that second — the protection is what
  keeps it within the bound.

* Node graph, lockstep: the estimator is SIGKILLed at sim time 3.0 s and started again. The
  controller waits ``graph.estimate_fallback_s`` for the missing estimate, then runs on
  backward-difference velocity (WARN), and takes the restarted estimator's output again (OK); the
  plant's watchdog never trips, every valve command is finite and within saturation, the contact
  holds, and at the end the tool is where the undisturbed in-process run has it.

Leakage: the watchdog tests use new-seal internal leakage (1e-14 m³/(s·Pa), ~6 mL/min at 100 bar). With the
package's worn-seal default (2e-13) the single-rod cylinders creep with centred valves until their
chamber pressures equalise, ≈ 13 mm in the first second (README, "Faults and safety"); that is the
plant's physics, not the watchdog's.
"""

from __future__ import annotations

import contextlib
import time

import numpy as np
import pytest
import rclpy
import yaml
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from test_nodes_lockstep import bag_messages

from kiro_hydraulic import topics as T
from kiro_hydraulic.cli.run import (
    MODULES,
    NODES,
    RECORDER_MODULE,
    claim_domain,
    graph_env,
    graph_overrides,
    start,
    stop,
)
from kiro_hydraulic.config import load_config
from kiro_hydraulic.nodes.common import CLOCK_QOS, _msg_class
from kiro_hydraulic.sim.engine import Engine

NEW_SEALS = {"hydraulics.leakage_m3_per_s_pa": [1.0e-14] * 6}
KILL_AT_S = 3.0
AFTER_S = 1.0
BOUND_MM = 5.0


def _config():
    over = {**NEW_SEALS, "scenario.duration_s": KILL_AT_S + AFTER_S + 0.5, "graph.lockstep_cmd_timeout_s": 1.0}
    return load_config("step_wall", overrides=graph_overrides(over, "tank", "lockstep", recorded=True))


def _decode(schema: str, buf: bytes):
    return deserialize_message(buf, _msg_class(schema))


def _stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _wait_for_sim_time(domain: int, t_s: float, timeout_s: float, alive) -> float:
    """Block until /clock of ``domain`` reaches ``t_s`` [s]; the sim time reached."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = Node("watchdog_test_clock", context=ctx, start_parameter_services=False)
    seen = {"t": -1.0}
    node.create_subscription(_msg_class("rosgraph_msgs/msg/Clock"), T.CLOCK,
                             lambda m: seen.__setitem__("t", m.clock.sec + m.clock.nanosec * 1e-9), CLOCK_QOS)
    ex = rclpy.executors.SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    deadline = time.monotonic() + timeout_s
    try:
        while seen["t"] < t_s:
            assert time.monotonic() < deadline, f"sim time {seen['t']:.3f} s < {t_s} s after {timeout_s} s"
            assert alive(), "a node exited before the kill"
            ex.spin_once(timeout_sec=0.05)
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    return seen["t"]


@contextlib.contextmanager
def _graph(tmp_path, cfg, bag):
    """The four nodes and the recorder (writing ``bag``) on a domain of their own, as `kiro run` starts
    them; yields (domain, env, params file, processes); every process is stopped on exit, recorder last."""
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump(cfg.as_params_tree(), sort_keys=False))
    rec_params = tmp_path / "recorder.yaml"
    rec_params.write_text(yaml.safe_dump({"kiro_recorder": {"ros__parameters": {
        "bag_path": str(bag), "use_sim_time": True}}}))
    procs = {}
    with claim_domain() as domain:
        env = graph_env(domain)
        try:
            procs["kiro_recorder"] = start(RECORDER_MODULE, ["--params-file", str(rec_params)], env,
                                           tmp_path / "kiro_recorder.log")
            for name in NODES:
                procs[name] = start(MODULES[name], ["--params-file", str(params)], env, tmp_path / f"{name}.log")
            yield domain, env, params, procs
        finally:
            stop({n: p for n, p in procs.items() if n != "kiro_recorder"})
            stop(procs)


def _all_alive(procs):
    return lambda: all(p.poll() is None for p in procs.values())


@pytest.mark.timeout(240)
def test_controller_killed_mid_contact_valves_centred_tool_moves_at_most_5_mm(tmp_path):
    cfg = _config()
    bag = tmp_path / "kill.mcap"
    with _graph(tmp_path, cfg, bag) as (domain, _env, _params, procs):
        t_kill = _wait_for_sim_time(domain, KILL_AT_S, 150, _all_alive(procs))
        procs["kiro_controller"].kill()
        procs["kiro_controller"].wait()
        plant = procs["kiro_plant"]
        plant.wait(timeout=60)  # the run ends only because the watchdog lets the plant step on
        assert plant.returncode == 0, (tmp_path / "kiro_plant.log").read_text()[-3000:]
        time.sleep(0.5)
    plant_log = (tmp_path / "kiro_plant.log").read_text()
    assert "valve watchdog: no command for step" in plant_log, plant_log[-3000:]

    msgs = bag_messages(bag)
    diags = (_decode("diagnostic_msgs/msg/DiagnosticArray", b) for b in msgs[T.DIAGNOSTICS])
    trips = [(_stamp_ns(m), st) for m in diags for st in m.status if st.name == "kiro_plant: valve watchdog"]
    assert trips, "no valve watchdog status in the bag"
    level = trips[0][1].level
    assert (level[0] if isinstance(level, bytes) else level) == 2 and "valves centred" in trips[0][1].message
    trip_ns = trips[0][0]
    assert abs(trip_ns * 1e-9 - t_kill) < 0.2, (trip_ns, t_kill)  # the trip is at the kill, not later

    poses = {_stamp_ns(m): np.array([m.pose.position.x, m.pose.position.y, m.pose.position.z])
             for m in (_decode("geometry_msgs/msg/PoseStamped", b) for b in msgs[T.EE_POSE])}
    wrench = {_stamp_ns(m): m.wrench.force.x for m in (_decode("geometry_msgs/msg/WrenchStamped", b)
                                                        for b in msgs[T.WRENCH])}
    fd = float(cfg["task.force_desired_n"][0])
    assert wrench[trip_ns] > 0.5 * fd, f"not in contact at the trip: F_x = {wrench[trip_ns]:.1f} N"
    window = [ns for ns in poses if trip_ns <= ns <= trip_ns + int(AFTER_S * 1e9)]
    assert len(window) == int(AFTER_S * 1000) + 1, len(window)  # the plant stepped through the whole second
    moved_mm = max(np.linalg.norm(poses[ns] - poses[trip_ns]) for ns in window) * 1e3
    print(f"controller killed at sim {t_kill:.3f} s, trip at {trip_ns * 1e-9:.3f} s, F_x {wrench[trip_ns]:.1f} N, "
          f"tool moved {moved_mm:.2f} mm in the next {AFTER_S} s")
    assert moved_mm <= BOUND_MM, moved_mm


def test_holding_the_last_command_instead_moves_the_tool_beyond_5_mm():
    """The same instant in-process: valves centred vs the last command held, one second each."""
    cfg = load_config("step_wall", overrides={**NEW_SEALS, "scenario.duration_s": KILL_AT_S})
    eng = Engine(cfg, "tank")
    eng.run()
    plant = eng.plant
    u_last = eng.trace.valve[-1].copy()
    y_kill, k_kill = plant.y.copy(), plant.k
    moved = {}
    for name, u in (("centred", np.zeros(6)), ("held", u_last)):
        plant.reset(y_kill)
        plant.k = k_kill  # the wall's time line
        x0 = plant.measure().tool_position
        moved[name] = max(np.linalg.norm(plant.step(u).tool_position - x0) for _ in range(int(AFTER_S * 1000))) * 1e3
    print(f"one second after sim {KILL_AT_S} s: tool moved {moved['centred']:.2f} mm (valves centred), "
          f"{moved['held']:.2f} mm (last command held)")
    assert moved["centred"] <= BOUND_MM < moved["held"], moved



@pytest.mark.timeout(300)
def test_estimator_killed_and_restarted_mid_contact_controller_bridges_and_tracking_recovers(tmp_path):
    over = {"scenario.duration_s": 6.0, "graph.estimate_fallback_s": 0.5}
    cfg = load_config("step_wall", overrides=graph_overrides(over, "tank", "lockstep", recorded=True))
    bag = tmp_path / "restart.mcap"
    with _graph(tmp_path, cfg, bag) as (domain, env, params, procs):
        _wait_for_sim_time(domain, KILL_AT_S, 150, _all_alive(procs))
        procs["kiro_estimator"].kill()
        procs["kiro_estimator"].wait()
        time.sleep(1.0)
        procs["kiro_estimator"] = start(MODULES["kiro_estimator"], ["--params-file", str(params)], env,
                                        tmp_path / "kiro_estimator.restarted.log")
        plant = procs["kiro_plant"]
        plant.wait(timeout=150)
        assert plant.returncode == 0, (tmp_path / "kiro_plant.log").read_text()[-3000:]
        time.sleep(0.5)

    msgs = bag_messages(bag)
    diags = [(_stamp_ns(m), st) for m in (_decode("diagnostic_msgs/msg/DiagnosticArray", b)
                                            for b in msgs[T.DIAGNOSTICS]) for st in m.status]
    assert not [st for _, st in diags if st.name == "kiro_plant: valve watchdog" and "centred" in st.message]
    est = [(ns, st.message) for ns, st in diags if st.name == "kiro_controller: estimate"]
    assert len(est) == 2 and "backward-difference" in est[0][1] and "back at step" in est[1][1], est
    t_fallback, t_back = est[0][0] * 1e-9, est[1][0] * 1e-9
    assert KILL_AT_S - 0.01 <= t_fallback < t_back < 5.0, (t_fallback, t_back)

    u = np.array([_decode("std_msgs/msg/Float64MultiArray", b).data for b in msgs[T.VALVE_COMMAND]])
    limit = float(cfg["hydraulics.valve_voltage_limit_v"])
    assert len(u) == int(6.0 * 1000) + 1 and np.isfinite(u).all() and np.abs(u).max() <= limit

    poses = {_stamp_ns(m): np.array([m.pose.position.x, m.pose.position.y, m.pose.position.z])
             for m in (_decode("geometry_msgs/msg/PoseStamped", b) for b in msgs[T.EE_POSE])}
    fx = {_stamp_ns(m): m.wrench.force.x for m in (_decode("geometry_msgs/msg/WrenchStamped", b)
                                                    for b in msgs[T.WRENCH])}
    after = [ns for ns in fx if ns >= KILL_AT_S * 1e9]
    fd = float(cfg["task.force_desired_n"][0])
    assert min(fx[ns] for ns in after) > 0.5 * fd, "contact lost while the estimator was away"

    tr, _ = Engine(cfg, "tank").run()  # the undisturbed run
    end = max(poses)
    k_end = int(round(end / 1e6))
    moved_mm = np.linalg.norm(poses[end] - tr.x[k_end]) * 1e3
    df = abs(fx[end] - tr.wrench[k_end, 0])
    print(f"estimate missing at {t_fallback:.3f} s, back at {t_back:.3f} s; at {end * 1e-9:.3f} s the tool is "
          f"{moved_mm:.3f} mm from the undisturbed run, F_x {fx[end]:.2f} N vs {tr.wrench[k_end, 0]:.2f} N")
    assert moved_mm <= 1.0 and df <= 5.0, (moved_mm, df)
