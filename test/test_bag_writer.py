"""BagWriter output is a rosbag2-style MCAP bag that mcap, mcap_ros2 and rosbags can read."""

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import yaml
from mcap.exceptions import EndOfFile
from mcap.reader import NonSeekingReader, make_reader
from mcap_ros2.decoder import DecoderFactory

from kiro_hydraulic.bag import (
    CLOCK,
    DIAGNOSTIC_ARRAY,
    FLOAT64,
    FLOAT64_MULTI_ARRAY,
    JOINT_STATE,
    POSE_STAMPED,
    STRING,
    WRENCH_STAMPED,
    BagWriter,
    cdr,
    msgdefs,
    qos_yaml,
    read_messages,
    topic_counts,
)

REPO = Path(__file__).resolve().parents[1]
NAMES = [f"joint_{i}" for i in range(1, 7)]
CYCLES = 300
TOPICS = {  # topic -> (schema, messages per cycle k -> CDR bytes); two topics share JointState
    "/joint_states": (JOINT_STATE, lambda k: cdr.encode_joint_state(
        k * 1_000_000, "base_link", NAMES, [0.001 * k + i for i in range(6)], [0.5] * 6, [-2.0 * k] * 6)),
    "/joint_commands": (JOINT_STATE, lambda k: cdr.encode_joint_state(
        k * 1_000_000, "", NAMES, [0.002 * k] * 6, [1.0] * 6, [3.0] * 6)),
    "/wrench": (WRENCH_STAMPED, lambda k: cdr.encode_wrench_stamped(
        k * 1_000_000, "tool0", (1.0, 2.0, float(k)), (0.1, 0.2, 0.3))),
    "/tcp_pose": (POSE_STAMPED, lambda k: cdr.encode_pose_stamped(
        k * 1_000_000, "base_link", (0.5, 0.0, 0.001 * k), (0.0, 0.0, 0.0, 1.0))),
    "/pressures": (FLOAT64_MULTI_ARRAY, lambda k: cdr.encode_float64_multi_array(
        [1e5 * k, 2e5], ["p_a", "p_b"])),
    "/valve_cmd": (FLOAT64, lambda k: cdr.encode_float64(k / CYCLES)),
    "/mode": (STRING, lambda k: cdr.encode_string(f"cycle {k}")),
    "/diagnostics": (DIAGNOSTIC_ARRAY, lambda k: cdr.encode_diagnostic_array(
        k * 1_000_000, [(k % 4, "pump", "status", "hw0", [("cycle", str(k))])])),
    "/clock": (CLOCK, lambda k: cdr.encode_clock(k * 1_000_000)),
}


def write_sample_bag(path: Path, chunk_size: int = 16 * 1024, compression: str = "zstd") -> None:
    """CYCLES messages on every topic of TOPICS; cycle k is published at k ms and logged 1 us later."""
    with BagWriter(path, chunk_size=chunk_size, compression=compression) as bag:
        channels = {topic: bag.add_topic(topic, schema) for topic, (schema, _) in TOPICS.items()}
        for k in range(CYCLES):
            for topic, (_, encode) in TOPICS.items():
                bag.write(channels[topic], k * 1_000_000 + 1000, encode(k), publish_time_ns=k * 1_000_000)


