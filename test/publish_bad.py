"""Test publisher process: malformed messages on every topic a graph node subscribes to.

    python test/publish_bad.py N PERIOD_S

Per round (N rounds, PERIOD_S apart), serialized by rclpy itself, header stamp 0 (never a period a
running lockstep graph waits for):
joint_states: NaN position, 5 positions, wrong joint names; wrench: +Inf force;
joint_states_estimated: NaN velocity; joint_reference: 5 accelerations; chamber_pressures: 11
values; valve_command: NaN, 5 values. Waits (≤ 60 s) until every topic has its graph readers
matched (argument counts below), then, once every reader has acknowledged them (≤ 10 s per topic),
prints one JSON line with what it sent per topic and whether all was acknowledged.
"""

import json
import sys
import time

import rclpy
from geometry_msgs.msg import WrenchStamped
from rclpy.duration import Duration
from ros_procs import acknowledged
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

NAMES = [f"joint_{i}" for i in range(1, 7)]
NAN = float("nan")
# topic -> graph readers (+1: the test's probe)
READERS = {"joint_states": 4, "wrench": 3, "joint_states_estimated": 2, "joint_reference": 3,
           "chamber_pressures": 2, "valve_command": 2}


def js(names, pos, vel=(), eff=()):
    return JointState(name=list(names), position=list(pos), velocity=list(vel), effort=list(eff))


def main():
    n, period = int(sys.argv[1]), float(sys.argv[2])
    rclpy.init(args=[])
    node = rclpy.create_node("publish_bad")
    types = {"joint_states": JointState, "wrench": WrenchStamped, "joint_states_estimated": JointState,
             "joint_reference": JointState, "chamber_pressures": Float64MultiArray,
             "valve_command": JointState}
    pubs = {t: node.create_publisher(c, t, 1000) for t, c in types.items()}
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and any(p.get_subscription_count() < READERS[t] for t, p in pubs.items()):
        time.sleep(0.05)
    w = WrenchStamped()
    w.wrench.force.x = float("inf")
    bad = {"joint_states": [js(NAMES, [NAN] + [0.0] * 5, (), [0.0] * 6), js(NAMES, [0.0] * 5, (), [0.0] * 6),
                            js(["a", "b", "c", "d", "e", "f"], [0.0] * 6, (), [0.0] * 6)],
           "wrench": [w],
           "joint_states_estimated": [js(NAMES, [0.0] * 6, [NAN] * 6, [0.0] * 6)],
           "joint_reference": [js(NAMES, [0.0] * 6, [0.0] * 6, [0.0] * 5)],
           "chamber_pressures": [Float64MultiArray(data=[1e6] * 11)],
           "valve_command": [js(NAMES, (), (), [NAN] * 6), js(NAMES, (), (), [10.0] * 5)]}
    for i in range(n):
        for topic, msgs in bad.items():
            for m in msgs:
                pubs[topic].publish(m)
        if i == 0 and not acknowledged(pubs.values()):  # the readers must have matched us too
            sys.exit("publish_bad: the first messages were not acknowledged within 30 s")
        time.sleep(period)
    acked = all([p.wait_for_all_acked(Duration(seconds=10)) for p in pubs.values()])
    print(json.dumps({"sent": {t: n * len(m) for t, m in bad.items()}, "acked": acked}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
