"""The hand-written CDR encoders produce rclpy's serialization of the equivalent message."""

import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, Pose, PoseStamped, Quaternion, Vector3, Wrench, WrenchStamped
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64, Float64MultiArray, Header, MultiArrayDimension, MultiArrayLayout, String

from kiro_hydraulic.bag import cdr

# (stamp_ns, sec, nanosec): builtin_interfaces/Time splits with floor division.
STAMPS = [(0, 0, 0), (1, 0, 1), (1_700_000_000_123_456_789, 1_700_000_000, 123_456_789),
          (-1, -1, 999_999_999)]
# Lengths 0..9 move everything after the string through every alignment.
TEXTS = ["", "a", "ab", "abc", "abcd", "base_", "base_l", "base_li", "base_lin", "base_link"]


def assert_same_as_rclpy(ours: bytes, msg) -> None:
    """``ours`` equals ``serialize_message(msg)`` wherever rclpy's bytes are defined.

    Fast CDR leaves alignment padding (and the tail up to its size estimate) uninitialised, so
    rclpy's output has arbitrary bytes there. A differing byte is accepted only if ours is 0 there
    and rclpy ignores that byte: flipping it in rclpy's serialization deserializes to the same
    message. Data shifted by wrong alignment or lengths fails both checks.
    """
    ref = serialize_message(msg)
    assert len(ours) == len(ref), f"length {len(ours)} != rclpy's {len(ref)}"
    assert deserialize_message(ours, type(msg)) == msg
    for i in range(len(ref)):
        if ours[i] != ref[i]:
            flipped = bytearray(ref)
            flipped[i] ^= 0xFF
            assert ours[i] == 0, f"byte {i}: {ours[i]:#04x} != rclpy's {ref[i]:#04x}"
            assert deserialize_message(bytes(flipped), type(msg)) == msg, f"byte {i} is not padding"


def header(stamp, frame_id: str) -> Header:
    return Header(stamp=Time(sec=stamp[1], nanosec=stamp[2]), frame_id=frame_id)


def test_assert_same_as_rclpy_rejects_a_wrong_value_and_a_wrong_length():
    msg = String(data="abc")
    good = serialize_message(msg)
    with pytest.raises(AssertionError):
        assert_same_as_rclpy(good[:-1] + b"x", msg)
    with pytest.raises(AssertionError):
        assert_same_as_rclpy(good + b"\x00", msg)


@pytest.mark.parametrize("stamp", STAMPS)
@pytest.mark.parametrize("frame_id", TEXTS)
@pytest.mark.parametrize("names,position,velocity,effort", [
    ([], [], [], []),
    (["j1"], [0.5], [-0.25], [12.0]),
    (["a", "bb", "ccc"], [1.0, 2.0, 3.0], [], []),
    (["a", "bb", "ccc"], [], [1.0, 2.0, 3.0], []),
    (["a", "bb", "ccc"], [], [], [1.0, 2.0, 3.0]),
    (["a"], [1.0], [], [3.0]),
    ([f"joint_{i}" for i in range(1, 7)], [0.1 * i for i in range(6)], [-1.5] * 6,
     [1e6, -1e-6, 0.0, 7.0, 8.0, 9.0]),
])
def test_joint_state_matches_rclpy(stamp, frame_id, names, position, velocity, effort):
    msg = JointState(header=header(stamp, frame_id), name=names, position=position, velocity=velocity,
                     effort=effort)
    assert_same_as_rclpy(cdr.encode_joint_state(stamp[0], frame_id, names, position, velocity, effort), msg)


def test_joint_state_accepts_numpy_arrays_and_tuples():
    q = np.array([0.1, -0.2, 0.3, 0.4, -0.5, 0.6])
    names = tuple(f"j{i}" for i in range(6))
    msg = JointState(header=header(STAMPS[2], "base"), name=list(names), position=q.tolist(),
                     velocity=(2 * q).tolist(), effort=[])
    assert_same_as_rclpy(cdr.encode_joint_state(STAMPS[2][0], "base", names, q, 2 * q, np.empty(0)), msg)


