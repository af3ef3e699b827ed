"""nodes/log.py: a NodeLog line is the line rclpy's logger would write -- same logger, level and text on
/rosout, with the caller's function, file and line -- and a level the logger filters out is not sent."""

from __future__ import annotations

import time

import pytest
import rclpy
from rcl_interfaces.msg import Log
from rclpy.logging import LoggingSeverity

from kiro_hydraulic.nodes.log import NodeLog

pytestmark = pytest.mark.graph  # an rclpy context


def _emit_from_here(log: NodeLog):
    log.warning("valve watchdog: test line")
    return _emit_from_here.__code__.co_firstlineno + 1


def test_a_node_log_line_reaches_rosout_with_its_level_text_and_caller():
    from ros_procs import ros_env

    rclpy.init(args=["--ros-args"], domain_id=int(ros_env()["ROS_DOMAIN_ID"]))
    try:
        node = rclpy.create_node("kiro_log_test")
        seen: list = []
        node.create_subscription(Log, "/rosout", seen.append, 100)
        log = NodeLog(node)
        node.get_logger().set_level(LoggingSeverity.INFO)
        deadline = time.monotonic() + 20.0
        line = None
        while time.monotonic() < deadline and not any(m.msg.startswith("valve watchdog") for m in seen):
            if node.count_publishers("/rosout") and node.get_subscriptions_info_by_topic("/rosout"):
                line = _emit_from_here(log)  # until the subscription has matched the node's /rosout writer
                log.info("info line")
                log.error("error line")
            rclpy.spin_once(node, timeout_sec=0.2)
        for _ in range(10):
            rclpy.spin_once(node, timeout_sec=0.05)
        got = [m for m in seen if m.name == "kiro_log_test"]
        warn = next(m for m in got if m.msg == "valve watchdog: test line")
        assert warn.level == int(LoggingSeverity.WARN)
        assert warn.function == "_emit_from_here" and warn.file.endswith("test_node_log.py") and warn.line == line
        assert any(m.msg == "info line" and m.level == int(LoggingSeverity.INFO) for m in got)
        assert any(m.msg == "error line" and m.level == int(LoggingSeverity.ERROR) for m in got)
        node.get_logger().set_level(LoggingSeverity.ERROR)  # INFO and WARN now filtered out
        n = len(got)
        log.info("filtered info")
        log.warning("filtered warning")
        log.error("kept error")
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline and not any(m.msg == "kept error" for m in seen):
            rclpy.spin_once(node, timeout_sec=0.2)
        later = [m.msg for m in seen if m.name == "kiro_log_test"][n:]
        assert "kept error" in later and "filtered info" not in later and "filtered warning" not in later
        node.destroy_node()
    finally:
        rclpy.shutdown()
