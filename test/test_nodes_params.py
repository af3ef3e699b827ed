"""Node parameters: declared from the schema, `-p` overrides reach the node, bad values refuse start-up."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import rclpy
from rcl_interfaces.srv import GetParameters, ListParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from ros_procs import call_service

from kiro_hydraulic.config import load_config
from kiro_hydraulic.launcher.domain import claim_domain, graph_env
from kiro_hydraulic.launcher.processes import MODULES

pytestmark = pytest.mark.graph  # starts ROS node processes

ROOT = Path(__file__).resolve().parents[1]
PARAMS = str(ROOT / "config" / "kiro.yaml")


def node_cmd(node: str, *ros_args: str) -> list[str]:
    return [sys.executable, "-m", MODULES[node], "--ros-args", "--params-file", PARAMS, *ros_args]


def env_for(domain: int) -> dict:
    return graph_env(domain)


@pytest.mark.parametrize("node, arg, name", [
    ("kiro_plant", "hydraulics.bulk_modulus_pa:=-1.5e9", "hydraulics.bulk_modulus_pa"),
    ("kiro_estimator", "estimator.lipschitz_rad_s3:=[200.0, 200.0]", "estimator.lipschitz_rad_s3"),
    ("kiro_controller", "controller.variant:=adaptive", "controller.variant"),
    ("kiro_impedance", "plant.dt_s:=0.5", "plant.dt_s"),
    ("kiro_controller", "inner.K11:=[1.0]", "inner.K11"),
    # inside the schema, but no joint angles reach it: found by the inverse kinematics at construction
    ("kiro_impedance", "task.x_initial_mm:=[4000.0, 0.0, 150.0]", "task.x_initial_mm"),
    ("kiro_plant", "task.x_initial_mm:=[4000.0, 0.0, 150.0]", "task.x_initial_mm"),
])
def test_invalid_parameter_refuses_start_up(node, arg, name):
    with claim_domain() as domain:
        proc = subprocess.run(node_cmd(node, "-p", arg), env=env_for(domain), capture_output=True, text=True,
                              timeout=60)
    assert proc.returncode == 2, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert lines and name in lines[-1] and node in lines[-1], proc.stderr
    assert "Traceback" not in proc.stderr


def _call(node: Node, srv, name: str, request):
    ex = SingleThreadedExecutor(context=node.context)
    ex.add_node(node)
    try:
        return call_service(node, ex, srv, name, request, timeout=20)
    finally:
        ex.remove_node(node)


def test_overrides_reach_the_node_and_descriptors_come_from_the_schema():
    lip = [123.0, 124.0, 125.0, 126.0, 127.0, 128.0]
    with claim_domain() as domain:
        env = env_for(domain)
        proc = subprocess.Popen(node_cmd("kiro_estimator", "-p", "scenario.name:=rippled_wall",
                                         "-p", f"estimator.lipschitz_rad_s3:={lip}", "-p", "scenario.duration_s:=3"),
                                env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        ctx = rclpy.Context()
        rclpy.init(context=ctx, domain_id=domain)
        try:
            node = Node("param_probe", context=ctx)
            values = _call(node, GetParameters, "/kiro_estimator/get_parameters", GetParameters.Request(names=[
                "estimator.lipschitz_rad_s3", "scenario.duration_s", "scenario.ripple_amplitude_mm", "inner.K1",
                "use_sim_time"])).values
            listed = set(_call(node, ListParameters, "/kiro_estimator/list_parameters",
                               ListParameters.Request()).result.names)
            node.destroy_node()
        finally:
            rclpy.shutdown(context=ctx)
            proc.send_signal(2)
            out = proc.communicate(timeout=20)[0]
    rippled = load_config("rippled_wall")
    assert list(values[0].double_array_value) == lip
    assert values[1].double_value == 3.0  # an integer -p for a float parameter is accepted as 3.0
    assert values[2].double_value == rippled["scenario.ripple_amplitude_mm"] > 0  # the scenario file's default
    assert tuple(values[3].double_array_value) == rippled["inner.K1"]
    assert values[4].bool_value is True  # every node runs on sim time
    assert {"graph.mode", "graph.cmd_timeout_s", "controller.variant", "scenario.name"} <= listed
    assert proc.returncode == 0, out
    assert "KIRO_TIMING" in out


def test_help_exits_zero():
    proc = subprocess.run([sys.executable, "-m", MODULES["kiro_plant"], "--help"], capture_output=True, text=True,
                          timeout=60, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 0 and "params-file" in proc.stdout


def test_malformed_yaml_params_file_refuses_start_up_with_one_line(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**:\n  ros__parameters:\n    inner: {K1: [1, 2\n")
    proc = subprocess.run([sys.executable, "-m", MODULES["kiro_controller"], "--ros-args", "--params-file", str(bad)],
                          env=graph_env(99), capture_output=True, text=True, timeout=60)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert str(bad) in lines[0] and "not valid YAML" in lines[0]
