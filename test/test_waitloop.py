"""The wait-set loop (nodes/waitloop.py): polled subscriptions (``WaitLoop.set_polled``: the realtime controller
takes its inputs at its tick instead of waking on each arrival, docs/decisions/0016) and the time source's /clock."""

from __future__ import annotations

import time

import pytest

from kiro_hydraulic.bag import cdr
from kiro_hydraulic.bag.msgdefs import message_class
from kiro_hydraulic.nodes.qos import ENCODER_CHAIN, RELIABLE
from kiro_hydraulic.nodes.waitloop import WaitLoop

pytestmark = pytest.mark.graph  # an rclpy context and DDS delivery (in-process)

SCHEMA = "std_msgs/msg/Float64MultiArray"


@pytest.fixture()
def node():
    import rclpy
    from ros_procs import ros_env

    ctx = rclpy.Context()
    rclpy.init(args=["--ros-args"], context=ctx, domain_id=int(ros_env()["ROS_DOMAIN_ID"]))
    n = rclpy.create_node("test_waitloop", context=ctx)
    yield n
    n.destroy_node()
    rclpy.shutdown(context=ctx)


def test_a_polled_subscription_wakes_no_pass_and_poll_takes_its_whole_queue_in_order(node):
    loop = WaitLoop(node)
    polled, witness = [], []
    loop.subscribe("/poll_me", SCHEMA, lambda buf, _info: polled.append(buf), ENCODER_CHAIN)
    loop.subscribe("/poll_me", SCHEMA, lambda buf, _info: witness.append(buf), RELIABLE)
    loop.set_polled(["/poll_me"])
    assert len(loop.polled) == 2  # both subscriptions are on the topic: keep the witness in the wait set
    loop.polled = [s for s in loop.polled if s.qos_profile.depth == ENCODER_CHAIN.depth]
    loop.group.invalidate()
    pub = node.create_publisher(message_class(SCHEMA), "/poll_me", RELIABLE)
    deadline = time.monotonic() + 30
    while pub.get_subscription_count() < 2:
        assert time.monotonic() < deadline, "the subscriptions never matched"
        time.sleep(0.01)
    payloads = [cdr.encode_float64_multi_array([float(i)]) for i in range(50)]
    for buf in payloads:
        pub.publish(buf)
    while len(witness) < len(payloads):  # delivered to the witness, which is in the wait set
        assert time.monotonic() < deadline, f"the witness got {len(witness)} of {len(payloads)}"
        loop.spin_once(0.05)
    loop.spin_once(0.05)  # passes leave the polled queue alone, ready or not
    assert polled == []
    while len(polled) < len(payloads):
        assert time.monotonic() < deadline, f"poll took {len(polled)} of {len(payloads)}"
        loop.poll()
    assert polled == payloads  # every sample, in order (what the encoder rate check needs)
    loop.close()


@pytest.fixture()
def sim_time_node():
    import rclpy
    from rclpy.parameter import Parameter
    from ros_procs import ros_env

    ctx = rclpy.Context()
    rclpy.init(args=["--ros-args"], context=ctx, domain_id=int(ros_env()["ROS_DOMAIN_ID"]))
    n = rclpy.create_node("test_waitloop_clock", context=ctx,
                          parameter_overrides=[Parameter("use_sim_time", Parameter.Type.BOOL, True)])
    yield n
    n.destroy_node()
    rclpy.shutdown(context=ctx)


def test_the_time_source_clock_is_taken_raw_and_sets_the_newest_good_time_and_counts_bad_ones(sim_time_node):
    """rclpy's /clock subscription is taken raw (no Clock and Time message per sample); the node's clock reads
    what rclpy's own callback would have set, and a negative or undecodable /clock is counted, never set."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    node = sim_time_node
    loop = WaitLoop(node)
    clock_subs = [s for s in node.subscriptions if s.topic_name == "/clock"]
    assert len(clock_subs) == 1 and loop._is_time_source(clock_subs[0])
    pub = node.create_publisher(Clock, "/clock", QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    deadline = time.monotonic() + 30
    while pub.get_subscription_count() < 1:
        assert time.monotonic() < deadline, "the time source never matched"
        time.sleep(0.01)

    def spin_until(cond, what):
        while not cond():
            assert time.monotonic() < deadline, what
            loop.spin_once(0.05)

    def now_ns() -> int:
        return node.get_clock().now().nanoseconds

    pub.publish(cdr.encode_clock(12_345_678_901))
    spin_until(lambda: now_ns() == 12_345_678_901, "the clock was never set")
    for bad in (b"\x00\x01\x00\x00" + (-5).to_bytes(4, "little", signed=True) + bytes(4),  # a negative second
                b"\x00\x01\x00\x00\x01"):  # truncated
        errors = loop.errors
        pub.publish(bad)
        spin_until(lambda e=errors: loop.errors > e, f"{bad!r} was not counted")
        assert now_ns() == 12_345_678_901  # and not set
    pub.publish(cdr.encode_clock(13_000_000_005))
    spin_until(lambda: now_ns() == 13_000_000_005, "a later good /clock was not set")
    loop.close()
