"""Test publisher process: a lockstep-like sim-time source. Step k (k ms of sim time): ``/clock`` = k ms,
then ``tank_state`` (Float64MultiArray, data [k], unstamped) and ``wrench`` (stamped k ms); steps are
PERIOD_MS of wall time apart. Then a JSON count line.

    python test/publish_sim_steps.py N PERIOD_MS
"""

import json
import sys
import time

import rclpy
from geometry_msgs.msg import WrenchStamped
from rclpy.duration import Duration
from rclpy.qos import QoSProfile, ReliabilityPolicy
from ros_procs import acknowledged
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray


def main():
    n, period = int(sys.argv[1]), float(sys.argv[2]) * 1e-3
    rclpy.init(args=[])
    node = rclpy.create_node("publish_sim_steps")
    clock = node.create_publisher(Clock, "/clock", QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
    tank = node.create_publisher(Float64MultiArray, "tank_state", 1000)
    wrench = node.create_publisher(WrenchStamped, "wrench", 1000)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and not all(p.get_subscription_count() for p in (clock, tank, wrench)):
        time.sleep(0.02)
    t0 = time.perf_counter()
    for k in range(n):
        stamp = rclpy.time.Time(nanoseconds=k * 1_000_000).to_msg()
        clock.publish(Clock(clock=stamp))
        tank.publish(Float64MultiArray(data=[float(k)]))
        w = WrenchStamped()
        w.header.stamp = stamp
        wrench.publish(w)
        if k == 0:  # the readers must have matched us too before the rest is sent
            if not acknowledged([tank, wrench]):
                sys.exit("publish_sim_steps: the first messages were not acknowledged within 30 s")
            t0 = time.perf_counter() - period
        delay = t0 + (k + 1) * period - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
    for p in (tank, wrench):
        p.wait_for_all_acked(Duration(seconds=5))
    print(json.dumps({"published": {"tank_state": n, "wrench": n}}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
