"""Hand-written CDR serializers for the message types kiro_hydraulic records.

Each ``encode_*`` function takes plain Python / numpy values and returns the bytes that
``rclpy.serialization.serialize_message`` (rmw_fastrtps, Jazzy) produces for the equivalent
message: little-endian plain CDR with the encapsulation header ``00 01 00 00``; every primitive is
aligned to its size (8 for float64) relative to the start of the payload after that header;
strings are a uint32 length that counts the NUL terminator, the bytes, then the NUL.

Two Fast CDR quirks matter:

* the length of a message is Fast CDR's *estimated* serialized size. The estimate aligns to 8
  after the length of every ``float64[]``, even an empty one, and the serialization does not, so
  a message whose trailing ``float64[]`` fields are empty ends in bytes nothing is written to.
  That length is reproduced here;
* Fast CDR leaves those bytes and all alignment padding uninitialised; here they are zeros, so
  the bytes of ``serialize_message`` differ from these only where no decoder looks.

Stamps are integer nanoseconds (``builtin_interfaces/Time`` is split with floor division, like
``rclpy.time.Time.to_msg``). The per-shape ``struct.Struct`` of the hot encoders (everything but
the constant strings) is cached, so one call costs one ``Struct.pack``.
"""

from collections.abc import Sequence
from functools import lru_cache
from struct import Struct

import numpy as np

ENCAPSULATION = b"\x00\x01\x00\x00"
"""CDR little-endian encapsulation header (representation id 0x0001, options 0)."""

_NS_PER_S = 1_000_000_000
_U32 = Struct("<I")
_HEADER_STAMP = Struct("<4siI")  # encapsulation, builtin_interfaces/Time {int32 sec, uint32 nanosec}
_FLOAT64 = Struct("<4sd")

Floats = Sequence[float] | np.ndarray
"""float64 values: a list, tuple or 1-D numpy array."""


def _floats(values: Floats) -> Sequence[float]:
    """``values`` as something ``*``-unpacking fast: numpy arrays become lists of Python floats."""
    return values.tolist() if isinstance(values, np.ndarray) else values


def _put_pad(buf: bytearray, align: int) -> None:
    """Zero-pad ``buf`` (which starts with the 4-byte encapsulation) to ``align`` in the payload."""
    buf += bytes((4 - len(buf)) % align)


def _put_string(buf: bytearray, text: str) -> None:
    raw = text.encode()
    _put_pad(buf, 4)
    buf += _U32.pack(len(raw) + 1)
    buf += raw
    buf += b"\x00"


def _put_length(buf: bytearray, length: int) -> None:
    """The uint32 element count that starts a sequence."""
    _put_pad(buf, 4)
    buf += _U32.pack(length)


def _put_strings(buf: bytearray, texts: Sequence[str]) -> None:
    _put_length(buf, len(texts))
    for text in texts:
        _put_string(buf, text)


def _header_tail(frame_id: str) -> bytearray:
    """Encapsulation + zeroed stamp + ``frame_id``: the bytes of a message up to its Header's end."""
    buf = bytearray(_HEADER_STAMP.size)
    _put_string(buf, frame_id)
    return buf


def _float64_seq_format(offset: int, estimate: int, count: int) -> tuple[str, int, int]:
    """struct format of a ``float64[count]`` at payload ``offset``.

    Returns the format, the new offset and the new Fast CDR size estimate (see the module doc).
    """
    pad = -offset % 4
    fmt = f"{pad}xI"
    offset += pad + 4
    estimate += -estimate % 4 + 4
    if count:
        pad = -offset % 8
        fmt += f"{pad}x{count}d"
        offset += pad + 8 * count
    estimate += -estimate % 8 + 8 * count
    return fmt, offset, estimate


@lru_cache(maxsize=256)
def _joint_state_layout(frame_id: str, names: tuple[str, ...], counts: tuple[int, int, int]):
    """Struct and constant bytes (frame_id, names) of one JointState shape."""
    buf = _header_tail(frame_id)
    _put_strings(buf, names)
    fmt = f"<4siI{len(buf) - _HEADER_STAMP.size}s"
    offset = estimate = len(buf) - 4
    for count in counts:
        part, offset, estimate = _float64_seq_format(offset, estimate, count)
        fmt += part
    return Struct(fmt + f"{estimate - offset}x"), bytes(buf[_HEADER_STAMP.size:])


def encode_joint_state(stamp_ns: int, frame_id: str, names: Sequence[str], position: Floats,
                       velocity: Floats, effort: Floats) -> bytes:
    """``sensor_msgs/msg/JointState``; any of the float arrays may be empty."""
    counts = (len(position), len(velocity), len(effort))
    layout, fixed = _joint_state_layout(frame_id, tuple(names), counts)
    sec, nanosec = divmod(stamp_ns, _NS_PER_S)
    return layout.pack(ENCAPSULATION, sec, nanosec, fixed, counts[0], *_floats(position),
                       counts[1], *_floats(velocity), counts[2], *_floats(effort))


