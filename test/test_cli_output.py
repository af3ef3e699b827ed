"""What a person reads at the terminal (cli/terminal.py): the summary table of ``kiro sim`` and ``kiro run`` has the
summary's figures, ``--json`` prints the summary itself, and ``kiro run``'s progress on stderr is one line in place
on a terminal and at most about a line a second otherwise. The graph is a stand-in here (no ROS process)."""

from __future__ import annotations

import io
import json
import re
from types import SimpleNamespace

import pytest

from kiro_hydraulic import jsonsafe
from kiro_hydraulic.cli import main as cli
from kiro_hydraulic.cli import run
from kiro_hydraulic.cli.terminal import PEERS, RunProgress, SimProgress, fmt, summary_table, table_rows

SUMMARY = {  # distinct figures, so a row showing the wrong one cannot pass
    "scenario": "step_wall", "controller": "tank", "contact_loss_time_s": 7.62, "detection_time_s": 7.6314,
    "recontact_time_s": None, "max_shift_after_detection_mm": 4.8061, "force_rmse_contact_N": 0.0162,
    "force_window_s": [4.62, 7.62], "tracking_rmse_mm": {"y": 0.0731, "z": 0.0662}, "max_force_N": 114.1763,
    "detection_lag_ms": 11.4, "sim_time_s": 12.0, "wall_time_s": 29.25, "realtime_factor": 0.4103,
    "bag": "/tmp/some/run.mcap", "complete": True, "lost_samples": 7,
    "recorded_samples": {"/joint_states": {"expected": 12001, "recorded": 11994, "lost": 7}},
    "mode": "lockstep", "layout": "per-node", "timing": {"kiro_plant": {"watchdog_trips": 3}},
    "injections": [{"kind": "kill"}, {"kind": "start"}],
}


def _rows(text: str) -> dict[str, str]:
    """The table's rows, figure -> value (two spaces or more between them)."""
    out = {}
    for line in text.splitlines()[1:-1]:
        key, _, value = line.strip().partition("  ")
        out[key] = value.strip()
    return out


def test_the_run_table_shows_each_key_figure_of_the_summary():
    rows = _rows(summary_table(SUMMARY, "run"))
    assert rows["detection [s]"].startswith("7.631") and "lag 11.4 ms" in rows["detection [s]"]
    assert rows["force RMSE in contact [N]"].startswith("0.016")
    assert rows["max force [N]"] == "114.176"
    assert rows["tracking RMSE [mm]"] == "y 0.073, z 0.066"
    assert rows["re-contact [s]"] == "-"
    assert rows["watchdog trips"] == "3"
    assert rows["samples lost"] == "7 of 12001 expected"
    assert rows["injections"] == "2"
    assert rows["real-time factor"].startswith("0.41") and "12.000 s sim in 29.25 s" in rows["real-time factor"]
    assert rows["bag"] == "/tmp/some/run.mcap"
    assert summary_table(SUMMARY, "run").splitlines()[0] == "kiro run: step_wall / tank, lockstep, layout per-node"


def test_the_table_follows_the_summary_and_says_what_is_missing():
    other = {**SUMMARY, "max_force_N": 98.5, "complete": False, "incomplete_reason": "not closed cleanly",
             "timing": {"kiro_plant": None}}
    rows = _rows(summary_table(other, "run"))
    assert rows["max force [N]"] == "98.500"
    assert rows["watchdog trips"] == "-"
    assert rows["bag"] == "/tmp/some/run.mcap (incomplete: not closed cleanly)"
    sim = dict(table_rows(SUMMARY, "sim"))
    assert "watchdog trips" not in sim and "samples lost" not in sim  # the engine has neither
    # whatever a summary holds, the table is text (a hostile value, an empty summary)
    assert summary_table({}, "run").startswith("kiro run: run")
    assert fmt(float("nan")) == "nan" and fmt("x") == "x" and fmt(None) == "-" and fmt(True) == "True"


