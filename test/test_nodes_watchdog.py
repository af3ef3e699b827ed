"""A node dies mid-contact: the valve watchdog keeps the arm in place when it is the controller, the
controller bridges a dead estimator (docs/decisions/0005-lockstep-watchdog.md).

* Node graph (real processes, lockstep): the controller is SIGKILLed at sim time 3.0 s of case 1, in
  steady contact. The plant's lockstep watchdog (``graph.lockstep_cmd_timeout_s``) centres the
  valves, says so with an ERROR on /diagnostics (in the bag), and steps on; over the next simulated
  second the tool moves ≤ 5 mm. Without the watchdog the lockstep plant waits forever for the dead
  controller's command: the run never ends and the test fails.
* Node graph, lockstep: the controller (or the impedance node) is SIGKILLed at 3.0 s and started again
  once the watchdog has tripped. The first commands after that start the plant's resume: sim time
  stands still until the command stamped with the current period arrives, then the valves are
  enabled again (``valves_enabled``: true, false, true; OK on /diagnostics). The impedance node
  held the measured pose while the valves were disabled, so the resume is gentle: no force peak,
  the tool follows its reference, the task time did not run on, and the contact force returns to
  F_d with the tank re-armed. A restarted impedance node starts from the measured pose at the
  current sim time (it cannot know the pause: x_d has moved on). The restarted node's first status
  ("joined a running graph") and every output from its first period on are in the bag: a node takes no
  input before the recorder has matched its writers (``NodeAdapter.wait_for_extra_readers``).
* In-process, same plant and same instant: holding the last command instead (what an amplifier
  without a watchdog does) moves the tool more than 5 mm in that second — the protection is what
  keeps it within the bound.

* Node graph, lockstep: the estimator is SIGKILLed at sim time 3.0 s and started again. The
  controller waits ``graph.estimate_fallback_s`` for the missing estimate, then runs on
  backward-difference velocity (WARN), and takes the restarted estimator's output again (OK); the
  plant's watchdog never trips, every valve command is finite and within saturation, the contact
  holds, and at the end the tool is where the undisturbed in-process run has it; the restarted
  estimator's outputs are in the bag from its first period on.

Leakage: the watchdog tests use new-seal internal leakage (1e-14 m³/(s·Pa), ~6 mL/min at 100 bar). With the
package's worn-seal default (2e-13) the single-rod cylinders creep with centred valves until their
chamber pressures equalise, ≈ 13 mm in the first second (docs/safety.md); that is the
plant's physics, not the watchdog's.

Transport: the tests that start a killed node again run on ``--transport udp`` (RESTART_TRANSPORT).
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
from kiro_hydraulic.bag.msgdefs import message_class
from kiro_hydraulic.config import load_config
from kiro_hydraulic.launcher.domain import claim_domain, graph_env
from kiro_hydraulic.launcher.observer import GraphObserver
from kiro_hydraulic.launcher.processes import MODULES, NODES, RECORDER_MODULE, start, stop
from kiro_hydraulic.launcher.run import graph_overrides, run_graph
from kiro_hydraulic.nodes.qos import CLOCK_QOS
from kiro_hydraulic.sim.engine import Engine

pytestmark = pytest.mark.graph  # starts ROS node processes

NEW_SEALS = {"hydraulics.leakage_m3_per_s_pa": [1.0e-14] * 6}
KILL_AT_S = 3.0
RESTART_TRANSPORT = "udp"
"""A restart after a SIGKILL runs on UDP alone, as a deployment that restarts nodes must (decision 0017):
on Fast DDS's shared memory the replacement can leave a live node deaf. A kill without a restart runs on
the default transport."""
AFTER_S = 1.0
BOUND_MM = 5.0
WATCHDOG = "kiro_plant: valve watchdog"  # the plant's status; ERROR "no command newer than ..." on a trip
ESTIMATE = "kiro_controller: estimate"  # the controller's status; WARN "... backward-difference velocity" without


def _config():
    over = {**NEW_SEALS, "scenario.duration_s": KILL_AT_S + AFTER_S + 0.5, "graph.lockstep_cmd_timeout_s": 1.0,
            "graph.estimate_fallback_s": 0.5}
    return load_config("step_wall", overrides=graph_overrides(over, "tank", "lockstep", recorded=True))


def _decode(schema: str, buf: bytes):
    return deserialize_message(buf, message_class(schema))


def _stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _wait_for_sim_time(domain: int, t_s: float, timeout_s: float, alive) -> float:
    """Block until /clock of ``domain`` reaches ``t_s`` [s]; the sim time reached."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = Node("watchdog_test_clock", context=ctx, start_parameter_services=False)
    seen = {"t": -1.0}
    node.create_subscription(message_class("rosgraph_msgs/msg/Clock"), T.CLOCK,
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
def _graph(tmp_path, cfg, bag, transport: str = "shm"):
    """The four nodes and the recorder (writing ``bag``) on a domain of their own, as `kiro run` starts
    them (on ``transport``), and kiro run's observer of /diagnostics; yields (domain, env, params file,
    processes, observer); every process is stopped on exit, recorder last."""
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump(cfg.as_params_tree(), sort_keys=False))
    rec_params = tmp_path / "recorder.yaml"
    rec_params.write_text(yaml.safe_dump({"kiro_recorder": {"ros__parameters": {
        "bag_path": str(bag), "use_sim_time": True}}}))
    procs = {}
    with claim_domain() as domain:
        env = graph_env(domain, transport)
        observer = GraphObserver(domain)
        try:
            procs["kiro_recorder"] = start(RECORDER_MODULE, ["--params-file", str(params), "--params-file",
                                                             str(rec_params)], env,
                                           tmp_path / "kiro_recorder.log")
            for name in NODES:
                procs[name] = start(MODULES[name], ["--params-file", str(params)], env, tmp_path / f"{name}.log")
            yield domain, env, params, procs, observer
        finally:
            stop({n: p for n, p in procs.items() if n != "kiro_recorder"})
            stop(procs)
            observer.close()