@lru_cache(maxsize=64)
def _stamped_doubles_layout(frame_id: str, count: int):
    """Struct for a Header followed by ``count`` float64 (8-aligned), and its constant bytes."""
    buf = _header_tail(frame_id)
    _put_pad(buf, 8)
    fixed = bytes(buf[_HEADER_STAMP.size:])
    return Struct(f"<4siI{len(fixed)}s{count}d"), fixed


def encode_wrench_stamped(stamp_ns: int, frame_id: str, force3: Floats, torque3: Floats) -> bytes:
    """``geometry_msgs/msg/WrenchStamped``: force [N] and torque [N m], 3 values each."""
    layout, fixed = _stamped_doubles_layout(frame_id, 6)
    sec, nanosec = divmod(stamp_ns, _NS_PER_S)
    return layout.pack(ENCAPSULATION, sec, nanosec, fixed, *_floats(force3), *_floats(torque3))


def encode_pose_stamped(stamp_ns: int, frame_id: str, pos3: Floats, quat_xyzw: Floats) -> bytes:
    """``geometry_msgs/msg/PoseStamped``: position [m] (x, y, z), orientation quaternion (x, y, z, w)."""
    layout, fixed = _stamped_doubles_layout(frame_id, 7)
    sec, nanosec = divmod(stamp_ns, _NS_PER_S)
    return layout.pack(ENCAPSULATION, sec, nanosec, fixed, *_floats(pos3), *_floats(quat_xyzw))


@lru_cache(maxsize=64)
def _multi_array_layout(label: str | None, count: int):
    """Struct and constant bytes (the MultiArrayLayout) of one Float64MultiArray shape."""
    buf = bytearray(ENCAPSULATION)
    if label is None:
        _put_length(buf, 0)
    else:
        _put_length(buf, 1)
        _put_string(buf, label)
        _put_pad(buf, 4)
        buf += _U32.pack(count) + _U32.pack(count)  # size, stride
    buf += _U32.pack(0)  # data_offset
    fixed = bytes(buf[4:])
    fmt, offset, estimate = _float64_seq_format(len(fixed), len(fixed), count)
    return Struct(f"<4s{len(fixed)}s{fmt}{estimate - offset}x"), fixed


def encode_float64_multi_array(data: Floats, labels: str | Sequence[str] | None = None) -> bytes:
    """``std_msgs/msg/Float64MultiArray`` with data_offset 0.

    Without ``labels`` the layout has no dimension. With ``labels`` it has one dimension of size
    and stride ``len(data)`` whose label is ``labels`` (a sequence is joined with ``","``).
    """
    label = labels if labels is None or isinstance(labels, str) else ",".join(labels)
    count = len(data)
    layout, fixed = _multi_array_layout(label, count)
    return layout.pack(ENCAPSULATION, fixed, count, *_floats(data))


def encode_float64(x: float) -> bytes:
    """``std_msgs/msg/Float64``."""
    return _FLOAT64.pack(ENCAPSULATION, x)


def encode_bool(x: bool) -> bytes:
    """``std_msgs/msg/Bool`` (padded to 4 bytes as rmw_fastrtps does, with zeros)."""
    return ENCAPSULATION + (b"\x01\x00\x00\x00" if x else b"\x00\x00\x00\x00")


def encode_string(s: str) -> bytes:
    """``std_msgs/msg/String``."""
    buf = bytearray(ENCAPSULATION)
    _put_string(buf, s)
    return bytes(buf)


def encode_clock(stamp_ns: int) -> bytes:
    """``rosgraph_msgs/msg/Clock``."""
    return _HEADER_STAMP.pack(ENCAPSULATION, *divmod(stamp_ns, _NS_PER_S))


Status = tuple[int, str, str, str, Sequence[tuple[str, str]]]
"""One ``diagnostic_msgs/msg/DiagnosticStatus``: (level, name, message, hardware_id, [(key, value)])."""


def encode_diagnostic_array(stamp_ns: int, statuses: Sequence[Status]) -> bytes:
    """``diagnostic_msgs/msg/DiagnosticArray`` with an empty frame_id.

    ``level`` is 0 OK, 1 WARN, 2 ERROR or 3 STALE.
    """
    buf = _header_tail("")
    _HEADER_STAMP.pack_into(buf, 0, ENCAPSULATION, *divmod(stamp_ns, _NS_PER_S))
    _put_length(buf, len(statuses))
    for level, name, message, hardware_id, values in statuses:
        buf.append(level)
        _put_string(buf, name)
        _put_string(buf, message)
        _put_string(buf, hardware_id)
        _put_length(buf, len(values))
        for key, value in values:
            _put_string(buf, key)
            _put_string(buf, value)
    return bytes(buf)
