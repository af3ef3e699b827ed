"""Reading the graph's CDR messages back (the inverse of :mod:`kiro_hydraulic.bag.cdr`).

Two kinds of reader, both straight from the bytes with ``struct`` (a few µs, against ≈ 23 µs for
``rclpy.serialization.deserialize_message`` of a JointState); float64 values are copied bit for bit:

* the field readers (``joint_state``, ``wrench_stamped``, ``float64_multi_array``, ``stamp_ns``, the
  ``*_sized`` variants with the offset where the message ends) trust the bytes: for messages this
  project wrote (tests, the probe, fault injection);
* the checked readers (``read_*``) trust nothing: a message that is not of the type, or whose fields
  have the wrong length, raises :class:`Malformed` with the reason. They are what each topic's decoder
  in the topic table (``topics.Topic.decode``) is made of, used by the nodes' inputs and the bag readers.
  With ``finite`` (the default: a node input) a NaN or ±Inf value is malformed too; a bag reader asks
  without it (a run that went non-finite is reported, not refused).

Offsets are relative to the payload after the 4-byte encapsulation header (plain CDR, little endian).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from struct import Struct

import numpy as np

from .cdr import ENCAPSULATION

_U32 = Struct("<I")
_STAMP = Struct("<iI")
_F64 = Struct("<d")
_NS = 1_000_000_000
_UNDECODABLE = (struct.error, IndexError, ValueError, MemoryError, OverflowError)
"""What the field readers raise on bytes that are not the message they read."""


class Malformed(ValueError):
    """A message that must not be used: ``reason`` (a short fixed text, counted per topic by the nodes),
    ``stamp_ns`` (its stamp when that much could be read), ``detail`` (a longer text for a person)."""

    def __init__(self, reason: str, stamp_ns: int | None = None, detail: str | None = None):
        super().__init__(reason)
        self.reason = reason
        self.stamp_ns = stamp_ns
        self.detail = detail or reason


# --- field readers ----------------------------------------------------------------------------------
def stamp_ns(buf: bytes) -> int:
    """Header stamp [ns] of any message that starts with a std_msgs/Header (or a Clock)."""
    sec, nanosec = _STAMP.unpack_from(buf, 4)
    return sec * _NS + nanosec


def _align(off: int, n: int) -> int:
    return off + (-(off - 4) % n)


def _skip_string(buf: bytes, off: int) -> int:
    off = _align(off, 4)
    return off + 4 + _U32.unpack_from(buf, off)[0]


def _f64_span(buf: bytes, off: int) -> tuple[int, int, int]:
    """A sequence<float64> at ``off``: (offset of its first value, its length, the offset after it)."""
    off = _align(off, 4)
    n = _U32.unpack_from(buf, off)[0]
    off += 4
    if not n:
        return off, 0, off
    off = _align(off, 8)
    if off + 8 * n > len(buf):
        raise ValueError("sequence beyond the buffer")
    return off, n, off + 8 * n


def _f64_seq(buf: bytes, off: int) -> tuple[np.ndarray, int]:
    lo, n, off = _f64_span(buf, off)
    return (np.frombuffer(buf, "<f8", n, lo).copy() if n else np.zeros(0)), off


class _Layout:
    """The byte layout of one message shape the checked readers have accepted: its length, the bytes that are
    neither the stamp nor float64 values (frame_id, names, sequence lengths, padding) and where the values
    are. A message of the same length with the same such bytes has the same fields, so its values are read
    in one ``struct`` call without parsing it again (a JointState: ~4 µs instead of ~18 µs; the realtime
    graph reads ~10 inputs a period). Anything else takes the parsing path, which is the reference."""

    __slots__ = ("fixed", "static", "values", "counts")

    def __init__(self, buf: bytes, spans: list[tuple[int, int]], stamped: bool):
        cuts = sorted([(4, 12)] if stamped else []) + [(lo, lo + 8 * n) for lo, n in spans if n]
        cuts.sort()
        self.fixed, at = [], 0
        for lo, hi in cuts:
            if lo > at:
                self.fixed.append((at, lo))
            at = max(at, hi)
        if at < len(buf):
            self.fixed.append((at, len(buf)))
        self.static = self._static(buf)
        fmt, at = "<", 0
        for lo, n in spans:
            if n:
                fmt += f"{lo - at}x{n}d"
                at = lo + 8 * n
        self.values = Struct(fmt)
        self.counts = tuple(n for _lo, n in spans)

    def _static(self, buf: bytes) -> bytes:
        return b"".join([buf[a:b] for a, b in self.fixed])

    def read(self, buf: bytes, finite: bool, ns: int | None) -> list[np.ndarray]:
        vals = self.values.unpack_from(buf)
        if finite and not all(map(math.isfinite, vals)):
            raise Malformed("non-finite", ns)
        out, at = [], 0
        for n in self.counts:
            out.append(np.array(vals[at:at + n]) if n else np.zeros(0))
            at += n
        return out


_LAYOUTS: dict = {}
_MAX_LAYOUTS = 256


def _known_layout(key, buf: bytes) -> _Layout | None:
    lay = _LAYOUTS.get((key, len(buf)))
    return lay if lay is not None and lay._static(buf) == lay.static else None


def _remember_layout(key, buf: bytes, spans: list[tuple[int, int]], stamped: bool) -> None:
    if len(_LAYOUTS) >= _MAX_LAYOUTS:  # a flood of odd shapes (fuzzing) must not grow it without bound
        _LAYOUTS.clear()
    _LAYOUTS[(key, len(buf))] = _Layout(buf, spans, stamped)


def joint_state(buf: bytes) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
    """sensor_msgs/JointState -> (stamp [ns], position, velocity, effort)."""
    ns, _, pos, vel, eff = joint_state_named(buf)
    return ns, pos, vel, eff


def joint_state_named(buf: bytes) -> tuple[int, tuple[bytes, ...], np.ndarray, np.ndarray, np.ndarray]:
    """sensor_msgs/JointState -> (stamp [ns], names (raw bytes, NUL dropped), position, velocity, effort)."""
    return joint_state_sized(buf)[:5]


def joint_state_sized(buf: bytes):
    """:func:`joint_state_named` + the offset where the message ends (the rest of ``buf`` is not part of it)."""
    names, spans, off = joint_state_spans(buf)
    pos, vel, eff = ((np.frombuffer(buf, "<f8", n, lo).copy() if n else np.zeros(0)) for lo, n in spans)
    return stamp_ns(buf), names, pos, vel, eff, off


def joint_state_spans(buf: bytes) -> tuple[tuple[bytes, ...], list[tuple[int, int]], int]:
    """sensor_msgs/JointState -> (names, [(offset, length)] of position, velocity and effort, end offset)."""
    off = _skip_string(buf, 12)  # frame_id
    off = _align(off, 4)
    n_names = _U32.unpack_from(buf, off)[0]
    off += 4
    names = []
    for _ in range(n_names):
        off = _align(off, 4)
        n = _U32.unpack_from(buf, off)[0]
        names.append(buf[off + 4:off + 3 + n])
        off += 4 + n
    spans = []
    for _ in range(3):
        lo, n, off = _f64_span(buf, off)
        spans.append((lo, n))
    return tuple(names), spans, off


def float64_multi_array(buf: bytes) -> np.ndarray:
    """std_msgs/Float64MultiArray -> data (the layout is skipped)."""
    return float64_multi_array_sized(buf)[0]


def float64_multi_array_sized(buf: bytes) -> tuple[np.ndarray, int]:
    """:func:`float64_multi_array` + the offset where the message ends."""
    lo, n, end = _float64_multi_array_span(buf)
    return (np.frombuffer(buf, "<f8", n, lo).copy() if n else np.zeros(0)), end


def _float64_multi_array_span(buf: bytes) -> tuple[int, int, int]:
    off = 4
    n_dims = _U32.unpack_from(buf, off)[0]
    off += 4
    for _ in range(n_dims):
        off = _skip_string(buf, off)
        off = _align(off, 4) + 8  # size, stride
    off = _align(off, 4) + 4  # data_offset
    return _f64_span(buf, off)


def wrench_stamped(buf: bytes) -> tuple[int, np.ndarray]:
    """geometry_msgs/WrenchStamped -> (stamp [ns], [Fx, Fy, Fz, Mx, My, Mz])."""
    return wrench_stamped_sized(buf)[:2]


def wrench_stamped_sized(buf: bytes) -> tuple[int, np.ndarray, int]:
    """:func:`wrench_stamped` + the offset where the message ends."""
    return _stamped_doubles_sized(buf, 6)


def _stamped_doubles_sized(buf: bytes, n: int) -> tuple[int, np.ndarray, int]:
    """A Header then ``n`` float64 (WrenchStamped: 6, PoseStamped: 7) -> (stamp, values, end offset)."""
    off = _align(_skip_string(buf, 12), 8)
    return stamp_ns(buf), np.array(Struct(f"<{n}d").unpack_from(buf, off)), off + 8 * n


# --- checked readers --------------------------------------------------------------------------------
def _stamp(buf: bytes) -> int:
    """The header stamp [ns] of a message claimed to start with one; Malformed if it cannot."""
    if buf[:4] != ENCAPSULATION:
        raise Malformed("undecodable")
    try:
        sec, nanosec = _STAMP.unpack_from(buf, 4)
    except struct.error:
        raise Malformed("undecodable") from None
    if sec < 0 or nanosec >= _NS:
        raise Malformed("bad stamp")
    return sec * _NS + nanosec


def _no_tail(buf: bytes, end: int, ns: int | None) -> None:
    """Bytes after the message's end beyond the ≤ 8 bytes of padding a writer adds (rclpy's serializer: up to 8,
    after an empty last sequence): not a message of this type (a writer of another type, a damaged payload)."""
    if len(buf) - end > 8:
        raise Malformed("undecodable", ns)


def _length(a: np.ndarray, n: int, ns: int | None) -> None:
    if len(a) != n:
        raise Malformed("wrong length", ns, f"has {len(a)} values, expected {n}")


def check_finite(a, ns: int | None = None) -> None:
    """Malformed ("non-finite") unless every value of ``a`` is finite."""
    if not np.isfinite(a).all():
        raise Malformed("non-finite", ns)


def read_joint_state(buf: bytes, names: tuple[bytes, ...], need: Sequence[str] = ("position",), finite: bool = True):
    """A JointState of the joints ``names`` (encoded, in order) -> (stamp [ns], position, velocity, effort).

    Fields in ``need`` must hold ``len(names)`` values, the others that many or none."""
    ns = _stamp(buf)
    key = ("joint_state", names, tuple(need))
    lay = _known_layout(key, buf)
    if lay is not None:
        return (ns, *lay.read(buf, finite, ns))
    try:
        got, spans, end = joint_state_spans(buf)
    except _UNDECODABLE:
        raise Malformed("undecodable", ns) from None
    _no_tail(buf, end, ns)
    if got != names:
        raise Malformed("wrong joint names", ns)
    arrays = [np.frombuffer(buf, "<f8", n, lo).copy() if n else np.zeros(0) for lo, n in spans]
    for field, a in zip(("position", "velocity", "effort"), arrays, strict=True):
        if field in need or len(a):
            _length(a, len(names), ns)
        if finite:
            check_finite(a, ns)
    _remember_layout(key, buf, spans, stamped=True)
    return (ns, *arrays)


def read_stamped_doubles(buf: bytes, n: int, finite: bool = True) -> tuple[int, np.ndarray]:
    """A WrenchStamped (``n`` = 6: force, torque) or PoseStamped (7: position, quaternion x y z w) ->
    (stamp [ns], the ``n`` values)."""
    ns = _stamp(buf)
    key = ("stamped_doubles", n)
    lay = _known_layout(key, buf)
    if lay is not None:
        return ns, lay.read(buf, finite, ns)[0]
    try:
        _, values, end = _stamped_doubles_sized(buf, n)
    except _UNDECODABLE:
        raise Malformed("undecodable", ns) from None
    _no_tail(buf, end, ns)
    if finite:
        check_finite(values, ns)
    _remember_layout(key, buf, [(end - 8 * n, n)], stamped=True)
    return ns, values


def read_float64_multi_array(buf: bytes, n: int, finite: bool = True) -> np.ndarray:
    """A Float64MultiArray of exactly ``n`` values (no stamp)."""
    if buf[:4] != ENCAPSULATION:
        raise Malformed("undecodable")
    key = ("float64_multi_array", n)
    lay = _known_layout(key, buf)
    if lay is not None:
        return lay.read(buf, finite, None)[0]
    try:
        lo, m, end = _float64_multi_array_span(buf)
    except _UNDECODABLE:
        raise Malformed("undecodable") from None
    data = np.frombuffer(buf, "<f8", m, lo).copy() if m else np.zeros(0)
    _no_tail(buf, end, None)
    _length(data, n, None)
    if finite:
        check_finite(data)
    _remember_layout(key, buf, [(lo, m)], stamped=False)
    return data


def read_float64(buf: bytes, finite: bool = True) -> float:
    """A std_msgs/Float64 -> its value."""
    if buf[:4] != ENCAPSULATION:
        raise Malformed("undecodable")
    try:
        x = _F64.unpack_from(buf, 4)[0]
    except struct.error:
        raise Malformed("undecodable") from None
    _no_tail(buf, 12, None)
    if finite:
        check_finite(x)
    return x


def read_bool(buf: bytes) -> bool:
    """A std_msgs/Bool -> its value (the byte must be 0 or 1)."""
    if len(buf) < 5 or len(buf) > 8 or buf[:4] != ENCAPSULATION or buf[4] > 1:
        raise Malformed("undecodable")
    return bool(buf[4])


def read_time(buf: bytes) -> int:
    """A message that is one builtin_interfaces/Time (rosgraph_msgs/Clock) -> [ns] (sec ≥ 0, nanosec < 1e9)."""
    ns = _stamp(buf)
    _no_tail(buf, 12, ns)
    return ns
