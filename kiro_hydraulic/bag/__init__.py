"""Bag layer: rosbag2-compatible MCAP recording with fast hand-written CDR encoders.

* :mod:`.cdr` -- ``encode_*`` functions, plain values -> CDR bytes identical to rclpy's;
* :mod:`.msgdefs` -- complete ``ros2msg`` schema texts and the schema-name constants;
* :mod:`.writer` -- :class:`BagWriter` (MCAP, profile ``ros2``) and :func:`qos_yaml`;
* :mod:`.reader` -- :func:`read_raw`, :func:`read_messages` and :func:`topic_counts` for reading bags back;
* :mod:`.wire` -- reading the CDR bytes back (field readers and the checked readers of the topic decoders).

All stamps and times are integer nanoseconds.
"""

from .cdr import (
    encode_bool,
    encode_clock,
    encode_diagnostic_array,
    encode_float64,
    encode_float64_multi_array,
    encode_joint_state,
    encode_pose_stamped,
    encode_string,
    encode_wrench_stamped,
)
from .msgdefs import (
    BOOL,
    CLOCK,
    DIAGNOSTIC_ARRAY,
    FLOAT64,
    FLOAT64_MULTI_ARRAY,
    JOINT_STATE,
    POSE_STAMPED,
    SCHEMA_NAMES,
    STRING,
    WRENCH_STAMPED,
)
from .reader import read_messages, read_metadata, read_raw, topic_counts
from .writer import BagWriter, qos_policies, qos_yaml, qos_yaml_from_text

__all__ = [
    "BOOL",
    "CLOCK",
    "DIAGNOSTIC_ARRAY",
    "FLOAT64",
    "FLOAT64_MULTI_ARRAY",
    "JOINT_STATE",
    "POSE_STAMPED",
    "SCHEMA_NAMES",
    "STRING",
    "WRENCH_STAMPED",
    "BagWriter",
    "encode_bool",
    "encode_clock",
    "encode_diagnostic_array",
    "encode_float64",
    "encode_float64_multi_array",
    "encode_joint_state",
    "encode_pose_stamped",
    "encode_string",
    "encode_wrench_stamped",
    "qos_policies",
    "qos_yaml",
    "qos_yaml_from_text",
    "read_messages",
    "read_metadata",
    "read_raw",
    "topic_counts",
]
