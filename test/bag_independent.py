"""Independent-reader checks shared by the bag tests: ``rosbags`` (AnyReader) and ``mcap_ros2``'s decoder.

:func:`independent_counts` decodes every message of a bag with both and returns per-topic counts.
rosbags 0.11 rejects a JointState whose float64 arrays end in Fast CDR's unwritten estimate padding
(an empty array, see docs/recording.md); for those messages only, the trailing padding
(at most 7 bytes) is trimmed and the message must then decode to the same values mcap_ros2 gives.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

JOINT_STATE = "sensor_msgs/msg/JointState"


def _rosbags_decode(reader, raw: bytes, msgtype: str):
    """(message, trimmed_bytes): rosbags' decode, trimming Fast CDR padding only for JointState."""
    try:
        return reader.deserialize(raw, msgtype), 0
    except Exception:
        if msgtype != JOINT_STATE:
            raise
    for k in range(4, 8):
        try:
            return reader.deserialize(raw[:-k], msgtype), k
        except Exception:
            continue
    raise AssertionError(f"rosbags cannot decode a {msgtype} even without its trailing padding")


def independent_counts(path: str | Path) -> dict:
    """Decode every message with rosbags and with mcap_ros2; return what each read.

    Returns ``{"rosbags": Counter, "mcap_ros2": Counter, "trimmed": Counter, "schemas": {topic: msgtype}}``.
    Raises AssertionError on any decoding failure or value mismatch of a trimmed JointState.
    """
    path = Path(path)
    ros2 = Counter()
    joint_states = {}
    with open(path, "rb") as f:
        for _schema, channel, message, decoded in make_reader(
                f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            ros2[channel.topic] += 1
            if _schema.name == JOINT_STATE:
                joint_states[(channel.topic, message.sequence)] = decoded
    rb, trimmed, schemas = Counter(), Counter(), {}
    with AnyReader([path]) as reader:
        seq = Counter()
        for conn in reader.connections:
            schemas[conn.topic] = conn.msgtype
        for conn, _t, raw in reader.messages():
            msg, k = _rosbags_decode(reader, raw, conn.msgtype)
            rb[conn.topic] += 1
            if k:
                trimmed[conn.topic] += 1
                ref = joint_states[(conn.topic, seq[conn.topic])]
                assert list(msg.name) == list(ref.name)
                for field in ("position", "velocity", "effort"):
                    assert list(getattr(msg, field)) == list(getattr(ref, field)), field
            seq[conn.topic] += 1
    return {"rosbags": rb, "mcap_ros2": ros2, "trimmed": trimmed, "schemas": schemas}
