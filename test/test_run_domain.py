"""`kiro run`'s ROS domain: --domain-id, else the environment's ROS_DOMAIN_ID, else a free one; a domain
another kiro run holds is refused; the start line and the summary say which domain, nodes, layout, bag."""

from __future__ import annotations

import json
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
REFUSED = "is in use by another kiro run"
ATTEMPTS = 3


def _free_test_domain() -> int:
    """An id of TEST_DOMAIN_RANGE no holder of kiro's domain locks has at this instant; not held."""
    with claim_domain(pool=TEST_DOMAIN_RANGE) as domain:
        return domain


def _print_run(returncode, out: str, err: str, logs) -> None:
    """kiro run's stderr and stdout and every log of its nodes, whole, on stdout: pytest shows a failed test's
    captured stdout in full, where it cuts a long assertion message."""
    print(f"=== kiro run exited {returncode}; its stderr:\n{err}\n=== its stdout:\n{out}")
    for f in sorted(logs.glob("*.log")):
        print(f"=== {f}:\n{f.read_text(errors='replace')}")


@pytest.mark.graph
def test_kiro_run_honours_ros_domain_id_and_says_so(tmp_path):
    """kiro run takes ROS_DOMAIN_ID from the environment, claims it, runs the graph on it and says so.

    The domain: an id of TEST_DOMAIN_RANGE (30..101, apart from the 1..29 kiro run picks free ones from, so a
    kiro run that ignored the environment cannot pass by chance) that no holder of kiro's domain locks has at
    that instant, and that this test does not hold: kiro run claims the id of its environment itself (which
    is part of what is checked here, while it runs), and refuses one another process holds
    (test_a_chosen_domain_held_by_another_run_is_refused), so a claim held by the test would refuse its own
    run. In the instant between the pick and kiro run's claim another holder may take the id: kiro run then
    exits 2 naming it, and the test picks again. Every other user of 30..101 claims its id the same way
    (test/ros_procs.py ``ros_env``), so no other graph can share the domain once kiro run holds it.

    Before, the id was random.randrange(30, 200) with no lock, as every ``ros_env()`` domain was: another test
    run on the machine could use the same id at the same time, and ids above 101 have their DDS ports in
    Linux's ephemeral port range. A failure prints kiro run's output and the nodes' logs, whole.
    """
    bag = tmp_path / "run.mcap"
    for attempt in range(ATTEMPTS):
        domain = _free_test_domain()
        logs = tmp_path / f"logs{attempt}"
        proc = subprocess.Popen([sys.executable, "-m", "kiro_hydraulic.cli.main", "run", "--json", "--duration", "2.0",
                                 "--bag", str(bag), "--log-dir", str(logs)], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, env=ros_env(domain), cwd=ROOT)
        first = proc.stderr.readline()  # the start line, printed once kiro run holds the domain; or the refusal
        if REFUSED in first and proc.wait(timeout=60) == 2:
            continue  # taken by another holder since the pick
        break
    else:
        pytest.fail(f"kiro run was refused {ATTEMPTS} freshly picked domains: {first}")
    out = rest = ""
    try:
        held = "not refused"
        if proc.poll() is None:
            try:
                with claim_domain(domain):
                    pass
            except ConfigError as err:
                held = str(err)
        names = _node_names(domain, proc, set(NODES))
        out, rest = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:  # an exception, or kiro run did not end: what it said so far
            proc.kill()
            out, rest = proc.communicate()
            _print_run(proc.returncode, out, first + rest, logs)
    err = first + rest
    nodes = list(NODES)
    try:
        assert proc.returncode == 0, f"kiro run exited {proc.returncode}: its output and logs in the captured stdout"
        assert f"ROS_DOMAIN_ID {domain} {REFUSED}" in held, held  # kiro run held the domain of its environment
        assert set(nodes) <= names, names  # the graph ran on the user's domain
        line = err.strip().splitlines()[0]
        assert line.startswith(f"kiro run: ROS_DOMAIN_ID={domain} (from the environment); nodes {' '.join(nodes)}; "
                               f"layout per-node; transport shm; bag {bag.resolve()}"), line
        assert f"ROS_DOMAIN_ID={domain} ros2 topic hz /joint_states" in line
        summary = json.loads(out)
        assert (summary["domain_id"], summary["nodes"], summary["layout"], summary["transport"]) == \
            (domain, nodes, "per-node", "shm")
    except (AssertionError, ValueError):
        _print_run(proc.returncode, out, err, logs)
        raise
