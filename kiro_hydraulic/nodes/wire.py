"""Decoders for the raw CDR messages the nodes take (the inverse of :mod:`kiro_hydraulic.bag.cdr`).

The nodes publish with the hand encoders of ``bag.cdr`` and subscribe with ``raw=True``; these
functions read the few fields each node needs straight from the bytes with ``struct`` (a few µs,
against ≈ 23 µs for ``rclpy.serialization.deserialize_message`` of a JointState, see
docs/architecture.md). float64 values are copied bit for bit, so nothing is lost at the boundary.
Offsets are relative to the payload after the 4-byte encapsulation header (plain CDR, little endian).
"""

from __future__ import annotations

from struct import Struct

import numpy as np

_U32 = Struct("<I")
_STAMP = Struct("<iI")
_NS = 1_000_000_000


def stamp_ns(buf: bytes) -> int:
    """Header stamp [ns] of any message that starts with a std_msgs/Header (or a Clock)."""
    sec, nanosec = _STAMP.unpack_from(buf, 4)
    return sec * _NS + nanosec


def _align(off: int, n: int) -> int:
    return off + (-(off - 4) % n)


def _skip_string(buf: bytes, off: int) -> int:
    off = _align(off, 4)
    return off + 4 + _U32.unpack_from(buf, off)[0]


def _f64_seq(buf: bytes, off: int) -> tuple[np.ndarray, int]:
    off = _align(off, 4)
    n = _U32.unpack_from(buf, off)[0]
    off += 4
    if not n:
        return np.zeros(0), off
    off = _align(off, 8)
    return np.array(Struct(f"<{n}d").unpack_from(buf, off)), off + 8 * n


def joint_state(buf: bytes) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
    """sensor_msgs/JointState -> (stamp [ns], position, velocity, effort)."""
    ns, _, pos, vel, eff = joint_state_named(buf)
    return ns, pos, vel, eff


def joint_state_named(buf: bytes) -> tuple[int, tuple[bytes, ...], np.ndarray, np.ndarray, np.ndarray]:
    """sensor_msgs/JointState -> (stamp [ns], names (raw bytes, NUL dropped), position, velocity, effort)."""
    return joint_state_sized(buf)[:5]


def joint_state_sized(buf: bytes):
    """:func:`joint_state_named` + the offset where the message ends (the rest of ``buf`` is not part of it)."""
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
    pos, off = _f64_seq(buf, off)
    vel, off = _f64_seq(buf, off)
    eff, off = _f64_seq(buf, off)
    return stamp_ns(buf), tuple(names), pos, vel, eff, off


def float64_multi_array(buf: bytes) -> np.ndarray:
    """std_msgs/Float64MultiArray -> data (the layout is skipped)."""
    return float64_multi_array_sized(buf)[0]


def float64_multi_array_sized(buf: bytes) -> tuple[np.ndarray, int]:
    """:func:`float64_multi_array` + the offset where the message ends."""
    off = 4
    n_dims = _U32.unpack_from(buf, off)[0]
    off += 4
    for _ in range(n_dims):
        off = _skip_string(buf, off)
        off = _align(off, 4) + 8  # size, stride
    off = _align(off, 4) + 4  # data_offset
    return _f64_seq(buf, off)


def wrench_stamped(buf: bytes) -> tuple[int, np.ndarray]:
    """geometry_msgs/WrenchStamped -> (stamp [ns], [Fx, Fy, Fz, Mx, My, Mz])."""
    return wrench_stamped_sized(buf)[:2]


def wrench_stamped_sized(buf: bytes) -> tuple[int, np.ndarray, int]:
    """:func:`wrench_stamped` + the offset where the message ends."""
    off = _align(_skip_string(buf, 12), 8)
    return stamp_ns(buf), np.array(Struct("<6d").unpack_from(buf, off)), off + 48