def _log_time_s(bag, topic: str, text: bytes | str) -> float:
    """The log time [s] of the first message on ``topic`` whose bytes hold ``text``."""
    from mcap.reader import make_reader

    needle = text.encode() if isinstance(text, str) else text
    with open(bag, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(log_time_order=True):
            if channel.topic == topic and needle in message.data:
                return message.log_time * 1e-9
    raise AssertionError(f"no {text!r} on {topic}")


def _last_periods_out(observer, procs) -> bool:
    """Wait until every node still running has published its outputs of the last period (they go on after
    the plant's exit): its "run complete" status on /diagnostics."""
    return observer.wait_done([n for n, p in procs.items() if n in NODES and p.poll() is None], 30)


def _all_alive(procs):
    return lambda: all(p.poll() is None for p in procs.values())


@pytest.mark.timeout(240)
def test_controller_killed_mid_contact_valves_centred_tool_moves_at_most_5_mm(tmp_path):
    cfg = _config()
    bag = tmp_path / "kill.mcap"
    with _graph(tmp_path, cfg, bag) as (domain, _env, _params, procs, observer):
        t_kill = _wait_for_sim_time(domain, KILL_AT_S, 150, _all_alive(procs))
        procs["kiro_controller"].kill()
        procs["kiro_controller"].wait()
        plant = procs["kiro_plant"]
        plant.wait(timeout=60)  # the run ends only because the watchdog lets the plant step on
        assert plant.returncode == 0, (tmp_path / "kiro_plant.log").read_text()[-3000:]
        assert _last_periods_out(observer, procs), observer.done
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


OUTPUT = {"kiro_estimator": (T.ESTIMATED, "sensor_msgs/msg/JointState"),
          "kiro_controller": (T.VALVE_COMMAND, "sensor_msgs/msg/JointState"),
          "kiro_impedance": (T.EE_POSE_DESIRED, "geometry_msgs/msg/PoseStamped")}


def _restarted_output_recorded_from_its_first_period(msgs, diags, node: str, after_ns: int, dt_ns: int) -> int:
    """The restarted ``node``'s "joined a running graph" status and every output it sent from its first
    period on are in the bag (it takes no input before the recorder has matched its writers); returns
    that first period [ns]. The controller may skip periods when it catches up, so its outputs are only
    checked to begin there."""
    joined = [ns for ns, st in diags if st.name == f"{node}: graph" and st.message.startswith("joined a running")]
    assert len(joined) == 1, f"the restarted {node}'s first status is not in the bag"
    topic, schema = OUTPUT[node]
    stamps = sorted(s for s in (_stamp_ns(_decode(schema, b)) for b in msgs[topic]) if s > after_ns)
    assert stamps and stamps[0] == joined[0], (stamps[:3], joined)
    if node != "kiro_controller":
        gaps = [(a, b) for a, b in zip(stamps, stamps[1:], strict=False) if b - a != dt_ns]
        assert not gaps, f"{len(gaps)} gaps in the restarted {node}'s {topic}, first {gaps[0]}"
    return joined[0]


def _poses(msgs, topic):
    return {_stamp_ns(m): np.array([m.pose.position.x, m.pose.position.y, m.pose.position.z])
            for m in (_decode("geometry_msgs/msg/PoseStamped", b) for b in msgs[topic])}


@pytest.mark.timeout(300)
@pytest.mark.parametrize("node", ["kiro_controller", "kiro_impedance"])
def test_node_restarted_after_a_trip_valves_enabled_again_and_contact_recovers(tmp_path, node):
    duration = 10.0  # the plant steps on while the node restarts; valves enabled again at sim 4.1-6.3 s (measured),
    # and the checks below need 1.5 s of run after that
    over = {**NEW_SEALS, "scenario.duration_s": duration, "scenario.loss_time_s": 100.0,  # the wall stays
            "graph.lockstep_cmd_timeout_s": 1.0, "graph.estimate_fallback_s": 0.5}  # the defaults' 2:1
    cfg = load_config("step_wall", overrides=graph_overrides(over, "tank", "lockstep", recorded=True))
    bag = tmp_path / "resume.mcap"
    with _graph(tmp_path, cfg, bag, RESTART_TRANSPORT) as (domain, env, params, procs, observer):
        _wait_for_sim_time(domain, KILL_AT_S, 150, _all_alive(procs))
        procs[node].kill()
        procs[node].wait()
        tripped = observer.wait(lambda: observer.statuses.get(WATCHDOG, ("",))[0].startswith("no command"), 30)
        assert tripped, f"the plant's valve watchdog did not trip: {observer.statuses.get(WATCHDOG)}"
        procs[node] = start(MODULES[node], ["--params-file", str(params)], env, tmp_path / f"{node}.restarted.log")
        plant = procs["kiro_plant"]
        plant.wait(timeout=200)
        assert plant.returncode == 0, (tmp_path / "kiro_plant.log").read_text()[-3000:]
        assert _last_periods_out(observer, procs), observer.done

    msgs = bag_messages(bag)
    enabled = [_decode("std_msgs/msg/Bool", b).data for b in msgs[T.VALVES_ENABLED]]
    # true, false (the kill), true (the restart); a later stall of > 1 s on a loaded host may add a trip and
    # its resume, which the sequence must also close
    assert enabled[:3] == [True, False, True] and enabled[-1] and len(enabled) % 2 == 1, enabled
    assert all(a != b for a, b in zip(enabled, enabled[1:], strict=False)), enabled
    diags = [(_stamp_ns(m), st) for m in (_decode("diagnostic_msgs/msg/DiagnosticArray", b)
                                            for b in msgs[T.DIAGNOSTICS]) for st in m.status]
    wd = [(ns, st.message) for ns, st in diags if st.name == "kiro_plant: valve watchdog"]
    assert len(wd) == len(enabled) - 1, wd
    assert "valves centred and disabled" in wd[0][1] and "valves enabled" in wd[1][1], wd
    trip_ns, resume_ns = wd[0][0], wd[1][0]
    join_ns = _restarted_output_recorded_from_its_first_period(msgs, diags, node, trip_ns,
                                                               int(round(float(cfg["plant.dt_s"]) * 1e9)))
    assert trip_ns < join_ns <= resume_ns, (trip_ns, join_ns, resume_ns)
    imp = [st.message for _, st in diags if st.name == "kiro_impedance: valves"]
    # a restarted impedance node may discover valves_enabled only once it is true again (it holds until then)
    assert imp[-1].startswith("valves enabled") and (imp[0].startswith("valves disabled") or node == "kiro_impedance")
    assert len(imp) in (len(enabled) - 1, len(enabled) - 2 if node == "kiro_impedance" else -1), imp

    u = np.array([_decode("sensor_msgs/msg/JointState", b).effort for b in msgs[T.VALVE_COMMAND]])
    limit = float(cfg["hydraulics.valve_voltage_limit_v"])
    assert np.isfinite(u).all() and np.abs(u).max() <= limit
    x, x_cmd, x_des = (_poses(msgs, t) for t in (T.EE_POSE, T.EE_POSE_COMMANDED, T.EE_POSE_DESIRED))
    fx = {_stamp_ns(m): m.wrench.force.x for m in (_decode("geometry_msgs/msg/WrenchStamped", b)
                                                    for b in msgs[T.WRENCH])}
    fd = float(cfg["task.force_desired_n"][0])
    after = [ns for ns in sorted(fx) if resume_ns <= ns <= resume_ns + 1_000_000_000 and ns in x_cmd]
    assert len(after) > 900, "the run must go on for a second after the resume"
    peak = max(fx[ns] for ns in after)
    lag_mm = max(np.abs(x_cmd[ns] - x[ns]).max() for ns in after) * 1e3
    jump_mm = np.abs(x_des[after[0]] - x_des[max(ns for ns in x_des if ns <= trip_ns)]).max() * 1e3
    end = max(fx)
    f_end = np.mean([fx[ns] for ns in fx if ns > end - 500_000_000])
    tank = [_decode("std_msgs/msg/Float64MultiArray", b).data for b in msgs[T.TANK_STATE]]
    print(f"trip at {trip_ns * 1e-9:.3f} s, valves enabled at {resume_ns * 1e-9:.3f} s; in the second after: "
          f"peak F_x {peak:.1f} N, tracking error <= {lag_mm:.1f} mm; x_d moved {jump_mm:.2f} mm over the trip; "
          f"F_x over the last 0.5 s {f_end:.1f} N")
    assert trip_ns < resume_ns < end - 1_500_000_000
    assert peak < 1.5 * fd
    assert lag_mm < 15.0  # test_trip_resume.py: ~11 mm as the load pressure lost to leakage is rebuilt
    if node == "kiro_controller":  # a restarted impedance node goes on at the current sim time
        assert jump_mm < 1.0, "the task time stands still while the valves are disabled"
    assert abs(f_end - fd) < 5.0 and tank[-1][6] == 1.0, "contact force back at F_d, the tank re-armed"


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
    duration = 8.0  # the plant steps on while the estimator restarts; back at sim 3.5-4.7 s (measured), and the
    # checks below need 1 s of run after that
    over = {"scenario.duration_s": duration, "scenario.loss_time_s": 100.0, "graph.estimate_fallback_s": 0.5}
    cfg = load_config("step_wall", overrides=graph_overrides(over, "tank", "lockstep", recorded=True))
    bag = tmp_path / "restart.mcap"
    with _graph(tmp_path, cfg, bag, RESTART_TRANSPORT) as (domain, env, params, procs, observer):
        _wait_for_sim_time(domain, KILL_AT_S, 150, _all_alive(procs))
        procs["kiro_estimator"].kill()
        procs["kiro_estimator"].wait()
        noticed = observer.wait(lambda: "backward-difference" in observer.statuses.get(ESTIMATE, ("",))[0], 30)
        assert noticed, f"the controller did not say it bridges: {observer.statuses.get(ESTIMATE)}"
        procs["kiro_estimator"] = start(MODULES["kiro_estimator"], ["--params-file", str(params)], env,
                                        tmp_path / "kiro_estimator.restarted.log")
        plant = procs["kiro_plant"]
        plant.wait(timeout=150)
        assert plant.returncode == 0, (tmp_path / "kiro_plant.log").read_text()[-3000:]
        assert _last_periods_out(observer, procs), observer.done

    msgs = bag_messages(bag)
    diags = [(_stamp_ns(m), st) for m in (_decode("diagnostic_msgs/msg/DiagnosticArray", b)
                                            for b in msgs[T.DIAGNOSTICS]) for st in m.status]
    assert not [st for _, st in diags if st.name == "kiro_plant: valve watchdog" and "centred" in st.message]
    est = [(ns, st.message) for ns, st in diags if st.name == "kiro_controller: estimate"]
    # a loaded machine may starve the estimator past the fallback timeout before or after the kill too, which
    # the controller bridges the same way: closed (fallback, return) pairs, one of them the kill's
    assert len(est) >= 2 and len(est) % 2 == 0, est
    assert all("backward-difference" in m for _, m in est[0::2]) and all("back at step" in m for _, m in est[1::2]), est
    fallback, back = next((f, b) for f, b in zip(est[0::2], est[1::2], strict=True)
                          if f[0] * 1e-9 >= KILL_AT_S - 0.01)
    t_fallback, t_back = fallback[0] * 1e-9, back[0] * 1e-9
    join_ns = _restarted_output_recorded_from_its_first_period(msgs, diags, "kiro_estimator", fallback[0],
                                                                int(round(float(cfg["plant.dt_s"]) * 1e9)))
    assert fallback[0] < join_ns <= back[0], (est, join_ns)
    assert KILL_AT_S - 0.01 <= t_fallback < t_back < duration - 1.0, (t_fallback, t_back)

    u = np.array([_decode("sensor_msgs/msg/JointState", b).effort for b in msgs[T.VALVE_COMMAND]])
    limit = float(cfg["hydraulics.valve_voltage_limit_v"])
    assert len(u) == int(duration * 1000) + 1 and np.isfinite(u).all() and np.abs(u).max() <= limit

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


@pytest.mark.timeout(300)
def test_realtime_controller_restarted_valves_disabled_then_enabled_by_its_fresh_commands(tmp_path):
    """Realtime: the trip at the kill outlasts ``graph.disable_after_s`` (valves_enabled false); the restarted
    controller's first fresh commands enable the valves again; every command stays finite and saturated."""
    kill_s, duration = 2.0, 11.0  # valves enabled again at sim 3.8-6.0 s (measured); a restart takes ~2-5 s wall
    # at the OS's scheduling: with real-time priority the restarted controller starts up at normal priority
    # beside the FIFO graph, so on a saturated machine its first commands come late (decision 0010,
    # "Restarts and start-up"); this test is about the watchdog's disable and re-enable, not the scheduling
    over = {**NEW_SEALS, "scenario.duration_s": duration, "scenario.loss_time_s": 100.0, "rt.enabled": False}
    cfg = load_config("step_wall", overrides=graph_overrides(over, "tank", "realtime", recorded=True))
    bag = tmp_path / "rt.mcap"
    result = run_graph(cfg, str(bag), tmp_path, inject=[("kill", "kiro_controller", kill_s),
                                                        ("start", "kiro_controller", kill_s + 0.2)],
                       transport=RESTART_TRANSPORT)
    assert result["returncodes"]["kiro_plant"] == 0, (tmp_path / "kiro_plant.log").read_text()[-3000:]
    msgs = bag_messages(bag)
    diags = [(_stamp_ns(m), st) for m in (_decode("diagnostic_msgs/msg/DiagnosticArray", b)
                                            for b in msgs[T.DIAGNOSTICS]) for st in m.status]
    wd = [(ns * 1e-9, st.message) for ns, st in diags if st.name == "kiro_plant: valve watchdog"]
    # the kill is timed in wall time; a realtime plant behind schedule is at an earlier sim time then: the
    # recorder's sim-time log time of kiro run's inject status (sent right after the kill) says which. The
    # trip comes disable_after_s after the last command, which may be stamped before that status arrives
    kill_sim_s = _log_time_s(bag, T.DIAGNOSTICS, "kill kiro_controller")
    disabled = [t for t, m in wd if "disabled" in m and t >= kill_sim_s - float(cfg["graph.disable_after_s"])]
    assert disabled, wd
    enabled_again = [t for t, m in wd if "valves enabled" in m and t > disabled[0]]
    assert enabled_again and enabled_again[0] < duration - 0.5, wd
    # (latched, keep_last 1: a slow reader may miss a transition; on this host trips longer than
    # disable_after_s also come from CPU starvation, so the sequence itself is not asserted)
    flags = [_decode("std_msgs/msg/Bool", b).data for b in msgs[T.VALVES_ENABLED]]
    assert flags[0] and not all(flags) and True in flags[flags.index(False):], flags
    assert result["timing"]["kiro_plant"]["valve_resumes"] >= 1
    u = np.array([_decode("sensor_msgs/msg/JointState", b).effort for b in msgs[T.VALVE_COMMAND]])
    assert np.isfinite(u).all() and np.abs(u).max() <= float(cfg["hydraulics.valve_voltage_limit_v"])
    print(f"realtime: controller killed at {kill_s} s (wall; sim {kill_sim_s:.3f} s), "
          f"valves disabled at {disabled[0]:.3f} s, enabled again at {enabled_again[0]:.3f} s "
          f"({len(flags)} valves_enabled messages)")
