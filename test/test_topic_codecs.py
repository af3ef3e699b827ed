"""Each topic's decoder in the topic table is the inverse of its encoder, reads what rclpy serializes, and
refuses what is not such a message; every topic a node or the bag summary reads has one."""

from __future__ import annotations

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Pose, PoseStamped, Quaternion, Vector3, Wrench, WrenchStamped
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64, Float64MultiArray, Header

from kiro_hydraulic import topics as T
from kiro_hydraulic.bag import cdr
from kiro_hydraulic.bag.wire import Malformed
from kiro_hydraulic.sim.recording import SIGNAL_TOPICS

RNG = np.random.default_rng(7)
NS = 12_345_678_901  # 12.345678901 s
STAMPED = {T.JOINT_STATES, T.WRENCH, T.EE_POSE, T.ESTIMATED, T.VALVE_COMMAND, T.JOINT_REFERENCE,
           T.EE_POSE_DESIRED, T.EE_POSE_COMMANDED}


def v(n: int) -> np.ndarray:
    return RNG.normal(size=n) * 10.0 ** RNG.integers(-6, 7, size=n)


VALUES = {
    T.JOINT_STATES: (v(6), v(6)),
    T.CHAMBER_PRESSURES: (v(6), v(6)),
    T.WRENCH: (v(6),),
    T.EE_POSE: (v(3), v(4)),
    T.WALL_POSITION: (2.2 + 1e-13,),
    T.ESTIMATED: (v(6), v(6), v(6)),
    T.VALVE_COMMAND: (v(6),),
    T.JOINT_REFERENCE: (v(6), v(6), v(6)),
    T.EE_POSE_DESIRED: (v(3), v(4)),
    T.EE_POSE_COMMANDED: (v(3), v(4)),
    T.TANK_STATE: (float("nan"), 0.5, 1.0, 0.0, 1.0, 0.0, 1.0),
    T.VALVES_ENABLED: (True,),
}
"""Values of every topic that has a decoder, as its encoder takes them (conventional variant: NaN energy)."""


def same(got, want) -> bool:
    return len(got) == len(want) and all(np.array_equal(np.asarray(a, float), np.asarray(b, float), equal_nan=True)
                                         for a, b in zip(got, want, strict=True))


def test_every_topic_a_node_or_the_summary_reads_has_a_decoder_and_a_sample_here():
    read = {t.name for t in T.TOPICS if t.readers} - {T.DIAGNOSTICS}  # /diagnostics: rclpy's message class
    assert read | set(SIGNAL_TOPICS) <= set(T.DECODE)
    assert set(T.DECODE) == set(VALUES)
    assert all(T.BY_NAME[name].encode is not None for name in T.DECODE)


@pytest.mark.parametrize("topic", sorted(VALUES))
def test_decode_is_the_inverse_of_encode_bit_for_bit(topic):
    values = VALUES[topic]
    got = T.DECODE[topic](T.ENCODE[topic](NS, *values))
    assert got[0] == (NS if topic in STAMPED else None)
    assert same(got[1:], values), (got, values)


