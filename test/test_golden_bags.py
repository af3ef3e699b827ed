"""Golden bags in bags/: size, completeness, `kiro summary` == the stored JSON, independent readers.

The bags and their JSON are regenerated together (bags/regenerate.sh), so these tests hold for any
config; they fail if the summary code, the bag layout or the readers drift apart.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from bag_independent import independent_counts

from kiro_hydraulic.bag import topic_counts
from kiro_hydraulic.bag.check import OK, check
from kiro_hydraulic.cli.main import main
from kiro_hydraulic.sim.recording import METADATA_NAME, read_metadata

BAGS = Path(__file__).resolve().parents[1] / "bags"
GOLDEN = sorted(BAGS.glob("*.mcap"))
REQUIRED = {"step_wall_tank.mcap", "step_wall_conventional.mcap", "step_wall_tank_replay.mcap"}


def test_required_golden_bags_exist():
    assert REQUIRED <= {p.name for p in GOLDEN}
    for bag in GOLDEN:
        assert bag.with_suffix(".json").is_file(), f"{bag.name}: no summary JSON beside it"
        assert bag.stat().st_size <= 5 * 1024 * 1024, f"{bag.name} is larger than 5 MB"
        assert bag.name in (BAGS / "README.md").read_text(), f"{bag.name} not described in bags/README.md"


@pytest.mark.parametrize("bag", GOLDEN, ids=lambda p: p.name)
def test_summary_equals_stored_json(bag, tmp_path, capsys):
    out = tmp_path / "s.json"
    assert main(["summary", str(bag), "--summary-json", str(out)]) == 0
    capsys.readouterr()
    assert json.loads(out.read_text()) == json.loads(bag.with_suffix(".json").read_text())


@pytest.mark.slow
@pytest.mark.parametrize("bag", GOLDEN, ids=lambda p: p.name)
def test_golden_bag_is_complete_and_independently_readable(bag):
    assert check(bag).status == OK
    meta = read_metadata(bag, METADATA_NAME)
    assert meta["scenario"] == "step_wall" and meta["config_yaml"]
    counts = topic_counts(bag)
    seen = independent_counts(bag)
    # the readers count what they decode, so a declared channel without messages (kiro sim declares
    # /parameter_events, which only the node graph publishes on) is not theirs to see
    assert set(seen["schemas"]) == set(counts)
    counts = {topic: n for topic, n in counts.items() if n}
    assert dict(seen["mcap_ros2"]) == counts
    assert dict(seen["rosbags"]) == counts  # every message, every channel (schema parsed by both)
    # JointStates with empty arrays (joint_states: no velocity, not measured; valve_command: effort only):
    # rosbags needs the padding trimmed
    assert set(seen["trimmed"]) <= {"joint_states", "valve_command"}


def test_golden_detection_in_window():
    tank = json.loads((BAGS / "step_wall_tank.json").read_text())
    assert tank["controller"] == "tank" and tank["contact_loss_time_s"] == 7.62
    conv = json.loads((BAGS / "step_wall_conventional.json").read_text())
    assert conv["controller"] == "conventional"
