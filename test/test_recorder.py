"""kiro_recorder as a process: every published message in the bag, rosbag2 layout, clean close on
SIGINT/SIGTERM, recoverable after SIGKILL, readable by independent readers."""

from __future__ import annotations

import json
import signal
import time
from collections import Counter

import pytest
import yaml
from bag_independent import independent_counts
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from ros_procs import ROOT, finish, node_args, output, ros_env, start, stop, wait_for_line, wait_until

from kiro_hydraulic.bag import read_metadata, topic_counts
from kiro_hydraulic.bag.check import OK, TRUNCATED, check, recover
from kiro_hydraulic.nodes.recorder_node import metadata_record, parse_qos

TOPICS = "[joint_states, wrench, tank_state, /diagnostics, robot_description]"
RUN_META = json.dumps({"scenario": "step_wall", "controller": "tank", "contact_loss_time_s": 7.62})


def _record(tmp_path, n, sig, extra=None):
    env = ros_env()
    bag = tmp_path / "rec.mcap"
    params = {"bag_path": str(bag), "topics": TOPICS, "diagnostics_period_s": "0.0",
              "run_metadata_json": f"'{RUN_META}'",  # quoted: a YAML string, else rcl parses a mapping
              **(extra or {})}
    rec = start(node_args("kiro_hydraulic.nodes.recorder_node", params), env)
    assert wait_for_line(rec, "recording 5 topics", 60), output(rec)[1][-2000:]  # its subscriptions exist
    pub = start([str(ROOT / "test" / "publish_known.py"), str(n), "1000"], env)
    out, err = finish(pub, 120)
    assert pub.returncode == 0, err
    published = json.loads(out.strip().splitlines()[-1])["published"]
    # every message is acknowledged, so it is in the recorder's queues: a stop takes them before closing
    if sig == signal.SIGKILL:
        total = sum(published.values())
        # the flush timer closes the chunk holding the last message (flush_period_s after it arrived)
        wait_until(lambda: getattr(check(bag).scan, "messages", 0) >= total, 30)
        rec.kill()
        rec.wait(timeout=20)
        return bag, published, None
    rc, rout, rerr = stop(rec, sig)
    assert rc == 0, rerr
    line = [ln for ln in rout.splitlines() if ln.startswith("kiro_recorder counts ")][-1]
    return bag, published, json.loads(line.split(" ", 2)[2])