def test_kiro_sim_prints_the_table_and_with_json_the_summary_itself(tmp_path, capsys):
    args = ["sim", "--duration", "0.05", "--quiet", "--param", "scenario.loss_time_s=0.02"]
    assert cli.main([*args, "--json", "--summary-json", str(tmp_path / "a.json")]) == 0
    out = capsys.readouterr().out
    written = (tmp_path / "a.json").read_text()
    assert out == written  # stdout: exactly the JSON of the file
    summary = json.loads(out)
    assert out == jsonsafe.dumps(summary, indent=2) + "\n"
    assert cli.main([*args, "--summary-json", str(tmp_path / "b.json")]) == 0
    table = capsys.readouterr().out
    summary = json.loads((tmp_path / "b.json").read_text())
    with pytest.raises(ValueError):
        json.loads(table)
    rows = _rows(table)
    assert rows["contact lost [s]"] == fmt(summary["contact_loss_time_s"]) == "0.020"
    assert rows["max force [N]"] == fmt(summary["max_force_N"])
    assert rows["real-time factor"].startswith(fmt(summary["realtime_factor"], 2))
    assert rows["bag"] == "none"
    assert table.splitlines()[0] == "kiro sim: step_wall / tank"


def _fake_result() -> dict:
    nodes = ("kiro_plant", "kiro_estimator", "kiro_controller", "kiro_impedance")
    timing = {n: {"cycles": 51} for n in nodes}
    timing["kiro_plant"].update({"sim_time_s": 0.05, "wall_time_s": 0.2, "realtime_factor": 0.25,
                                 "watchdog_trips": 4})
    return {"timing": timing, "returncodes": dict.fromkeys(nodes, 0), "processes": {n: [n] for n in nodes},
            "plant_process": "kiro_plant", "recorder": False, "recorder_final": None,
            "teardown": {}, "injections": [], "layout": "per-node", "wall_time_total_s": 3.0}


def _observer(stepping_at=None, sim=None, trips=0, errors=0, ready=(), inputs=None):
    statuses = {f"{n}: graph": ("ready", {}) for n in ready}
    if sim is not None:
        statuses["kiro_plant: timing"] = ("lockstep loop", {"sim_time_s": str(sim), "watchdog_trips": str(trips)})
    if inputs:
        statuses["kiro_controller: inputs"] = ("x", {"dropped": "1", **{k: str(v) for k, v in inputs.items()}})
    return SimpleNamespace(stepping_at=stepping_at, statuses=statuses, waiting={}, errors=errors)


@pytest.mark.parametrize("as_json", [False, True], ids=["table", "json"])
def test_kiro_run_prints_the_table_or_with_json_the_summary_and_its_progress_on_stderr(monkeypatch, capsys,
                                                                                       tmp_path, as_json):
    def fake_run_graph(*_a, progress=None, **_kw):
        assert progress is not None
        progress(_observer())
        progress(_observer(stepping_at=progress.clock(), sim=0.0))
        progress(_observer(stepping_at=progress.t0, sim=0.05, trips=4), finished=True)
        return _fake_result()

    monkeypatch.setattr(run, "run_graph", fake_run_graph)
    argv = ["run", "--duration", "0.05", "--summary-json", str(tmp_path / "s.json")] + (["--json"] if as_json else [])
    assert cli.main(argv) == 0
    captured = capsys.readouterr()
    written = json.loads((tmp_path / "s.json").read_text())
    err = captured.err.splitlines()
    assert err[0].startswith("kiro run: ROS_DOMAIN_ID=")  # the start line stays the first
    assert any(x.startswith("kiro run: starting") for x in err)
    assert any(x.startswith("kiro run: nodes up after") for x in err)
    assert err[-1].startswith("kiro run: the plant is done after")
    if as_json:
        assert json.loads(captured.out) == written
        assert captured.out == jsonsafe.dumps(written, indent=2) + "\n"
    else:
        rows = _rows(captured.out)
        assert rows["watchdog trips"] == "4" and rows["real-time factor"].startswith("0.25")
        assert captured.out.startswith("kiro run: step_wall / tank, lockstep, layout per-node")


