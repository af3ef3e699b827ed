"""No traceback for any input: bad paths, bad numbers, unreachable poses give one line and exit 2.

Plus the layering of the configuration (config/kiro.yaml < scenario < --config < --param; a value a
later layer changes in a file is a warning), a scenario YAML of one's own, and a fuzzing pass over
every subcommand's arguments.
"""

from __future__ import annotations

import json
import random
import shutil
from pathlib import Path

import pytest

from kiro_hydraulic.cli.main import main
from kiro_hydraulic.config import package_config_dir

GOLDEN = Path(__file__).resolve().parent.parent / "bags" / "step_wall_tank.mcap"


def run(args, capsys) -> tuple[int, str, str]:
    """``kiro ARGS`` in-process: (exit status, stdout, stderr); argparse's exit is an exit status too."""
    try:
        code = main([str(a) for a in args])
    except SystemExit as exc:  # argparse: usage error
        code = exc.code
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return code, out, err


def refused(args, capsys, *named) -> str:
    code, _, err = run(args, capsys)
    lines = err.strip().splitlines()
    assert code == 2, (args, err)
    assert len(lines) == 1, err
    for text in named:
        assert text in lines[0], lines[0]
    return lines[0]


@pytest.fixture
def files(tmp_path):
    binary = tmp_path / "binary.yaml"
    binary.write_bytes(bytes(range(256)) * 4)
    existing = tmp_path / "existing.txt"
    existing.write_text("keep me\n")
    return {"binary": binary, "dir": tmp_path, "existing": existing, "missing_dir": tmp_path / "no" / "such",
            "under_file": existing / "x.json"}


SIM = ["sim", "--duration", "0.02", "--quiet", "--json"]


def test_sim_out_into_a_missing_folder_or_onto_a_folder_is_one_line(files, capsys):
    refused(SIM + ["--out", files["missing_dir"] / "run.mcap"], capsys, "--out", "does not exist")
    refused(SIM + ["--out", files["dir"]], capsys, "--out", "is a directory")


def test_sim_config_that_is_binary_or_a_folder_is_one_line(files, capsys):
    refused(SIM + ["--config", files["binary"]], capsys, "binary.yaml", "not a text")
    refused(SIM + ["--config", files["dir"]], capsys, "is a directory")


def test_an_unwritable_summary_json_is_found_before_the_run_starts(files, capsys):
    bag = files["dir"] / "run.mcap"
    for target in (files["under_file"], files["missing_dir"] / "s.json", files["dir"]):
        refused(["sim", "--duration", "12", "--quiet", "--out", bag, "--summary-json", target], capsys,
                "--summary-json")
        assert not bag.exists()  # refused before the engine (and its bag writer) started
    assert files["existing"].read_text() == "keep me\n"


def test_an_unreachable_initial_pose_is_one_line_naming_the_parameter(capsys):
    refused(SIM + ["--param", "task.x_initial_mm=[4000,0,150]"], capsys, "task.x_initial_mm", "not reachable")
    refused(["run", "--duration", "0.1", "--param", "task.x_initial_mm=[4000,0,150]"], capsys, "task.x_initial_mm",
            "not reachable")  # before any node is started


def test_run_checks_its_outputs_before_starting_the_graph(files, capsys):
    refused(["run", "--duration", "0.1", "--summary-json", files["under_file"]], capsys, "--summary-json")
    refused(["run", "--duration", "0.1", "--bag", files["dir"]], capsys, "--bag", "is a directory")


@pytest.mark.parametrize("extra", [
    ["--rate", "nan"], ["--rate", "inf"], ["--rate", "0"], ["--start-offset", "nan"], ["--start-offset", "-1"],
    ["--start-offset", "1e308"], ["--delay", "nan"], ["--remap", "wrench:=1bad"], ["--remap", "wrench:=a b"],
    ["--remap", "wrench:="], ["--remap", "wrench:=a//b"]])
def test_replay_refuses_non_finite_numbers_and_invalid_remaps_before_starting_ros(extra, capsys):
    refused(["replay", GOLDEN, "--delay", "0", *extra], capsys, extra[0])