@pytest.mark.graph
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_every_message_recorded_and_bag_closed(tmp_path, sig):
    n = 400
    bag, published, report = _record(tmp_path, n, sig)
    expected = {"/" + t.lstrip("/"): c for t, c in published.items()}
    assert report["counts"] == expected
    assert not any(report["gaps"].values())
    assert check(bag).status == OK
    assert topic_counts(bag) == expected
    with open(bag, "rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary.statistics.message_count == sum(expected.values())
        assert all(c.message_encoding == "cdr" for c in summary.channels.values())
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        names = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        assert names["/joint_states"] == "sensor_msgs/msg/JointState"
        assert b"MSG: std_msgs/Header" in next(s.data for s in summary.schemas.values()
                                               if s.name == "sensor_msgs/msg/JointState")
        qos = {c.topic: yaml.safe_load(c.metadata["offered_qos_profiles"])[0] for c in summary.channels.values()}
        assert qos["/robot_description"]["durability"] == "transient_local"
        assert qos["/wrench"]["reliability"] == "reliable"
        assert summary.chunk_indexes and all(ci.compression == "zstd" for ci in summary.chunk_indexes)
        assert all(ci.message_index_offsets for ci in summary.chunk_indexes)
        stamps = [m.publish_time for _, c, m in reader.iter_messages(topics=["/wrench"])]
    assert stamps == [k * 1_000_000 for k in range(n)]  # publish time = header stamp
    meta = read_metadata(bag, "kiro_run")
    assert meta["scenario"] == "step_wall" and json.loads(meta["contact_loss_time_s"]) == 7.62
    seen = independent_counts(bag)
    assert dict(seen["rosbags"]) == expected
    assert dict(seen["mcap_ros2"]) == expected


@pytest.mark.graph
def test_wake_per_arrival_loop_records_every_message(tmp_path):
    """take_period_s = 0: the wait-set loop that wakes on every arrival (the sim-time path) loses nothing."""
    bag, published, report = _record(tmp_path, 300, signal.SIGINT, {"take_period_s": "0.0"})
    expected = {"/" + t.lstrip("/"): c for t, c in published.items()}
    assert report["counts"] == expected and not any(report["gaps"].values())
    assert check(bag).status == OK and topic_counts(bag) == expected


@pytest.mark.graph
def test_swept_log_times_are_reception_times_not_the_sweep_time(tmp_path):
    """The queues are drained every 5 ms, yet each message keeps its own wall-clock reception time.

    Stamping with the sweep's time would give every message taken in one sweep the same log time
    (about five equal neighbours per sweep at one wrench per ms). Reception times differ by at least
    microseconds even when a loaded machine delivers the messages in bursts, so equal neighbours must
    be rare. (The spacing itself is not checked: on a loaded host the publisher sends in bursts.)"""
    t_before = time.time_ns()
    bag, _, _ = _record(tmp_path, 600, signal.SIGINT)
    t_after = time.time_ns()
    with open(bag, "rb") as f:
        logs = [m.log_time for _, _, m in sorted(make_reader(f).iter_messages(topics=["/wrench"]),
                                                    key=lambda r: r[2].sequence)]
    assert len(logs) == 600 and all(t_before < t < t_after for t in logs)
    steps = [b - a for a, b in zip(logs, logs[1:], strict=False)]
    assert min(steps) >= 0
    equal = sum(1 for d in steps if d == 0)
    assert equal < len(steps) / 20, f"{equal} of {len(steps)} neighbours share a log time"


@pytest.mark.graph
def test_sim_time_log_time_is_the_sim_step_the_message_was_received_in(tmp_path):
    """use_sim_time: a message published after /clock = k ms (and before k+1) is logged at k ms, also
    when the queues are drained only every 5 ms (2.5 steps) -- an unstamped topic's time axis."""
    env = ros_env()
    bag = tmp_path / "sim.mcap"
    rec = start(node_args("kiro_hydraulic.nodes.recorder_node", {
        "bag_path": str(bag), "topics": "[tank_state, wrench]", "use_sim_time": "true",
        "diagnostics_period_s": "0.0"}), env)
    assert wait_for_line(rec, "recording 2 topics", 60), output(rec)[1][-2000:]
    n = 500
    pub = start([str(ROOT / "test" / "publish_sim_steps.py"), str(n), "2"], env)
    out, err = finish(pub, 120)
    assert pub.returncode == 0, err
    rc, _, rerr = stop(rec, signal.SIGINT)
    assert rc == 0, rerr
    with open(bag, "rb") as f:
        rows = [(m.log_time, int(d.data[0])) for _, _, m, d in make_reader(
            f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(topics=["/tank_state"])]
    assert len(rows) == n
    off = [(log, k) for log, k in rows if log != k * 1_000_000]
    steps_off = Counter((log - k * 1_000_000) // 1_000_000 for log, k in off)
    assert len(off) <= n // 100, f"{len(off)} of {n} tank_state logged off their step (steps: {steps_off})"


@pytest.mark.graph
def test_a_clean_close_writes_the_end_record_with_the_counts(tmp_path):
    bag, published, report = _record(tmp_path, 300, signal.SIGINT)
    end = read_metadata(bag, "kiro_run_end")
    assert end is not None and end["complete"] == "true" and end["source"] == "recorder"
    assert json.loads(end["counts"]) == report["counts"] == {"/" + t.lstrip("/"): c for t, c in published.items()}
    assert json.loads(end["gaps"]) == report["gaps"]


@pytest.mark.graph
def test_sigkill_leaves_a_recoverable_bag(tmp_path):
    n = 1500
    bag, published, _ = _record(tmp_path, n, signal.SIGKILL, {"flush_period_s": "0.2"})
    report = check(bag)
    assert report.status == TRUNCATED
    total = sum(published.values())
    assert report.scan.messages == total  # every chunk closed by the flush timer before the kill
    fixed = tmp_path / "fixed.mcap"
    recover(bag, fixed)
    assert check(fixed).status == OK
    assert sum(topic_counts(fixed).values()) == total
    assert read_metadata(fixed, "kiro_run")["controller"] == "tank"
    assert read_metadata(fixed, "kiro_run_end") is None  # a recording cut short says so by lacking it


@pytest.mark.graph
def test_missing_bag_path_is_refused(tmp_path):
    proc = start(node_args("kiro_hydraulic.nodes.recorder_node", {}), ros_env())
    out, err = finish(proc, 60)
    assert proc.returncode == 2
    assert "bag_path" in err and "Traceback" not in err


def test_param_helpers():
    profile, text = parse_qos("best_effort, volatile, keep_last 1")
    assert profile.depth == 1 and yaml.safe_load(text)[0]["reliability"] == "best_effort"
    assert metadata_record("") is None
    assert metadata_record('{"a": "x", "b": [1, 2]}') == {"a": "x", "b": "[1, 2]"}
    with pytest.raises(ValueError):
        metadata_record("[1]")
