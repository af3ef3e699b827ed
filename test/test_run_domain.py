"""`kiro run`'s ROS domain: --domain-id, else the environment's ROS_DOMAIN_ID, else a free one; a domain
another kiro run holds is refused; the start line and the summary say which domain, nodes, layout, bag."""

from __future__ import annotations

import json
import random
import subprocess
import sys
import time

import pytest
import rclpy
from rclpy.node import Node
from ros_procs import ROOT, ros_env

from kiro_hydraulic.config import ConfigError
from kiro_hydraulic.launcher.domain import DOMAIN_RANGE, TEST_DOMAIN_RANGE, claim_domain, requested_domain


def test_domain_option_then_environment_then_free():
    assert requested_domain(7, {"ROS_DOMAIN_ID": "42"}) == (7, "--domain-id")
    assert requested_domain(None, {"ROS_DOMAIN_ID": "42"}) == (42, "ROS_DOMAIN_ID")
    assert requested_domain(None, {"ROS_DOMAIN_ID": " "}) == (None, "free")
    assert requested_domain(None, {}) == (None, "free")


@pytest.mark.parametrize(("option", "env", "word"), [(233, {}, "233"), (-1, {}, "-1"),
                                                      (None, {"ROS_DOMAIN_ID": "abc"}, "abc"),
                                                      (None, {"ROS_DOMAIN_ID": "500"}, "500")])
def test_domain_outside_0_232_is_refused(option, env, word):
    with pytest.raises(ConfigError, match=word):
        requested_domain(option, env)


def test_a_free_domain_is_one_no_other_run_holds():
    with claim_domain() as first, claim_domain() as second:
        assert first in DOMAIN_RANGE and second in DOMAIN_RANGE and first != second


def test_a_chosen_domain_held_by_another_run_is_refused():
    with claim_domain() as held:
        with pytest.raises(ConfigError, match=f"ROS_DOMAIN_ID {held} is in use by another kiro run"):
            with claim_domain(held):
                pass
    with claim_domain(held) as again:  # released: free to take
        assert again == held


def test_a_free_domain_comes_from_the_pool_asked_for():
    with claim_domain(pool=TEST_DOMAIN_RANGE) as test_id, claim_domain() as run_id:
        assert test_id in TEST_DOMAIN_RANGE and run_id in DOMAIN_RANGE
    assert not set(TEST_DOMAIN_RANGE) & set(DOMAIN_RANGE)
    # RTPS ports of domain d, participant p: 7400 + 250 d + 10/11 + 2 p. Up to 40 participants on the highest
    # test id stay below Linux's ephemeral ports (from 32768), where any socket may hold a port
    assert 7400 + 250 * max(TEST_DOMAIN_RANGE) + 11 + 2 * 40 < 32768


def test_each_ros_env_domain_is_held_by_the_test_run_until_another_module_claims_one(monkeypatch):
    """ros_env()'s domains (test/ros_procs.py) are claimed under kiro's domain locks, so no other test run or
    kiro run on the machine takes them while a test uses them; a module's are let go when the next module's
    tests claim theirs."""
    import ros_procs

    monkeypatch.setattr(ros_procs, "_CLAIMS", {})
    monkeypatch.setenv("PYTEST_CURRENT_TEST", "test/test_a.py::test_one (call)")
    first, second = (int(ros_env()["ROS_DOMAIN_ID"]) for _ in range(2))
    assert first != second and {first, second} <= set(TEST_DOMAIN_RANGE)
    for held in (first, second):
        with pytest.raises(ConfigError, match=f"ROS_DOMAIN_ID {held} is in use"):
            with claim_domain(held):
                pass
    monkeypatch.setenv("PYTEST_CURRENT_TEST", "test/test_b.py::test_two (setup)")
    third = int(ros_env()["ROS_DOMAIN_ID"])
    for free in {first, second} - {third}:  # test_a's: released
        with claim_domain(free):
            pass
    with pytest.raises(ConfigError, match=f"ROS_DOMAIN_ID {third} is in use"):
        with claim_domain(third):
            pass
    assert ros_env(7)["ROS_DOMAIN_ID"] == "7"  # a given id is the caller's business
    for stack in ros_procs._CLAIMS.values():
        stack.close()


def test_kiro_run_on_a_held_domain_exits_2_with_one_line():
    with claim_domain() as held:
        p = subprocess.run([sys.executable, "-m", "kiro_hydraulic.cli.main", "run", "--domain-id", str(held),
                            "--duration", "0.1"], capture_output=True, text=True, env=ros_env(), cwd=ROOT, timeout=120)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and f"ROS_DOMAIN_ID {held} is in use" in lines[0] and "Traceback" not in p.stderr


def _node_names(domain: int, proc: subprocess.Popen, want: set[str], timeout_s: float = 90.0) -> set[str]:
    """The node names discovered on ``domain`` while ``proc`` runs (until ``want`` are among them)."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = Node("kiro_domain_check", context=ctx, start_parameter_services=False)
    names: set[str] = set()
    try:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and proc.poll() is None and not want <= names:
            names |= set(node.get_node_names())
            time.sleep(0.1)
        names |= set(node.get_node_names())
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    return names


NODES = ("kiro_recorder", "kiro_impedance", "kiro_controller", "kiro_estimator", "kiro_plant")


@pytest.mark.graph
def test_kiro_run_honours_ros_domain_id_and_says_so(tmp_path):
    domain = random.randrange(30, 200)  # as test/ros_procs.py: outside the range kiro run picks from
    bag = tmp_path / "run.mcap"
    logs = tmp_path / "logs"
    proc = subprocess.Popen([sys.executable, "-m", "kiro_hydraulic.cli.main", "run", "--duration", "2.0", "--bag",
                             str(bag), "--log-dir", str(logs)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=ros_env(domain), cwd=ROOT)
    try:
        names = _node_names(domain, proc, set(NODES))
        out, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    tails = {f.name: f.read_text(errors="replace").splitlines()[-4:] for f in sorted(logs.glob("*.log"))}
    assert proc.returncode == 0, (err, tails)
    nodes = list(NODES)
    assert set(nodes) <= names, names  # the graph ran on the user's domain
    line = err.strip().splitlines()[0]
    assert line.startswith(f"kiro run: ROS_DOMAIN_ID={domain} (from the environment); nodes {' '.join(nodes)}; "
                           f"layout per-node; transport shm; bag {bag.resolve()}"), line
    assert f"ROS_DOMAIN_ID={domain} ros2 topic hz /joint_states" in line
    summary = json.loads(out)
    assert (summary["domain_id"], summary["nodes"], summary["layout"], summary["transport"]) == \
        (domain, nodes, "per-node", "shm")