def test_report_out_onto_an_existing_file_is_one_line_and_leaves_the_file(files, capsys):
    refused(["report", GOLDEN, "--out", files["existing"]], capsys, "--out", "not a folder")
    assert files["existing"].read_text() == "keep me\n"


def test_a_scenario_yaml_of_ones_own_is_run(tmp_path, capsys):
    own = tmp_path / "my_wall.yaml"
    text = (package_config_dir() / "scenarios" / "step_wall.yaml").read_text()
    own.write_text(text.replace("loss_time_s: 7.62", "loss_time_s: 0.01").replace("wall_x_mm: 2200.0",
                                                                                     "wall_x_mm: 2150.0"))
    code, out, err = run(["sim", "--scenario", own, "--duration", "0.02", "--quiet", "--json"], capsys)
    assert code == 0, err
    s = json.loads(out)
    assert s["scenario"] == "step_wall" and s["contact_loss_time_s"] == 0.01 and not err
    refused(["sim", "--scenario", tmp_path / "nope.yaml", "--quiet"], capsys, "scenario file not found")
    refused(["sim", "--scenario", "moon_wall", "--quiet"], capsys, "unknown scenario 'moon_wall'")


def test_config_values_are_not_replaced_by_the_scenario_and_a_conflict_is_a_warning(tmp_path, capsys):
    cfg = tmp_path / "mine.yaml"
    cfg.write_text("/**:\n  ros__parameters:\n    scenario:\n      loss_time_s: 5.3\n")
    code, out, err = run(SIM + ["--config", cfg], capsys)
    assert code == 0, err
    assert json.loads(out)["contact_loss_time_s"] == 5.3  # --config over the scenario file (its value: 7.62)
    assert "warning" in err and "scenario.loss_time_s = 5.3 over 7.62" in err
    code, out, err = run(SIM + ["--config", cfg, "--param", "scenario.loss_time_s=4.0"], capsys)
    assert json.loads(out)["contact_loss_time_s"] == 4.0
    assert "scenario.loss_time_s = 4 over 5.3 of --config" in err


def test_a_config_that_agrees_with_the_scenario_gives_no_warning(tmp_path, capsys):
    cfg = tmp_path / "same.yaml"
    cfg.write_text("/**:\n  ros__parameters:\n    scenario:\n      loss_time_s: 7.62\n")
    code, _, err = run(SIM + ["--config", cfg], capsys)
    assert code == 0 and "warning" not in err


# --- fuzzing ------------------------------------------------------------------------------------
HOSTILE = ["nan", "inf", "-inf", "-1", "0", "1e308", "", "abc", "[1,2", "x=y", "=", "a:=b", "a:=1b", "é\u202e",
           "/dev/null", "/proc/self/nope", "a" * 300, "0x10", "1,2,,3", "1e-300"]


def _subcommands(tmp: Path, bag: Path, cfg: Path) -> dict[str, tuple[list[str], list[tuple[str, list[str]]]]]:
    """Per subcommand: (fixed words and flags, [(option, values)]) of a valid, quick command line."""
    return {
        "sim": (["sim", "--quiet"], [
            ("--duration", ["0.01"]), ("--out", [str(tmp / "f.mcap")]), ("--summary-json", [str(tmp / "f.json")]),
            ("--kpf", ["1.75"]), ("--kif", ["2"]), ("--param", ["scenario.loss_time_s=0.005"]),
            ("--record-window", ["0", "0.01"]), ("--scenario", ["step_wall"]), ("--controller", ["tank"]),
            ("--config", [str(cfg)])]),
        "summary": (["summary"], [("", [str(bag)]), ("--summary-json", [str(tmp / "s.json")])]),
        "report": (["report"], [("", [str(bag)]), ("--out", [str(tmp / "rep")])]),
        "sweep": (["sweep", "--no-figures", "--quiet"], [
            ("--scenario", ["step_wall"]), ("--kpf", ["1.75"]), ("--kif", ["2"]), ("--duration", ["0.01"]),
            ("--jobs", ["1"]), ("--param", ["tank.T_u_j=32"]), ("--out", [str(tmp / "sw")])]),
        "bag check": (["bag", "check"], [("", [str(bag)])]),
        "bag recover": (["bag", "recover"], [("", [str(bag), str(tmp / "rec.mcap")])]),
        "replay": (["replay", "--delay", "0"], [
            ("", [str(bag)]), ("--rate", ["1000"]), ("--start-offset", ["0"]), ("--topics", ["wrench"]),
            ("--remap", ["wrench:=w2"]), ("--wait-for-subscribers", ["0"])]),
    }


