"""kiro replay: the sensor topics of a golden bag, replayed with --clock into fresh kiro_estimator and
kiro_impedance processes, reproduce the outputs recorded in the bag.

Tolerances: the nodes run the same code on the same inputs as the engine that wrote the bag, so the
outputs agree to floating-point noise; the test allows 1e-9 rad on estimates and 1e-6 m / 1e-6 J on
poses and tank energy (JSON/YAML round trip of parameters), and the detection time must be equal to
the millisecond. Also: bad input gives one line and exit 2; --topics/--exclude/--remap/--rate.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np
import pytest
from ros_procs import ROOT, node_args, output, ros_env, start, stop, wait_until

from kiro_hydraulic.bag import read_messages, topic_counts
from kiro_hydraulic.bag.check import check
from kiro_hydraulic.bag.replay import open_bag, parse_remaps, qos_from_yaml, select_topics
from kiro_hydraulic.cli.main import main
from kiro_hydraulic.launcher.observer import GraphObserver
from kiro_hydraulic.sim.recording import METADATA_NAME, read_metadata

GOLDEN = ROOT / "bags" / "step_wall_tank_replay.mcap"
OUTPUTS = ["joint_states_estimated", "tank_state", "ee_pose_commanded", "joint_reference"]


def _by_stamp(bag, topic):
    """{header stamp or log time [ns]: values} for one topic (either name form)."""
    out = {}
    for _t, _s, log_ns, _p, m in read_messages(bag, topics=[topic, "/" + topic]):
        if hasattr(m, "header"):
            ns = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
        else:
            ns = log_ns
        if hasattr(m, "position") and hasattr(m, "velocity"):
            v = np.concatenate([m.position, m.velocity, m.effort])
        elif hasattr(m, "pose"):
            v = np.array([m.pose.position.x, m.pose.position.y, m.pose.position.z])
        else:
            v = np.array(m.data, dtype=float)
        out[ns] = v
    return out


def _detection_ns(tank: dict) -> int | None:
    det = [ns for ns, row in sorted(tank.items()) if row[2] < 0.5]  # beta
    return det[0] if det else None


@pytest.mark.graph
@pytest.mark.timeout(300)
def test_replayed_sensors_reproduce_estimator_and_impedance_outputs(tmp_path):
    env = ros_env()
    params = tmp_path / "params.yaml"
    params.write_text(read_metadata(GOLDEN, METADATA_NAME)["config_yaml"])
    out_bag = tmp_path / "out.mcap"
    # the nodes wait for the recorder (graph.extra_subscribers) to have matched every writer of theirs before
    # they take input, and say so ("taking input"); the replay starts after that
    recorded = OUTPUTS + ["ee_pose_desired", "/diagnostics"]
    # the replay's writer is kiro_replay, not the plant: the nodes are told to trust it (docs/decisions/0021)
    join = ["-p", "graph.extra_subscribers:=1", "-p", "graph.trusted_writers:=kiro_replay"]
    observer = GraphObserver(int(env["ROS_DOMAIN_ID"]))
    procs = {
        "rec": start(node_args("kiro_hydraulic.nodes.recorder_node", {
            "bag_path": str(out_bag), "topics": "[" + ", ".join(recorded) + "]", "diagnostics_period_s": "0.0"}),
            env),
        "est": start(["-m", "kiro_hydraulic.nodes.estimator_node", "--ros-args", "--params-file", str(params), *join],
                     env),
        "imp": start(["-m", "kiro_hydraulic.nodes.impedance_node", "--ros-args", "--params-file", str(params), *join],
                     env),
    }
    n = topic_counts(GOLDEN)["joint_states"]
    try:
        assert observer.wait(lambda: {"kiro_estimator", "kiro_impedance"} <= observer.joined, 120), observer.joined
        r = subprocess.run([sys.executable, "-m", "kiro_hydraulic.cli.main", "replay", str(GOLDEN),
                            "--topics", "joint_states", "wrench", "--clock", "--rate", "0.25",
                            "--wait-for-subscribers", "60", "--subscribers", "3"],
                           capture_output=True, text=True, timeout=250, env=env)
        for name, p in procs.items():
            assert p.poll() is None, f"{name} exited early: {output(p)[1][-2000:]}"
        assert r.returncode == 0, r.stderr
        assert "not every topic matched" not in r.stderr
        # the replay's inputs are acknowledged; the nodes' last outputs are in the bag's closed chunks
        # (the recorder closes one every flush period) once they are computed and recorded
        wait_until(lambda: all(getattr(check(out_bag).scan, "per_topic", {}).get("/" + t, 0) >= n
                               for t in OUTPUTS[:3]), 60)
    finally:
        # the nodes first (at exit they wait for the recorder's acknowledgements), the recorder last
        results = {name: stop(procs[name]) for name in ("est", "imp", "rec")}
        observer.close()
    assert results["rec"][0] == 0, results["rec"][2]

    got_counts = topic_counts(out_bag)
    ref_stamps = sorted(_by_stamp(GOLDEN, "ee_pose_commanded"))
    missing_ms = [(s - ref_stamps[0]) // 1_000_000 for s in sorted(set(ref_stamps) - set(_by_stamp(out_bag,
                                                                                      "ee_pose_commanded")))]
    for topic in ("joint_states_estimated", "tank_state", "ee_pose_commanded"):
        assert got_counts["/" + topic] == n, (topic, got_counts, "missing periods [ms]:", missing_ms[:10],
                                              missing_ms[-10:])
    est_ref, est = _by_stamp(GOLDEN, "joint_states_estimated"), _by_stamp(out_bag, "joint_states_estimated")
    assert est.keys() == est_ref.keys()
    err = max(np.max(np.abs(est[k][:12] - est_ref[k][:12])) for k in est_ref)  # position, velocity
    assert err <= 1e-9, err
    # tank_state has no header: pair by order (the recorder's log times are wall-clock); map to the golden stamps
    tank_ref = _by_stamp(GOLDEN, "tank_state")
    rows = [v for _, v in sorted(_by_stamp(out_bag, "tank_state").items())]
    tank = dict(zip(sorted(tank_ref), rows, strict=True))
    det_ref, det = _detection_ns(tank_ref), _detection_ns(tank)
    assert det_ref is not None, "the golden replay bag has no detection"
    assert det // 1_000_000 == det_ref // 1_000_000, (det, det_ref)
    e_err = max(abs(tank[k][0] - tank_ref[k][0]) for k in tank_ref if np.isfinite(tank_ref[k][0]))
    assert e_err <= 1e-6, e_err
    assert all(np.array_equal(tank[k][1:], tank_ref[k][1:]) for k in tank_ref)  # switches, flags exactly
    pose_ref, pose = _by_stamp(GOLDEN, "ee_pose_commanded"), _by_stamp(out_bag, "ee_pose_commanded")
    p_err = max(np.max(np.abs(pose[k] - pose_ref[k])) for k in pose_ref)
    assert p_err <= 1e-6, p_err


def kiro_here(capsys, *args) -> tuple[int, str]:
    """``kiro ARGS`` in this process (no interpreter start per call): (exit status, stderr)."""
    code = main(list(args))
    return code, capsys.readouterr().err


def test_replay_topic_selection_and_errors(tmp_path, capsys):
    info = open_bag(GOLDEN)
    assert select_topics(info, ["/wrench", "joint_states"], None) == ["joint_states", "wrench"]
    assert "wrench" not in select_topics(info, None, ["wrench"])
    assert parse_remaps(["wrench:=ft"]) == {"/wrench": "ft"}
    assert qos_from_yaml(info.topics["/clock"][1]).depth == 1
    for args, needle in ((["replay", str(GOLDEN), "--topics", "nope"], "unknown topic 'nope'"),
                         (["replay", str(GOLDEN), "--exclude", "nope"], "unknown excluded topic"),
                         (["replay", str(GOLDEN), "--remap", "bad"], "bad remap"),
                         (["replay", str(GOLDEN), "--rate", "0"], "--rate must be > 0"),
                         (["replay", str(tmp_path / "missing.mcap")], "no such file")):
        code, err = kiro_here(capsys, *args)
        assert code == 2 and needle in err and "Traceback" not in err, err
        assert len(err.strip().splitlines()) == 1
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(GOLDEN.read_bytes()[:len(GOLDEN.read_bytes()) // 2])
    code, err = kiro_here(capsys, "replay", str(cut))
    assert code == 2 and "truncated" in err and "kiro bag recover" in err


@pytest.mark.graph
def test_replay_rate_offset_remap_into_recorder(tmp_path):
    env = ros_env()
    out_bag = tmp_path / "o.mcap"
    # ft_pose is not in the topic table: the recorder discovers its type from the replay's publisher
    rec = start(node_args("kiro_hydraulic.nodes.recorder_node", {
        "bag_path": str(out_bag), "topics": "[ft_pose, wall_position]", "discovery_timeout_s": "30.0",
        "diagnostics_period_s": "0.0"}), env)
    try:
        t0 = time.monotonic()
        r = subprocess.run([sys.executable, "-m", "kiro_hydraulic.cli.main", "replay", str(GOLDEN),
                            "--topics", "ee_pose", "--remap", "ee_pose:=ft_pose", "--start-offset", "4.0",
                            "--rate", "2", "--wait-for-subscribers", "30"],
                           capture_output=True, text=True, timeout=90, env=env)
        wall = time.monotonic() - t0
        assert r.returncode == 0, r.stderr
        assert "published 1001 messages" in r.stderr, r.stderr  # t in [4.0, 5.0] s
        r = subprocess.run([sys.executable, "-m", "kiro_hydraulic.cli.main", "replay", str(GOLDEN),
                            "--topics", "wall_position", "--start-offset", "4.5", "--wait-for-subscribers", "20"],
                           capture_output=True, text=True, timeout=60, env=env)
        assert r.returncode == 0, r.stderr  # its messages are acknowledged: the recorder takes them at its stop
    finally:
        rc, out, err = stop(rec)
    assert rc == 0, err
    assert wall < 40
    counts = json.loads(out.splitlines()[-1].split(" ", 2)[2])["counts"]
    assert counts == {"/ft_pose": 1001, "/wall_position": 501}
