"""bag/wire.py's remembered layouts: a checked reader that has accepted a message shape reads the next message
of that shape in one struct call (``_Layout``). It must give exactly what parsing gives -- the same values bit for
bit, the same Malformed reason -- for every message, of a remembered shape or not: checked here against the
parsing path (the layouts forgotten before each read) on many shapes and on byte-level mutations."""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from kiro_hydraulic import topics as T
from kiro_hydraulic.bag import cdr, wire
from kiro_hydraulic.bag.wire import Malformed

NAMES = tuple(n.encode() for n in T.JOINT_NAMES)
ALL = ("position", "velocity", "effort")


def read(fn, buf, *args, remembered: bool):
    """``fn(buf, *args)`` as a value or the Malformed reason; ``remembered``: with the layouts it has learnt,
    else every layout forgotten first (the parsing path)."""
    if not remembered:
        wire._LAYOUTS.clear()
    try:
        out = fn(buf, *args)
    except Malformed as err:
        return ("malformed", err.reason, err.stamp_ns)
    return out


def same(a, b) -> bool:
    if isinstance(a, tuple) and a and a[0] == "malformed":
        return a == b
    a = a if isinstance(a, tuple) else (a,)
    b = b if isinstance(b, tuple) else (b,)
    return len(a) == len(b) and all(
        (isinstance(x, np.ndarray) and isinstance(y, np.ndarray) and x.dtype == y.dtype
         and np.array_equal(x.view(np.uint64), y.view(np.uint64))) or (not isinstance(x, np.ndarray) and x == y)
        for x, y in zip(a, b, strict=True))


READERS = {
    "joint_states": (wire.read_joint_state, (NAMES, ("position",), True)),
    "joint_reference": (wire.read_joint_state, (NAMES, ALL, True)),
    "wrench": (wire.read_stamped_doubles, (6, True)),
    "pose": (wire.read_stamped_doubles, (7, True)),
    "pressures": (wire.read_float64_multi_array, (12, True)),
    "joint_states (bag)": (wire.read_joint_state, (NAMES, ("position",), False)),
}


def samples(kind: str, rng) -> list[bytes]:
    """Valid messages of ``kind`` in several shapes (values, frame ids, names, lengths, empty fields)."""
    out = []
    for i in range(12):
        v = rng.normal(size=12) * 10.0 ** rng.integers(-3, 6)
        if kind.startswith("joint_states"):
            out.append(cdr.encode_joint_state(i * 1_000_000, "", T.JOINT_NAMES, v[:6], (), v[6:]))
        elif kind == "joint_reference":
            out.append(cdr.encode_joint_state(i * 1_000_000, "", T.JOINT_NAMES, v[:6], v[6:], v[:6] * 2))
        elif kind in ("wrench", "pose"):
            frame = ["base_link", "", "tool0"][i % 3]
            out.append(cdr.encode_wrench_stamped(i, frame, v[:3], v[3:6]) if kind == "wrench"
                       else cdr.encode_pose_stamped(i, frame, v[:3], v[3:7]))
        else:
            out.append(cdr.encode_float64_multi_array(v, T.PRESSURE_LABELS))
    # other shapes of the same type: other names, fewer joints, a frame id, a velocity present
    msg = JointState(name=[n + "x" for n in T.JOINT_NAMES], position=list(range(6)), effort=list(range(6)))
    out.append(bytes(serialize_message(msg)))
    msg = JointState(name=list(T.JOINT_NAMES[:5]), position=[0.1] * 5)
    out.append(bytes(serialize_message(msg)))
    msg = JointState(name=list(T.JOINT_NAMES), position=[0.1] * 6, velocity=[0.2] * 6, effort=[])
    msg.header.frame_id = "arm"
    out.append(bytes(serialize_message(msg)))
    return out


@pytest.mark.parametrize("kind", sorted(READERS))
def test_a_remembered_layout_reads_every_message_as_parsing_does(kind):
    fn, args = READERS[kind]
    rng = np.random.default_rng(7)
    bufs = samples(kind, rng)
    learnt = 0
    for buf in bufs:
        ref = read(fn, buf, *args, remembered=False)
        read(fn, buf, *args, remembered=True)  # learnt, if accepted
        learnt += bool(wire._LAYOUTS)
        got = read(fn, buf, *args, remembered=True)
        assert same(got, ref), (kind, got, ref)
    assert learnt >= 12, "the valid messages' layouts were not remembered: the fast path was not exercised"


@pytest.mark.parametrize("kind", sorted(READERS))
def test_a_mutated_message_of_a_remembered_shape_reads_as_parsing_reads_it(kind):
    """Flip, truncate or extend a remembered message anywhere (its stamp, names, lengths, values, padding): with
    the layout remembered the reader says exactly what the parsing path says -- values or the reason."""
    fn, args = READERS[kind]
    rng = np.random.default_rng(11)
    base = samples(kind, rng)[0]
    fast = 0
    for trial in range(600):
        buf = bytearray(base)
        if trial % 10 == 0:
            buf = buf[: rng.integers(0, len(buf))]
        elif trial % 10 == 1:
            buf += bytes(rng.integers(0, 256, rng.integers(1, 16), dtype=np.uint8))
        else:
            for _ in range(rng.integers(1, 4)):
                buf[rng.integers(0, len(buf))] ^= 1 << int(rng.integers(0, 8))
        if trial % 7 == 0:  # a NaN or an Inf among the values
            lay = wire._LAYOUTS.get(next(iter(wire._LAYOUTS), None)) if wire._LAYOUTS else None
            if lay is not None and len(buf) == len(base):
                off = len(base) - 8 * (1 + trial % 3)
                buf[off:off + 8] = np.array([np.nan if trial % 2 else np.inf]).tobytes()
        buf = bytes(buf)
        ref = read(fn, buf, *args, remembered=False)
        read(fn, base, *args, remembered=True)  # the base shape remembered
        fast += wire._known_layout(next(k for k, _n in wire._LAYOUTS), buf) is not None
        got = read(fn, buf, *args, remembered=True)
        assert same(got, ref), (kind, trial, got, ref)
    assert fast > 100, "too few mutations kept the remembered shape: the fast path was not exercised"


def test_the_remembered_layouts_stay_bounded_under_a_flood_of_shapes():
    for n in range(1, 600):
        msg = JointState(name=list(T.JOINT_NAMES), position=[0.0] * 6)
        msg.header.frame_id = "f" * n
        wire.read_joint_state(bytes(serialize_message(msg)), NAMES, ("position",))
    assert len(wire._LAYOUTS) <= wire._MAX_LAYOUTS
