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


SIM = ["sim", "--duration", "0.02", "--quiet"]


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


@pytest.mark.parametrize("extra", [["--rate", "nan"], ["--rate", "inf"], ["--rate", "0"], ["--start-offset", "nan"],
                                   ["--start-offset", "-1"], ["--delay", "nan"], ["--remap", "wrench:=1bad"],
                                   ["--remap", "wrench:=a b"], ["--remap", "wrench:="], ["--remap", "wrench:=a//b"]])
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
    code, out, err = run(["sim", "--scenario", own, "--duration", "0.02", "--quiet"], capsys)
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
    assert json.loads(out)["contact_loss_time_s"] == 5.3  # was 7.62: the scenario file overrode --config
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
HOSTILE = ["nan", "inf", "-inf", "-1", "0", "1e308", "", "abc", "[1,2", "x=y", "=", "é\u202e", "--", "-",
           "/dev/null", "/proc/self/nope", "a" * 300]


def _subcommands(tmp: Path, bag: Path) -> dict[str, list]:
    """Per subcommand: a valid, quick argument list; values the fuzzer may replace are strings."""
    return {
        "sim": ["sim", "--duration", "0.01", "--quiet", "--out", str(tmp / "f.mcap"), "--summary-json",
                str(tmp / "f.json"), "--kpf", "1.75", "--param", "scenario.loss_time_s=0.005",
                "--record-window", "0", "0.01", "--scenario", "step_wall", "--controller", "tank"],
        "summary": ["summary", str(bag), "--summary-json", str(tmp / "s.json")],
        "report": ["report", str(bag), "--out", str(tmp / "rep")],
        "sweep": ["sweep", "--scenario", "step_wall", "--kpf", "1.75", "--kif", "2", "--duration", "0.01",
                  "--jobs", "1", "--no-figures", "--quiet", "--out", str(tmp / "sw")],
        "bag check": ["bag", "check", str(bag)],
        "bag recover": ["bag", "recover", str(bag), str(tmp / "rec.mcap")],
        "replay": ["replay", str(bag), "--rate", "nan", "--delay", "0", "--topics", "wrench"],
    }


def _mutate(args: list[str], rng: random.Random, pool: list[str]) -> list[str]:
    args = list(args)
    for _ in range(rng.randint(1, 3)):
        i = rng.randrange(1, len(args))
        op = rng.random()
        if op < 0.6:
            args[i] = rng.choice(pool)
        elif op < 0.8:
            del args[i]
        else:
            args.insert(i, rng.choice(pool + [a for a in args if a.startswith("--")]))
        if len(args) < 2:
            break
    return args


def _quick(args: list[str]) -> bool:
    """Keep the fuzz bounded: no long runs (a mutated duration of 1e308 is refused by the schema anyway,
    but a valid 600 s would run), no replay that would really publish (it needs a valid --rate)."""
    if "sweep" in args[:1] or "sim" in args[:1]:
        if "--duration" not in args or args.index("--duration") + 1 >= len(args):
            return False
        try:
            if not float(args[args.index("--duration") + 1]) <= 0.05:
                return False
        except ValueError:
            pass
    if args[:1] == ["replay"]:
        if "--rate" not in args:
            return False
        try:
            return not float(args[args.index("--rate") + 1]) > 0
        except (ValueError, IndexError):
            return True
    return True


def _looks_valid(path: Path) -> bool:
    if not path.is_file() or path.stat().st_size == 0:
        return False
    if path.suffix == ".json":
        try:
            json.loads(path.read_text())
            return True
        except ValueError:
            return False
    from kiro_hydraulic.bag.check import OK, check

    return check(path).status == OK


def test_fuzzing_every_subcommands_arguments_gives_exit_0_or_2_and_no_traceback(tmp_path, capsys, monkeypatch):
    (tmp_path / "cwd").mkdir()
    monkeypatch.chdir(tmp_path / "cwd")  # a mutated --out names a relative path
    bag = tmp_path / "src.mcap"
    shutil.copy(GOLDEN, bag)
    files = {"dir": str(tmp_path), "binary": str(tmp_path / "bin.dat"), "txt": str(tmp_path / "t.txt")}
    Path(files["binary"]).write_bytes(bytes(range(256)))
    Path(files["txt"]).write_text("hello\n")
    pool = HOSTILE + list(files.values()) + [str(bag), str(tmp_path / "missing" / "x")]
    rng = random.Random(14)
    tried = 0
    for name, base in _subcommands(tmp_path, bag).items():
        n = 0
        while n < 25:
            args = _mutate(base, rng, pool)
            if not _quick(args):
                continue
            n += 1
            outputs = [Path(a) for a in args if a.startswith(str(tmp_path)) and Path(a).suffix in (".json", ".mcap")
                       and a != str(bag)]
            for p in outputs:
                if p.is_file():
                    p.unlink()
            try:
                code = main(args)
            except SystemExit as exc:
                code = exc.code
            out, err = capsys.readouterr()
            assert "Traceback" not in err, (args, err)
            if name == "bag check":
                assert code in (0, 1, 2), (args, code, err)  # its documented exit statuses
            else:
                assert code in (0, 2), (args, code, err)
            if code != 0:
                said = out + err if name == "bag check" else err  # bag check prints its verdict on stdout
                assert said.strip(), (args, "no message")
                assert not any(_looks_valid(p) for p in outputs if p.suffix == ".json"), (args, outputs)
            tried += 1
    assert tried == 25 * 7
