"""Test publisher process: N messages per topic, serialized by rclpy itself, then a JSON count line.

    python test/publish_known.py N RATE_HZ [--clock]

Topics: joint_states (JointState, empty velocity like the plant's), wrench (WrenchStamped),
tank_state (Float64MultiArray), /diagnostics (DiagnosticArray), robot_description (String,
transient local, 1 message). Header stamps are k ms. Waits (≤ 30 s) until every topic is matched.
"""

import json
import sys
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, QoSProfile
from ros_procs import acknowledged
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String


def main():
    n, rate = int(sys.argv[1]), float(sys.argv[2])
    rclpy.init(args=[])
    node = rclpy.create_node("publish_known")
    desc = node.create_publisher(String, "robot_description",
                                 QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    desc.publish(String(data="<robot name='kiro'/>"))
    pubs = {"joint_states": node.create_publisher(JointState, "joint_states", 10),
            "wrench": node.create_publisher(WrenchStamped, "wrench", 10),
            "tank_state": node.create_publisher(Float64MultiArray, "tank_state", 10),
            "/diagnostics": node.create_publisher(DiagnosticArray, "/diagnostics", 10)}
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and not all(p.get_subscription_count() for p in pubs.values()):
        time.sleep(0.02)
    t0 = time.perf_counter()
    for k in range(n):
        stamp = rclpy.time.Time(nanoseconds=k * 1_000_000).to_msg()
        js = JointState(name=[f"joint_{i}" for i in range(1, 7)], position=[0.1 * k] * 6, effort=[1.0] * 6)
        js.header.stamp = stamp
        pubs["joint_states"].publish(js)
        w = WrenchStamped()
        w.header.stamp, w.header.frame_id, w.wrench.force.x = stamp, "base_link", float(k)
        pubs["wrench"].publish(w)
        pubs["tank_state"].publish(Float64MultiArray(data=[float(k), 1.0, 1.0]))
        d = DiagnosticArray(status=[DiagnosticStatus(name="test", message=str(k))])
        d.header.stamp = stamp
        pubs["/diagnostics"].publish(d)
        if k == 0:  # the readers must have matched us too before the rest is sent
            if not acknowledged([desc, *pubs.values()]):
                sys.exit("publish_known: the first messages were not acknowledged within 30 s")
            t0 = time.perf_counter() - 1 / rate
        delay = t0 + (k + 1) / rate - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
    for p in pubs.values():
        p.wait_for_all_acked(Duration(seconds=5))
    print(json.dumps({"published": {t: n for t in pubs} | {"robot_description": 1}}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
