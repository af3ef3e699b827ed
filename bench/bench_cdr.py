"""Micro-benchmark: hand-written CDR encoders (kiro_hydraulic.bag.cdr) vs rclpy serialize_message.

For each message type prints microseconds per message, the median of 5 runs of N messages, for
  hand        cdr.encode_*(values)                       (numpy arrays where the sim has them)
  rclpy       serialize_message(msg) of a prebuilt msg
  rclpy+msg   building the message from the same values, then serialize_message
and the ratios rclpy / hand and rclpy+msg / hand.

Run: python bench/bench_cdr.py [N]
"""

import statistics
import sys
import time
from pathlib import Path

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, Pose, PoseStamped, Quaternion, Vector3, Wrench, WrenchStamped
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, Header, MultiArrayDimension, MultiArrayLayout, String

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this checkout, not an installed copy

from kiro_hydraulic.bag import cdr  # noqa: E402

STAMP_NS = 1_700_000_000_123_456_789
NAMES = [f"joint_{i}" for i in range(1, 7)]
Q = np.linspace(-1.0, 1.0, 6)
FORCE, TORQUE = np.array([1.0, -2.0, 30.0]), np.array([0.1, 0.2, -0.3])
POS, QUAT = np.array([0.5, 0.0, 1.2]), np.array([0.0, 0.0, 0.0, 1.0])
PRESSURES = np.linspace(0.0, 2e7, 12)
STATUSES = [(0, "hydraulics", "ok", "pump0", [("supply_pressure_bar", "210.0"), ("oil_temp_c", "45.1")]),
            (1, "contact", "force low", "ft0", [])]


def header() -> Header:
    sec, nanosec = divmod(STAMP_NS, 1_000_000_000)
    return Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id="base_link")


def joint_state() -> JointState:
    return JointState(header=header(), name=NAMES, position=Q.tolist(), velocity=Q.tolist(),
                      effort=Q.tolist())


def wrench_stamped() -> WrenchStamped:
    force = Vector3(x=FORCE[0], y=FORCE[1], z=FORCE[2])
    torque = Vector3(x=TORQUE[0], y=TORQUE[1], z=TORQUE[2])
    return WrenchStamped(header=header(), wrench=Wrench(force=force, torque=torque))


def pose_stamped() -> PoseStamped:
    return PoseStamped(header=header(), pose=Pose(position=Point(x=POS[0], y=POS[1], z=POS[2]),
                                                  orientation=Quaternion(x=QUAT[0], y=QUAT[1], z=QUAT[2],
                                                                         w=QUAT[3])))


def float64_multi_array() -> Float64MultiArray:
    dim = MultiArrayDimension(label="pressure", size=len(PRESSURES), stride=len(PRESSURES))
    return Float64MultiArray(layout=MultiArrayLayout(dim=[dim]), data=PRESSURES.tolist())


def diagnostic_array() -> DiagnosticArray:
    return DiagnosticArray(header=Header(stamp=header().stamp), status=[
        DiagnosticStatus(level=bytes([lvl]), name=n, message=m, hardware_id=hw,
                         values=[KeyValue(key=k, value=v) for k, v in kv])
        for lvl, n, m, hw, kv in STATUSES])


CASES = {
    "JointState(6)": (lambda: cdr.encode_joint_state(STAMP_NS, "base_link", NAMES, Q, Q, Q), joint_state),
    "WrenchStamped": (lambda: cdr.encode_wrench_stamped(STAMP_NS, "base_link", FORCE, TORQUE),
                      wrench_stamped),
    "PoseStamped": (lambda: cdr.encode_pose_stamped(STAMP_NS, "base_link", POS, QUAT), pose_stamped),
    "Float64MultiArray(12)": (lambda: cdr.encode_float64_multi_array(PRESSURES, "pressure"),
                              float64_multi_array),
    "Float64": (lambda: cdr.encode_float64(0.25), lambda: Float64(data=0.25)),
    "String": (lambda: cdr.encode_string("mode: tracking"), lambda: String(data="mode: tracking")),
    "Clock": (lambda: cdr.encode_clock(STAMP_NS), lambda: Clock(clock=header().stamp)),
    "DiagnosticArray(2)": (lambda: cdr.encode_diagnostic_array(STAMP_NS, STATUSES), diagnostic_array),
}


def us_per_call(fn, n: int) -> float:
    """Median over 5 runs of the wall time per call of ``fn``, in microseconds."""
    runs = []
    for _ in range(5):
        start = time.perf_counter()
        for _ in range(n):
            fn()
        runs.append((time.perf_counter() - start) / n * 1e6)
    return statistics.median(runs)


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 20_000
    print(f"us per message, median of 5 runs of {n} messages")
    print(f"{'type':24s}{'hand':>8s}{'rclpy':>8s}{'rclpy+msg':>11s}{'rclpy/hand':>12s}{'rclpy+msg/hand':>16s}")
    for name, (encode, build) in CASES.items():
        msg = build()
        hand = us_per_call(encode, n)
        rclpy = us_per_call(lambda m=msg: serialize_message(m), n)
        rclpy_msg = us_per_call(lambda b=build: serialize_message(b()), n)
        print(f"{name:24s}{hand:8.2f}{rclpy:8.2f}{rclpy_msg:11.2f}"
              f"{rclpy / hand:12.1f}{rclpy_msg / hand:16.1f}")


if __name__ == "__main__":
    main()