def _mutate(fixed: list[str], options: list[tuple[str, list[str]]], rng: random.Random, pool: list[str]) -> list[str]:
    """Replace one to three option values with hostile ones (or drop an option); the structure stays, so the
    values get past argparse to the code that uses them."""
    options = [(name, list(values)) for name, values in options]
    for _ in range(rng.randint(1, 3)):
        k = rng.randrange(len(options))
        if rng.random() < 0.85:
            values = options[k][1]
            values[rng.randrange(len(values))] = rng.choice(pool)
        elif options[k][0]:
            del options[k]
    args = list(fixed)
    for name, values in options:
        args += ([name] if name else []) + values
    return args


def _value(args: list[str], option: str) -> float | None:
    try:
        return float(args[args.index(option) + 1])
    except (ValueError, IndexError):
        return None


def _quick(args: list[str]) -> bool:
    """Keep the fuzz bounded: no long runs (a valid long --duration), no slow replay (a valid slow --rate or
    a long wait for subscribers that never come)."""
    if args[0] in ("sim", "sweep"):
        d = _value(args, "--duration")
        return "--duration" in args and not (d is not None and 0.05 < d < float("inf"))
    if args[0] == "replay":
        rate, wait = _value(args, "--rate"), _value(args, "--wait-for-subscribers")
        return ("--rate" in args and not (rate is not None and 0 < rate < 100)
                and not (wait is not None and 0.1 < wait < float("inf")))
    return True


def _looks_valid(path: Path) -> bool:
    if not path.is_file() or path.stat().st_size == 0:
        return False
    try:
        json.loads(path.read_text())
        return True
    except (ValueError, UnicodeDecodeError):
        return False


@pytest.mark.graph  # a mutation may be a valid replay, which starts rclpy
def test_fuzzing_every_subcommands_arguments_gives_exit_0_or_2_and_no_traceback(tmp_path, capsys, monkeypatch):
    (tmp_path / "cwd").mkdir()
    monkeypatch.chdir(tmp_path / "cwd")  # a mutated --out may name a relative path
    bag = tmp_path / "src.mcap"
    shutil.copy(GOLDEN, bag)
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text("/**:\n  ros__parameters:\n    scenario:\n      loss_time_s: 0.004\n")
    extra = {"dir": str(tmp_path), "binary": str(tmp_path / "bin.dat"), "txt": str(tmp_path / "t.txt")}
    Path(extra["binary"]).write_bytes(bytes(range(256)))
    Path(extra["txt"]).write_text("hello\n")
    pool = HOSTILE + list(extra.values()) + [str(bag), str(tmp_path / "missing" / "x"), str(Path(extra["txt"]) / "x")]
    rng = random.Random(14)
    per_command, tried = 30, 0
    for name, (fixed, options) in _subcommands(tmp_path, bag, cfg).items():
        n = 0
        while n < per_command:
            args = _mutate(fixed, options, rng, pool)
            if not _quick(args):
                continue
            n += 1
            outputs = [Path(a) for a in args if a.startswith(str(tmp_path)) and a.endswith(".json")]
            for p in outputs:
                p.unlink(missing_ok=True)
            try:
                code = main(args)
            except SystemExit as exc:  # argparse
                code = exc.code
            out, err = capsys.readouterr()
            assert "Traceback" not in err, (args, err)
            assert code in ((0, 1, 2) if name == "bag check" else (0, 2)), (args, code, err)  # bag check: 1 = truncated
            if code != 0:
                said = out + err if name == "bag check" else err  # bag check prints its verdict on stdout
                assert said.strip(), (args, "no message")
                assert not any(_looks_valid(p) for p in outputs), (args, outputs)
            tried += 1
    assert tried == per_command * 7
