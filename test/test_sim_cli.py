"""`kiro sim` / `kiro summary`: the paper's case-1 behaviours, and the summary is the same from a bag.

The acceptance numbers are the project's reading of paper sec. 4.2 (see docs/results.md).
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from kiro_hydraulic.cli.main import simulate

LOSS = 7.62


@pytest.fixture(scope="module")
def case1(tmp_path_factory):
    out = tmp_path_factory.mktemp("case1")
    runs = {}
    for controller in ("tank", "conventional"):
        bag = out / f"{controller}.mcap"
        runs[controller] = (simulate("step_wall", controller, out=str(bag)), bag)
    return runs


def kiro(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "kiro_hydraulic.cli.main", *args], capture_output=True,
                          text=True, timeout=timeout)


@pytest.mark.slow
def test_tank_detects_the_contact_loss_within_40_ms_and_not_before(case1):
    s, _ = case1["tank"]
    assert s["detection_time_s"] is not None, s
    assert 0.0 < s["detection_time_s"] - LOSS <= 0.04, s


@pytest.mark.slow
def test_tank_holds_position_after_detection(case1):
    s, _ = case1["tank"]
    assert s["max_shift_after_detection_mm"] <= 15.0, s
    assert s["recontact_time_s"] is None, s


@pytest.mark.slow
def test_force_regulation_in_steady_contact_is_within_5_N_rms(case1):
    for controller in ("tank", "conventional"):
        s, _ = case1[controller]
        assert s["force_rmse_contact_N"] <= 5.0, (controller, s)


@pytest.mark.slow
def test_conventional_impedance_runs_on_and_recontacts_the_moved_wall(case1):
    s, _ = case1["conventional"]
    assert s["detection_time_s"] is None
    assert 8.0 <= s["recontact_time_s"] <= 8.5, s


@pytest.mark.slow
def test_summary_from_the_bag_equals_the_summary_of_the_run(case1):
    for controller in ("tank", "conventional"):
        s, bag = case1[controller]
        r = kiro("summary", str(bag))
        assert r.returncode == 0, r.stderr
        from_bag = json.loads(r.stdout)
        assert from_bag.pop("complete") is True  # the bag's own verdict: the run finished (kiro_run_end)
        for key, value in from_bag.items():
            assert s[key] == value, (controller, key, s[key], value)


def test_sim_refuses_an_unknown_scenario_with_one_line_and_exit_2():
    r = kiro("sim", "--scenario", "moon_wall")
    assert r.returncode == 2
    assert "moon_wall" in r.stderr and "Traceback" not in r.stderr


def test_sim_refuses_an_invalid_parameter_naming_it_and_its_range():
    r = kiro("sim", "--param", "hydraulics.bulk_modulus_pa=-1.0", "--duration", "0.01", "--quiet")
    assert r.returncode == 2
    assert "hydraulics.bulk_modulus_pa" in r.stderr and "(0, inf)" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_sim_refuses_a_fault_spec_it_would_silently_not_inject(tmp_path):
    """The engine has no fault injection: graph.inject must stop kiro sim, from --param or a config file, and an
    empty one (the default) must not."""
    spec = "freeze:wrench@5:0.3"
    r = kiro("sim", "--param", f"graph.inject={spec}", "--duration", "0.01", "--quiet")
    assert r.returncode == 2 and "graph.inject" in r.stderr and spec in r.stderr and "kiro run" in r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
    cfg = tmp_path / "faulted.yaml"
    cfg.write_text(f"/**:\n  ros__parameters:\n    graph:\n      inject: \"{spec}\"\n")
    r = kiro("sim", "--config", str(cfg), "--duration", "0.01", "--quiet")
    assert r.returncode == 2 and "graph.inject" in r.stderr, r.stderr
    r = kiro("sim", "--param", "graph.inject=''", "--duration", "0.01", "--quiet", "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["sim_time_s"] > 0


@pytest.mark.parametrize("content", [None, b"not an mcap file", b"\x89MCAP0\r\n" + b"\x00" * 10])
def test_summary_of_a_missing_or_unreadable_bag_is_one_line_and_exit_2(tmp_path, content):
    path = tmp_path / "bad.mcap"
    if content is not None:
        path.write_bytes(content)
    r = kiro("summary", str(path))
    assert r.returncode == 2, r
    assert "Traceback" not in r.stderr and str(path) in r.stderr