def test_kiro_run_quiet_prints_no_progress(monkeypatch, capsys):
    monkeypatch.setattr(run, "run_graph", lambda *_a, progress=None, **_kw: (progress is None) and _fake_result())
    assert cli.main(["run", "--duration", "0.05", "--quiet", "--json"]) == 0
    assert len(capsys.readouterr().err.strip().splitlines()) == 1  # the start line only


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def _drive(progress: RunProgress, clock: Clock, start_s: float, run_s: float, tick_s: float = 0.05):
    """A run of the graph as the run's loop calls the progress: ``start_s`` of start, ``run_s`` of stepping at
    half real time (the plant's timing status every second), ticks every ``tick_s``, a new input event at each tick
    (the line's text changes on every tick)."""
    t_start = clock.t
    while clock.t - t_start < start_s:
        ready = PEERS[: int(len(PEERS) * (clock.t - t_start) / start_s)]
        progress(_observer(ready=ready))
        clock.t += tick_s
    up = clock.t
    while clock.t - up < run_s:
        status_at = up + int(clock.t - up)  # the plant's 1 Hz status: its sim time then
        progress(_observer(stepping_at=up, sim=round(0.5 * (status_at - up), 3), trips=int(clock.t - up) // 3,
                           errors=1, ready=PEERS, inputs={"/wrench: stale": round((clock.t - up) / tick_s),
                                                          "/wrench: foreign": 1}))
        clock.t += tick_s
    progress(_observer(stepping_at=up, sim=0.5 * run_s), finished=True)
    progress.close()


def test_off_a_terminal_the_progress_is_at_most_a_line_a_second():
    out, clock = io.StringIO(), Clock()
    progress = RunProgress(6.0, stream=out, tty=False, clock=clock)
    progress.starting(5)
    _drive(progress, clock, start_s=3.0, run_s=12.0)
    lines = out.getvalue().splitlines()
    assert "\r" not in out.getvalue()
    events = [x for x in lines if x.startswith(("kiro run: starting 5", "kiro run: nodes up", "kiro run: the plant"))]
    assert len(events) == 3
    ticks = [x for x in lines if x not in events]
    assert 6 <= len(ticks) <= 3 + 12 + 1, lines  # 15 s of ticks at 20 a second: about one line a second
    running = [x for x in ticks if x.startswith("kiro run: sim ")]
    assert len(running) >= 10
    last = running[-1]
    assert last.startswith("kiro run: sim 5.50/6.00 s (92 %), ")
    assert re.search(r"watchdog trips 3, input events 2[23]\d, errors 1$", last), last
    assert "RTF 0.50" in last  # 0.5 s of sim time a second
    assert lines[-1].startswith("kiro run: the plant is done after 15.")
    starting = [x for x in ticks if x.startswith("kiro run: starting the nodes")]
    assert starting[0].startswith(f"kiro run: starting the nodes (0 s): 0 of {len(PEERS)} ready")
    assert f"{len(PEERS) - 1} of {len(PEERS)} ready" in starting[-1]


def test_on_a_terminal_the_progress_is_one_line_rewritten_in_place(monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")  # the line is cut to the terminal's width
    out, clock = io.StringIO(), Clock()
    progress = RunProgress(6.0, stream=out, tty=True, clock=clock)
    progress.starting(5)
    _drive(progress, clock, start_s=1.0, run_s=4.0)
    text = out.getvalue()
    assert text.count("\r") >= 75  # every tick with news (here: an input event each) rewrites the line
    # the line in place is ended before each event: starting, up, done (and nothing else on lines of its own)
    assert len(text.split("\n")) == 3 + 2 + 1, text.split("\n")  # + the two lines in place, + "" after the last
    assert re.search(r"watchdog trips 1, input events \d+, errors 1\s*$", text.split("\n")[3])
    assert text.endswith("stopping the nodes\n")


def test_kiro_sims_progress_off_a_terminal_is_at_most_a_line_a_second():
    out, clock = io.StringIO(), Clock()
    progress = SimProgress("step_wall/tank", stream=out, tty=False, clock=clock)
    for k in range(0, 12001, 1000):  # the engine's calls: every 1000 periods, here 0.25 s apart
        progress(k, 12001)
        clock.t += 0.25
    progress.close()
    lines = out.getvalue().splitlines()
    assert 3 <= len(lines) <= 4 and "\r" not in out.getvalue(), lines
