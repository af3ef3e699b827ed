"""`kiro run --bag`: the summary says whether the run finished and what the recorder lost per 1 kHz topic.

One short lockstep graph run (separate processes, recorder): in lockstep the plant waits for every
message of a period, so every 1 kHz topic has all its samples, which the summary must report as
``lost`` 0 of ``expected`` = duration / dt + 1.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.graph  # starts the node graph (kiro run)

DURATION = 0.3


def test_run_summary_reports_the_recorders_samples_per_1khz_topic_against_the_expected_count(tmp_path):
    bag = tmp_path / "run.mcap"
    p = subprocess.run([sys.executable, "-m", "kiro_hydraulic.cli.main", "run", "--mode", "lockstep", "--duration",
                        str(DURATION), "--bag", str(bag), "--summary-json", str(tmp_path / "s.json")],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    s = json.loads((tmp_path / "s.json").read_text())
    assert s["complete"] is True
    expected = int(round(DURATION / 1e-3)) + 1
    samples = s["recorded_samples"]
    assert {"/wrench", "/ee_pose", "/tank_state", "/valve_command", "/joint_states"} <= set(samples)
    for topic, v in samples.items():
        assert v["expected"] == expected and v["recorded"] + v["lost"] == expected, (topic, v)
        assert v["lost"] == 0, (topic, v)  # lockstep: nothing may be lost
    assert s["lost_samples"] == 0