@pytest.fixture(scope="module")
def sample_bag(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("bag") / "sample.mcap"
    write_sample_bag(path)
    return path


def summary_of(path: Path):
    with open(path, "rb") as f:
        return make_reader(f, validate_crcs=True).get_summary()


def test_header_has_ros2_profile_and_names_kiro_hydraulic(sample_bag):
    with open(sample_bag, "rb") as f:
        header = make_reader(f).get_header()
    assert header.profile == "ros2"
    assert "kiro_hydraulic" in header.library


def test_one_ros2msg_schema_per_type_holding_the_complete_definition(sample_bag):
    schemas = summary_of(sample_bag).schemas.values()
    assert sorted(s.name for s in schemas) == sorted({schema for schema, _ in TOPICS.values()})
    for schema in schemas:
        assert schema.encoding == "ros2msg"
        assert schema.data.decode() == msgdefs.definition(schema.name)


def test_definition_appends_each_nested_type_once_in_rosbag2_order():
    text = msgdefs.definition(DIAGNOSTIC_ARRAY)
    parts = text.split("\n" + "=" * 80 + "\n")
    assert parts[0] == msgdefs.msg_path("diagnostic_msgs", "DiagnosticArray").read_text()
    # dependencies of each type sorted by name, expanded depth first
    assert [p.split("\n", 1)[0] for p in parts[1:]] == [
        "MSG: diagnostic_msgs/DiagnosticStatus", "MSG: diagnostic_msgs/KeyValue",
        "MSG: std_msgs/Header", "MSG: builtin_interfaces/Time"]
    key_value = msgdefs.msg_path("diagnostic_msgs", "KeyValue").read_text()
    assert parts[2] == "MSG: diagnostic_msgs/KeyValue\n" + key_value


def test_channels_are_cdr_with_yaml_offered_qos_profiles(sample_bag):
    channels = summary_of(sample_bag).channels.values()
    assert sorted(c.topic for c in channels) == sorted(TOPICS)
    for channel in channels:
        assert channel.message_encoding == "cdr"
        [profile] = yaml.safe_load(channel.metadata["offered_qos_profiles"])
        assert profile == {
            "history": "keep_last", "depth": 10, "reliability": "reliable", "durability": "volatile",
            "deadline": {"sec": 0, "nsec": 0}, "lifespan": {"sec": 0, "nsec": 0}, "liveliness": "automatic",
            "liveliness_lease_duration": {"sec": 0, "nsec": 0}, "avoid_ros_namespace_conventions": False,
        }


def test_qos_yaml_is_the_text_rosbag2_jazzy_writes():
    zero = "\n    sec: 0\n    nsec: 0"
    assert qos_yaml("best_effort", "transient_local", "keep_all", 1) == (
        "- history: keep_all\n  depth: 1\n  reliability: best_effort\n  durability: transient_local\n"
        f"  deadline:{zero}\n  lifespan:{zero}\n  liveliness: automatic\n"
        f"  liveliness_lease_duration:{zero}\n  avoid_ros_namespace_conventions: false")


def test_add_topic_stores_the_given_qos_yaml(tmp_path):
    qos = qos_yaml(reliability="best_effort", depth=1)
    with BagWriter(tmp_path / "qos.mcap") as bag:
        bag.add_topic("/clock", CLOCK, qos)
    [channel] = summary_of(tmp_path / "qos.mcap").channels.values()
    assert channel.metadata == {"offered_qos_profiles": qos}


def test_statistics_count_messages_per_channel(sample_bag):
    summary = summary_of(sample_bag)
    assert summary.statistics.message_count == CYCLES * len(TOPICS)
    assert sorted(summary.statistics.channel_message_counts) == sorted(summary.channels)
    assert set(summary.statistics.channel_message_counts.values()) == {CYCLES}
    assert topic_counts(sample_bag) == dict.fromkeys(TOPICS, CYCLES)
    assert summary.statistics.message_start_time == 1000
    assert summary.statistics.message_end_time == (CYCLES - 1) * 1_000_000 + 1000


def test_every_chunk_has_a_chunk_index_with_message_indexes(sample_bag):
    summary = summary_of(sample_bag)
    assert len(summary.chunk_indexes) > 1
    for index in summary.chunk_indexes:
        assert index.compression == "zstd"
        assert index.message_index_offsets
        assert index.message_index_length > 0
    assert sum(i.uncompressed_size for i in summary.chunk_indexes) > 16 * 1024


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_every_message_decodes_with_mcap_ros2_to_the_written_values(tmp_path, compression):
    path = tmp_path / "sample.mcap"
    write_sample_bag(path, compression=compression)
    seen = dict.fromkeys(TOPICS, 0)
    for topic, schema, log_time, publish_time, msg in read_messages(path):
        k = seen[topic]
        seen[topic] += 1
        assert schema == TOPICS[topic][0]
        assert (log_time, publish_time) == (k * 1_000_000 + 1000, k * 1_000_000)
        if topic == "/joint_states":
            assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == divmod(k * 1_000_000, 10**9)
            assert msg.header.frame_id == "base_link" and msg.name == NAMES
            assert list(msg.position) == [0.001 * k + i for i in range(6)]
            assert list(msg.effort) == [-2.0 * k] * 6
        elif topic == "/wrench":
            assert (msg.wrench.force.z, msg.wrench.torque.y) == (float(k), 0.2)
        elif topic == "/tcp_pose":
            assert (msg.pose.position.z, msg.pose.orientation.w) == (0.001 * k, 1.0)
        elif topic == "/pressures":
            assert [(d.label, d.size, d.stride) for d in msg.layout.dim] == [("p_a,p_b", 2, 2)]
            assert list(msg.data) == [1e5 * k, 2e5]
        elif topic == "/valve_cmd":
            assert msg.data == k / CYCLES
        elif topic == "/mode":
            assert msg.data == f"cycle {k}"
        elif topic == "/diagnostics":
            [status] = msg.status
            assert (status.level, status.name, status.hardware_id) == (k % 4, "pump", "hw0")
            assert [(v.key, v.value) for v in status.values] == [("cycle", str(k))]
        elif topic == "/clock":
            assert msg.clock.nanosec == k * 1_000_000
    assert seen == dict.fromkeys(TOPICS, CYCLES)


def test_read_messages_filters_topics(sample_bag):
    topics = {topic for topic, *_ in read_messages(sample_bag, topics=["/wrench", "/clock"])}
    assert topics == {"/wrench", "/clock"}


def test_sequence_numbers_count_per_channel_and_publish_time_defaults_to_log_time(tmp_path):
    path = tmp_path / "seq.mcap"
    with BagWriter(path) as bag:
        a, b = bag.add_topic("/a", FLOAT64), bag.add_topic("/b", FLOAT64)
        for t, channel in enumerate([a, b, a, a, b]):
            bag.write(channel, 100 + t, cdr.encode_float64(t))
    with open(path, "rb") as f:
        got = [(c.topic, m.sequence, m.log_time, m.publish_time)
               for _, c, m in make_reader(f).iter_messages()]
    assert got == [("/a", 0, 100, 100), ("/b", 0, 101, 101), ("/a", 1, 102, 102), ("/a", 2, 103, 103),
                   ("/b", 1, 104, 104)]


def test_rosbags_reads_and_deserializes_every_message(sample_bag):
    from rosbags.highlevel import AnyReader  # test dependency, pinned in requirements.txt

    # The sample bag's JointStates have filled position/velocity/effort: rosbags rejects a JointState
    # whose trailing float64[] are empty ("CDR message size mismatch"), because the length of such a
    # message (Fast CDR's size estimate, reproduced by cdr.py) includes alignment padding that the
    # serialization never wrote.
    counts = dict.fromkeys(TOPICS, 0)
    with AnyReader([sample_bag]) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == {t: s for t, (s, _) in TOPICS.items()}
        for connection, timestamp, rawdata in reader.messages(connections=reader.connections):
            msg = reader.deserialize(rawdata, connection.msgtype)
            k = counts[connection.topic]
            counts[connection.topic] += 1
            assert timestamp == k * 1_000_000 + 1000
            if connection.topic == "/joint_states":
                assert list(msg.name) == NAMES and list(msg.effort) == [-2.0 * k] * 6
            elif connection.topic == "/mode":
                assert msg.data == f"cycle {k}"
        for connection in reader.connections:
            [qos] = connection.ext.offered_qos_profiles
            assert (qos.reliability.name, qos.durability.name, qos.depth) == ("RELIABLE", "VOLATILE", 10)
    assert counts == dict.fromkeys(TOPICS, CYCLES)


CRASHING_WRITER = textwrap.dedent("""
    import os, sys
    from kiro_hydraulic.bag import JOINT_STATE, BagWriter, cdr
    bag = BagWriter(sys.argv[1], chunk_size=int(sys.argv[2]))
    channel = bag.add_topic("/joint_states", JOINT_STATE)
    for k in range(int(sys.argv[3])):
        data = cdr.encode_joint_state(k, "", ["a", "b"], [float(k), 0.0], [1.0, 2.0], [3.0, 4.0])
        bag.write(channel, k, data)
    os._exit(0)  # dies without close(): no summary, chunk in progress never written
""")


def test_bag_of_a_process_dying_before_close_keeps_every_completed_chunk(tmp_path):
    path, chunk_size, written = tmp_path / "crashed.mcap", 4096, 2000
    pythonpath = os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")]))
    env = {**os.environ, "PYTHONPATH": pythonpath}
    subprocess.run([sys.executable, "-c", CRASHING_WRITER, str(path), str(chunk_size), str(written)],
                   env=env, check=True, timeout=120)
    with pytest.raises(ValueError, match="no summary"):
        topic_counts(path)

    decoder = DecoderFactory()
    positions = []
    with open(path, "rb") as f:
        reader = NonSeekingReader(f, validate_crcs=True)
        with pytest.raises(EndOfFile):  # the file just stops after the last completed chunk
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                assert message.sequence == len(positions)
                decode = decoder.decoder_for(channel.message_encoding, schema)
                positions.append(decode(message.data).position[0])
    assert positions == [float(k) for k in range(len(positions))]
    record_size = 31 + len(cdr.encode_joint_state(0, "", ["a", "b"], [0.0, 0.0], [1.0, 2.0], [3.0, 4.0]))
    lost = written - len(positions)
    assert 0 < lost * record_size <= chunk_size  # only the chunk in progress is lost


def test_context_manager_closes_the_bag_when_its_body_raises(tmp_path):
    path = tmp_path / "raised.mcap"
    with pytest.raises(RuntimeError, match="boom"), BagWriter(path) as bag:
        bag.write(bag.add_topic("/mode", STRING), 7, cdr.encode_string("before the error"))
        raise RuntimeError("boom")
    assert topic_counts(path) == {"/mode": 1}
    bag.close()  # a second close is a no-op
    assert [m.data for *_, m in read_messages(path)] == ["before the error"]


def test_add_topic_rejects_a_topic_added_twice(tmp_path):
    with BagWriter(tmp_path / "twice.mcap") as bag:
        bag.add_topic("/clock", CLOCK)
        with pytest.raises(ValueError, match="already added"):
            bag.add_topic("/clock", CLOCK)


def test_unknown_compression_is_rejected(tmp_path):
    with pytest.raises(ValueError, match="compression"):
        BagWriter(tmp_path / "bad.mcap", compression="gzip")
