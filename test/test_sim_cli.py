"""`kiro sim` / `kiro summary`: the paper's case-1 behaviours, and the summary is the same from a bag.

The acceptance numbers are the project's reading of paper sec. 4.2 (see docs/results.md).
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from kiro_hydraulic.cli.main import main, simulate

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


def kiro_here(capsys, *args) -> tuple[int, str, str]:
    """``kiro ARGS`` in this process (the engine's kernels are compiled already): (exit code, stdout, stderr)."""
    code = main(list(args))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_sim_injects_a_fault_from_inject_param_or_config_file_alike(tmp_path, capsys):
    """graph.inject acts in kiro sim whichever way it comes (--inject, --param, a config file): the same run, with
    the fault listed and the nodes' checks' verdicts in the summary; the table names them."""
    spec = "offset:wrench@0.05:1e9:0.02"
    args = ("--duration", "0.2", "--quiet", "--json")
    cfg = tmp_path / "faulted.yaml"
    cfg.write_text(f"/**:\n  ros__parameters:\n    graph:\n      inject: \"{spec}\"\n")
    summaries = []
    for way in (("--inject", spec), ("--param", f"graph.inject={spec}"), ("--config", str(cfg))):
        code, out, err = kiro_here(capsys, "sim", *way, *args)
        assert code == 0, err
        summaries.append({k: v for k, v in json.loads(out).items() if not k.startswith(("wall_time", "realtime"))})
    assert summaries[0] == summaries[1] == summaries[2]
    s = summaries[0]
    assert [(i["kind"], i["topic"], i["affected"]) for i in s["injections"]] == [("offset", "wrench", 20)]
    assert s["input_events"] == {"wrench: force beyond rated range": 20, "wrench: held": 20}
    assert [st[1] for st in s["sensor_faults"]] == [2, 0] and s["max_force_N"] >= 1e9
    code, out, _ = kiro_here(capsys, "sim", "--inject", spec, "--duration", "0.2", "--quiet")
    assert code == 0 and "injections" in out and "sensor faults" in out


@pytest.mark.parametrize("spec, says", [("drop:wrench@1:0.3", "graph.mode realtime"),
                                        ("delay:wrench@1:0.1", "graph.mode realtime"),
                                        ("freeze:ee_pose@1", "the engine injects only freeze and offset"),
                                        ("kill:controller@1", "kiro run --inject"),
                                        ("offset:wrench@0:1e9", "before any good sample")])
def test_sim_refuses_a_fault_it_cannot_reproduce_with_one_line(spec, says, capsys):
    code, _out, err = kiro_here(capsys, "sim", "--inject", spec, "--duration", "0.05", "--quiet")
    assert code == 2 and says in err, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("content", [None, b"not an mcap file", b"\x89MCAP0\r\n" + b"\x00" * 10])
def test_summary_of_a_missing_or_unreadable_bag_is_one_line_and_exit_2(tmp_path, content):
    path = tmp_path / "bad.mcap"
    if content is not None:
        path.write_bytes(content)
    r = kiro("summary", str(path))
    assert r.returncode == 2, r
    assert "Traceback" not in r.stderr and str(path) in r.stderr
