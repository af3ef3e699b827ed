"""The graph's DDS transports (launcher/domain.py ``transport_env``, ``kiro run --transport``): ``shm``,
rmw_fastrtps's LOCALHOST range (shared memory and UDP), and ``udp``, the package's profile
config/fastdds_udp_loopback.xml (UDPv4 on loopback, no shared memory), so that a SIGKILLed node leaves
no shared-memory port behind for its replacement (docs/decisions/0017). Tools with the default
transports hear either."""

from __future__ import annotations

import subprocess
import sys
import time
import xml.etree.ElementTree as ET

import pytest

from kiro_hydraulic.config import ConfigError, package_config_dir
from kiro_hydraulic.launcher.domain import FASTDDS_PROFILES, claim_domain, graph_env, transport_env

NS = {"p": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}

TALKER = """
import os, sys, time, rclpy
from std_msgs.msg import String
from kiro_hydraulic.launcher.domain import fastdds_shm_files
rclpy.init()
node = rclpy.create_node("transport_talker")
pub = node.create_publisher(String, "/transport_probe", 10)
deadline = time.monotonic() + 60
while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
    time.sleep(0.01)
shm = fastdds_shm_files(os.getpid())
print("SHM", len(shm), " ".join(shm), flush=True)
for i in range(200):
    pub.publish(String(data=str(i)))
    time.sleep(0.01)
"""


def test_shm_is_the_localhost_range_and_udp_the_package_profile_with_the_subnet_range():
    shm = str(package_config_dir() / FASTDDS_PROFILES["shm"])
    assert transport_env("shm", {}) == {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
                                        "FASTRTPS_DEFAULT_PROFILES_FILE": shm}
    env = transport_env("udp", {})
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"  # LOCALHOST would make rmw_fastrtps add shared memory
    assert env["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(package_config_dir() / FASTDDS_PROFILES["udp"])


@pytest.mark.parametrize("environ", [{"FASTRTPS_DEFAULT_PROFILES_FILE": "/home/me/my.xml"},
                                     {"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"}], ids=["own-profile", "cyclone"])
def test_shm_keeps_a_users_own_profile_and_gives_no_fast_dds_file_to_another_rmw(environ):
    assert transport_env("shm", environ) == {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}


@pytest.mark.parametrize(("transport", "environ", "says"), [
    ("udp", {"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"}, "RMW_IMPLEMENTATION is rmw_cyclonedds_cpp"),
    ("udp", {"FASTRTPS_DEFAULT_PROFILES_FILE": "/home/me/my.xml"}, "already /home/me/my.xml"),
    ("tcp", {}, "allowed one of shm, udp")])
def test_a_transport_that_would_not_take_effect_is_refused_with_the_reason(transport, environ, says):
    with pytest.raises(ConfigError, match=says):
        transport_env(transport, environ)


def test_the_shipped_udp_profile_is_udp_on_loopback_only_and_the_default_participant():
    root = ET.parse(package_config_dir() / FASTDDS_PROFILES["udp"]).getroot()
    transports = root.findall("p:transport_descriptors/p:transport_descriptor", NS)
    assert [t.findtext("p:type", namespaces=NS) for t in transports] == ["UDPv4"]
    assert [a.text for a in transports[0].findall("p:interfaceWhiteList/p:address", NS)] == ["127.0.0.1"]
    (participant,) = root.findall("p:participant", NS)
    assert participant.get("is_default_profile") == "true"
    assert participant.findtext("p:rtps/p:useBuiltinTransports", namespaces=NS) == "false"
    assert participant.findtext("p:rtps/p:userTransports/p:transport_id", namespaces=NS) == \
        transports[0].findtext("p:transport_id", namespaces=NS)


@pytest.mark.parametrize("transport", ["shm", "udp"])
def test_both_profiles_give_every_writer_a_50_ms_heartbeat_and_shm_leaves_the_transports_alone(transport):
    root = ET.parse(package_config_dir() / FASTDDS_PROFILES[transport]).getroot()
    (writer,) = root.findall("p:data_writer", NS)
    assert writer.get("is_default_profile") == "true"
    period = writer.find("p:times/p:heartbeatPeriod", NS)
    assert (int(period.findtext("p:sec", namespaces=NS)), int(period.findtext("p:nanosec", namespaces=NS))) == \
        (0, 50_000_000)
    if transport == "shm":  # rmw_fastrtps's LOCALHOST transports would be appended to a participant's own
        assert not root.findall("p:participant", NS) and not root.findall("p:transport_descriptors", NS)


def _talk(env: dict[str, str], domain: int) -> tuple[str, int]:
    """Start the talker with ``env``; (its SHM line, messages an in-process default-transport listener got)."""
    import rclpy
    import rclpy.executors
    from std_msgs.msg import String

    ctx = rclpy.Context()
    rclpy.init(args=["--ros-args"], context=ctx, domain_id=domain)
    node = rclpy.create_node("transport_listener", context=ctx)
    got = []
    node.create_subscription(String, "/transport_probe", got.append, 10)
    executor = rclpy.executors.SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    proc = subprocess.Popen([sys.executable, "-c", TALKER], env=env, stdout=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 90
        while proc.poll() is None and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        out = proc.communicate(timeout=30)[0]
    finally:
        proc.kill()
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    return next((line for line in out.splitlines() if line.startswith("SHM")), "no SHM line"), len(got)


@pytest.mark.graph
def test_a_udp_graph_process_maps_no_shared_memory_and_a_default_ros_tool_hears_both_transports():
    with claim_domain() as domain:
        shm, heard = _talk(graph_env(domain, "udp"), domain)
        assert shm.startswith("SHM 0"), shm
        assert heard >= 100, f"the default-transport listener heard {heard} of 200"
        # the witness: the same talker on shm maps shared-memory segments
        shm_old, heard_old = _talk(graph_env(domain, "shm"), domain)
        assert not shm_old.startswith("SHM 0") and heard_old >= 100, (shm_old, heard_old)