def test_joint_state_shapes_do_not_share_cached_layouts():
    first = cdr.encode_joint_state(5, "f", ["a", "b"], [1.0, 2.0], [], [])
    cdr.encode_joint_state(5, "f", ["a", "bc"], [1.0, 2.0], [], [])
    cdr.encode_joint_state(5, "f", ["a", "b"], [1.0, 2.0], [3.0, 4.0], [])
    msg = JointState(header=header((5, 0, 5), "f"), name=["a", "b"], position=[1.0, 2.0])
    assert_same_as_rclpy(first, msg)
    assert cdr.encode_joint_state(5, "f", ["a", "b"], [1.0, 2.0], [], []) == first


@pytest.mark.parametrize("stamp", STAMPS)
@pytest.mark.parametrize("frame_id", TEXTS)
def test_wrench_stamped_matches_rclpy(stamp, frame_id):
    force, torque = (1.5, -2.0, 1e-9), (0.0, 4.25, -7.0)
    msg = WrenchStamped(header=header(stamp, frame_id),
                        wrench=Wrench(force=Vector3(x=force[0], y=force[1], z=force[2]),
                                      torque=Vector3(x=torque[0], y=torque[1], z=torque[2])))
    assert_same_as_rclpy(cdr.encode_wrench_stamped(stamp[0], frame_id, force, torque), msg)


@pytest.mark.parametrize("stamp", STAMPS)
@pytest.mark.parametrize("frame_id", TEXTS)
def test_pose_stamped_matches_rclpy(stamp, frame_id):
    pos, quat = np.array([0.5, -0.25, 1.125]), np.array([0.0, math.sqrt(0.5), 0.0, math.sqrt(0.5)])
    msg = PoseStamped(header=header(stamp, frame_id),
                      pose=Pose(position=Point(x=pos[0], y=pos[1], z=pos[2]),
                                orientation=Quaternion(x=quat[0], y=quat[1], z=quat[2], w=quat[3])))
    assert_same_as_rclpy(cdr.encode_pose_stamped(stamp[0], frame_id, pos, quat), msg)


@pytest.mark.parametrize("data", [[], [1.0], [1.0, -2.0, 3.5], list(np.linspace(-1, 1, 17))])
@pytest.mark.parametrize("labels,label",
                         [(None, None)] + [(t, t) for t in TEXTS[:6]] + [(["p_a", "p_b"], "p_a,p_b")])
def test_float64_multi_array_matches_rclpy(data, labels, label):
    dims = [] if label is None else [MultiArrayDimension(label=label, size=len(data), stride=len(data))]
    msg = Float64MultiArray(layout=MultiArrayLayout(dim=dims, data_offset=0), data=data)
    assert_same_as_rclpy(cdr.encode_float64_multi_array(data, labels), msg)


@pytest.mark.parametrize("x", [0.0, -1.5, 1e300, math.inf, -math.inf, 5e-324])
def test_float64_matches_rclpy(x):
    assert_same_as_rclpy(cdr.encode_float64(x), Float64(data=x))


@pytest.mark.parametrize("x", [True, False])
def test_bool_matches_rclpy(x):
    assert_same_as_rclpy(cdr.encode_bool(x), Bool(data=x))


@pytest.mark.parametrize("text", TEXTS + ["x" * 1000, "line\nbreak\ttab"])
def test_string_matches_rclpy(text):
    assert_same_as_rclpy(cdr.encode_string(text), String(data=text))


@pytest.mark.parametrize("stamp", STAMPS)
def test_clock_matches_rclpy(stamp):
    assert_same_as_rclpy(cdr.encode_clock(stamp[0]), Clock(clock=Time(sec=stamp[1], nanosec=stamp[2])))


@pytest.mark.parametrize("statuses", [
    [],
    [(0, "", "", "", [])],
    [(1, "valve", "spool stuck", "hw0", [("pressure_bar", "201.5")])],
    [(2, "pump", "overheat", "", [("a", ""), ("bb", "x"), ("ccc", "yyyy")]),
     (3, "contact", "lost", "ft_sensor", []),
     (0, "abcde", "ok", "h", [("key", "value")])],
])
@pytest.mark.parametrize("stamp", STAMPS[:3])
def test_diagnostic_array_matches_rclpy(stamp, statuses):
    msg = DiagnosticArray(header=header(stamp, ""), status=[
        DiagnosticStatus(level=bytes([level]), name=name, message=message, hardware_id=hw,
                         values=[KeyValue(key=k, value=v) for k, v in values])
        for level, name, message, hw, values in statuses])
    assert_same_as_rclpy(cdr.encode_diagnostic_array(stamp[0], statuses), msg)
