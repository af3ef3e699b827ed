"""ChunkWriter (BagWriter's default backend) writes the very bytes mcap's Writer writes, and they read back."""

from __future__ import annotations

import random
from pathlib import Path

import pytest
from bag_independent import independent_counts
from mcap.reader import make_reader

from kiro_hydraulic.bag import BagWriter, cdr, msgdefs, qos_yaml
from kiro_hydraulic.bag.check import OK, check

NAMES = [f"joint_{i}" for i in range(1, 7)]


def _scripted_bag(path: Path, backend: str, chunk_size: int, compression: str, seed: int = 5) -> list[tuple]:
    """A bag exercising every writer call: metadata between messages, flushes, a channel that stays
    empty, one whose first message comes several chunks in, log times out of order, publish time
    defaulted. Returns the messages written as (topic, sequence, log, publish, data)."""
    rng = random.Random(seed)
    written = []
    with BagWriter(path, chunk_size=chunk_size, compression=compression, backend=backend) as bag:
        bag.add_metadata("kiro_run", {"scenario": "step_wall", "dt_s": "0.001"})
        topics = {"/joint_states": bag.add_topic("/joint_states", msgdefs.JOINT_STATE),
                  "/wrench": bag.add_topic("/wrench", msgdefs.WRENCH_STAMPED, qos_yaml(depth=1000)),
                  "/never": bag.add_topic("/never", msgdefs.FLOAT64),
                  "/late": bag.add_topic("/late", msgdefs.STRING),
                  "/joint_reference": bag.add_topic("/joint_reference", msgdefs.JOINT_STATE)}
        sequences = dict.fromkeys(topics, 0)
        for k in range(1500):
            stamp = k * 1_000_000
            batch = [("/joint_states", cdr.encode_joint_state(stamp, "", NAMES, [0.1 * k] * 6, [], [1.0] * 6)),
                     ("/wrench", cdr.encode_wrench_stamped(stamp, "tool0", (1.0, 2.0, k), (0.0, 0.0, 0.0)))]
            if k % 3 == 0:
                batch.append(("/joint_reference", cdr.encode_joint_state(stamp, "", NAMES, [0.0] * 6,
                                                                          [0.0] * 6, [0.0] * 6)))
            if k >= 900 and k % 7 == 0:
                batch.append(("/late", cdr.encode_string(f"k={k}")))
            rng.shuffle(batch)
            for topic, data in batch:
                log = stamp + rng.randrange(-500_000, 500_000) + 1_000_000  # out of order across topics
                publish = None if topic == "/late" else stamp
                bag.write(topics[topic], log, data, publish_time_ns=publish)
                written.append((topic, sequences[topic], log, log if publish is None else publish, data))
                sequences[topic] += 1
            if k == 400:
                bag.add_metadata("note", {"k": "400"})
            if k % 250 == 0:
                bag.flush()
    return written


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
@pytest.mark.parametrize("chunk_size", [512, 16 * 1024, 256 * 1024])
def test_chunk_backend_writes_the_same_bytes_as_the_mcap_writer(tmp_path, compression, chunk_size):
    ours, theirs = tmp_path / "chunk.mcap", tmp_path / "mcap.mcap"
    _scripted_bag(ours, "chunk", chunk_size, compression)
    _scripted_bag(theirs, "mcap", chunk_size, compression)
    assert ours.read_bytes() == theirs.read_bytes()


def test_chunk_backend_bag_without_messages_equals_the_mcap_writer(tmp_path):
    for backend in ("chunk", "mcap"):
        with BagWriter(tmp_path / f"{backend}.mcap", backend=backend) as bag:
            bag.add_topic("/wrench", msgdefs.WRENCH_STAMPED)
            bag.flush()
    assert (tmp_path / "chunk.mcap").read_bytes() == (tmp_path / "mcap.mcap").read_bytes()


def test_chunk_backend_messages_read_back_with_times_sequences_and_indexes(tmp_path):
    path = tmp_path / "chunk.mcap"
    written = _scripted_bag(path, "chunk", 16 * 1024, "zstd")
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        got = sorted((c.topic, m.sequence, m.log_time, m.publish_time, m.data)
                     for _s, c, m in reader.iter_messages(log_time_order=False))
    assert got == sorted(written)
    by_topic = {c.topic: c.id for c in summary.channels.values()}
    assert summary.statistics.message_count == len(written)
    assert summary.statistics.channel_message_counts == {
        by_topic[t]: sum(1 for w in written if w[0] == t) for t in ("/joint_states", "/wrench", "/joint_reference",
                                                                    "/late")}
    assert summary.statistics.message_start_time == min(w[2] for w in written)
    assert summary.statistics.message_end_time == max(w[2] for w in written)
    assert len(summary.chunk_indexes) == summary.statistics.chunk_count > 10
    for index in summary.chunk_indexes:
        assert index.compression == "zstd" and index.message_index_offsets
    assert {m.name for m in summary.metadata_indexes} == {"kiro_run", "note"}
    assert check(path).status == OK


def test_chunk_backend_message_indexes_point_at_each_message(tmp_path):
    """Every (log time, offset) pair of every Message Index names a Message record of its channel
    with that log time, and each chunk's indexes cover all its messages."""
    import zstandard
    from mcap.records import Chunk, Message, MessageIndex
    from mcap.stream_reader import StreamReader, breakup_chunk

    path = tmp_path / "chunk.mcap"
    written = _scripted_bag(path, "chunk", 8 * 1024, "zstd")
    with open(path, "rb") as f:
        stream = list(StreamReader(f, skip_magic=False, emit_chunks=True).records)
    seen = 0
    for i, record in enumerate(stream):
        if not isinstance(record, Chunk):
            continue
        data = zstandard.ZstdDecompressor().decompress(record.data, max_output_size=record.uncompressed_size)
        indexes = []
        for later in stream[i + 1:]:
            if not isinstance(later, MessageIndex):
                break
            indexes.append(later)
        messages = [r for r in breakup_chunk(record) if isinstance(r, Message)]
        assert sum(len(ix.records) for ix in indexes) == len(messages) > 0
        by_offset = {}
        offset = 0
        while offset < len(data):
            length = int.from_bytes(data[offset + 1:offset + 9], "little")
            if data[offset] == 0x05:
                by_offset[offset] = (int.from_bytes(data[offset + 9:offset + 11], "little"),
                                     int.from_bytes(data[offset + 15:offset + 23], "little"))
            offset += 9 + length
        for ix in indexes:
            for log, at in ix.records:
                assert by_offset[at] == (ix.channel_id, log)
                seen += 1
    assert seen == len(written)


def test_chunk_backend_bag_is_read_by_rosbags_and_mcap_ros2(tmp_path):
    path = tmp_path / "chunk.mcap"
    written = _scripted_bag(path, "chunk", 16 * 1024, "zstd")
    counts = independent_counts(path)
    expected = {t: sum(1 for w in written if w[0] == t) for t in {w[0] for w in written}}
    assert dict(counts["mcap_ros2"]) == expected
    assert dict(counts["rosbags"]) == expected


def test_chunk_backend_rejects_an_unknown_channel_and_unknown_options(tmp_path):
    with BagWriter(tmp_path / "x.mcap") as bag:
        with pytest.raises(KeyError):
            bag.write(7, 0, b"\0\1\0\0")
    with pytest.raises(ValueError, match="backend"):
        BagWriter(tmp_path / "y.mcap", backend="rosbag2")