def _header() -> Header:
    return Header(stamp=Time(sec=NS // 10**9, nanosec=NS % 10**9), frame_id=T.BASE_FRAME)


def _joints(pos=(), vel=(), eff=()) -> JointState:
    return JointState(header=_header(), name=list(T.JOINT_NAMES), position=list(pos), velocity=list(vel),
                      effort=list(eff))


def _pose(p, quat) -> PoseStamped:
    return PoseStamped(header=_header(), pose=Pose(position=Point(x=p[0], y=p[1], z=p[2]),
                                                   orientation=Quaternion(x=quat[0], y=quat[1], z=quat[2], w=quat[3])))


def rclpy_message(topic: str):
    """The message rclpy's users would publish on ``topic`` with :data:`VALUES` (another writer than ours)."""
    vals = VALUES[topic]
    if topic == T.JOINT_STATES:
        return _joints(vals[0], (), vals[1])
    if topic in (T.ESTIMATED, T.JOINT_REFERENCE):
        return _joints(*vals)
    if topic == T.VALVE_COMMAND:
        return _joints((), (), vals[0])
    if topic == T.WRENCH:
        w = vals[0]
        return WrenchStamped(header=_header(), wrench=Wrench(force=Vector3(x=w[0], y=w[1], z=w[2]),
                                                               torque=Vector3(x=w[3], y=w[4], z=w[5])))
    if topic in (T.EE_POSE, T.EE_POSE_DESIRED, T.EE_POSE_COMMANDED):
        return _pose(*vals)
    if topic == T.CHAMBER_PRESSURES:
        return Float64MultiArray(data=list(np.concatenate(vals)))
    if topic == T.TANK_STATE:
        return Float64MultiArray(data=list(vals))
    if topic == T.WALL_POSITION:
        return Float64(data=vals[0])
    return Bool(data=vals[0])


@pytest.mark.parametrize("topic", sorted(VALUES))
def test_decode_reads_what_rclpy_serializes(topic):
    got = T.DECODE[topic](serialize_message(rclpy_message(topic)))
    assert got[0] == (NS if topic in STAMPED else None)
    assert same(got[1:], VALUES[topic])


def reason(topic: str, buf: bytes, finite: bool = True) -> str:
    with pytest.raises(Malformed) as err:
        T.DECODE[topic](buf, finite)
    return err.value.reason


def test_what_is_not_the_topics_message_is_malformed_with_its_reason():
    q = np.zeros(6)
    js = T.ENCODE[T.JOINT_STATES]
    assert reason(T.JOINT_STATES, js(NS, q[:5], q)) == "wrong length"
    assert reason(T.JOINT_STATES, js(NS, q, q[:3])) == "wrong length"
    assert reason(T.JOINT_STATES, cdr.encode_joint_state(NS, "", ["a"] * 6, q, (), q)) == "wrong joint names"
    assert reason(T.JOINT_STATES, cdr.encode_joint_state(NS, "", T.JOINT_NAMES, q, q[:2], q)) == "wrong length"
    assert reason(T.ESTIMATED, T.ENCODE[T.ESTIMATED](NS, q, (), q)) == "wrong length"  # all three needed
    assert reason(T.VALVE_COMMAND, T.ENCODE[T.VALVE_COMMAND](NS, ())) == "wrong length"
    assert reason(T.CHAMBER_PRESSURES, cdr.encode_float64_multi_array(np.zeros(11))) == "wrong length"
    assert reason(T.TANK_STATE, cdr.encode_float64_multi_array(np.zeros(3))) == "wrong length"
    assert reason(T.EE_POSE, T.ENCODE[T.WRENCH](NS, q)) == "undecodable"  # 6 doubles, not 7
    assert reason(T.WRENCH, T.ENCODE[T.JOINT_STATES](NS, q, q)) == "undecodable"
    assert reason(T.WALL_POSITION, cdr.encode_bool(True)) == "undecodable"
    assert reason(T.VALVES_ENABLED, cdr.encode_float64(1.0)) == "undecodable"
    assert reason(T.WRENCH, b"\x00\x00\x00\x00" + T.ENCODE[T.WRENCH](NS, q)[4:]) == "undecodable"  # big endian
    assert reason(T.JOINT_STATES, js(NS, q, q)[:-9]) == "undecodable"
    assert reason(T.JOINT_STATES, js(-1, q, q)) == "bad stamp"


@pytest.mark.parametrize("topic", sorted(set(VALUES) - {T.VALVES_ENABLED}))  # a bool has no NaN
def test_a_non_finite_value_is_malformed_for_a_node_and_read_by_the_bag_summary(topic):
    vals = list(VALUES[topic])
    i = 1 if topic == T.TANK_STATE else 0  # the tank energy may be NaN (conventional variant): alpha then
    if np.ndim(vals[i]):
        vals[i] = np.array(vals[i], float)
        vals[i][-1] = np.inf
    else:
        vals[i] = float("nan")
    buf = T.ENCODE[topic](NS, *vals)
    assert reason(topic, buf) == "non-finite"
    assert same(T.DECODE[topic](buf, False)[1:], vals)
