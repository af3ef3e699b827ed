"""kiro report: the paper's figures (Figs 6-10) and the metrics table from bags made here (8.5 s runs)."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest
from matplotlib import image

from kiro_hydraulic.cli.main import main, simulate
from kiro_hydraulic.report.build import CONTROLLER_LABEL, build_report, label_runs

FIGS = ("fig06_x.png", "fig07_y.png", "fig08_z.png", "fig09_tank.png", "fig10_force.png")
SHORT = {"scenario.duration_s": 8.5}


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    d = tmp_path_factory.mktemp("report_bags")
    out = {}
    for controller in ("tank", "conventional"):
        out[controller] = d / f"step_wall_{controller}.mcap"
        simulate("step_wall", controller, SHORT, out=str(out[controller]))
    return out


@pytest.fixture(scope="module")
def built(bags, tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    return out, build_report([bags["tank"], bags["conventional"]], out)


@pytest.fixture(scope="module")
def report(built):
    return built[0]


def _is_drawn(path) -> bool:
    """A PNG with real content: several distinct grey levels, not one flat colour."""
    px = image.imread(path)
    grey = px[..., :3].mean(axis=2)
    return px.shape[0] > 300 and px.shape[1] > 600 and grey.std() > 0.05 and len(np.unique(grey.round(2))) > 20


@pytest.mark.slow
def test_every_figure_is_written_and_has_content(report):
    for name in FIGS:
        path = report / name
        assert path.is_file(), name
        assert path.stat().st_size > 20_000, (name, path.stat().st_size)
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
        assert _is_drawn(path), name


@pytest.mark.slow
def test_metrics_json_and_markdown_hold_both_runs_with_the_bag_summaries(bags, report):
    """The report's own metrics are those of ``kiro summary BAG``, one table row per bag."""
    metrics = json.loads((report / "metrics.json").read_text())
    assert set(metrics) == {str(bags["tank"]), str(bags["conventional"])}
    tank, conv = metrics[str(bags["tank"])], metrics[str(bags["conventional"])]
    assert tank["controller"] == "tank" and conv["controller"] == "conventional"
    assert 0.0 < tank["detection_time_s"] - 7.62 <= 0.04  # the tank detects the loss
    assert conv["detection_time_s"] is None and conv["recontact_time_s"] > 7.62  # conventional drives on
    md = (report / "metrics.md").read_text().splitlines()
    table = [line for line in md if line.startswith("| ")]
    assert len(table) == 3, md  # header + two runs
    assert f"| {tank['detection_time_s']:g} |" in table[1] and "step_wall_tank.mcap" in table[1]
    assert "| - |" in table[2]  # no detection for the conventional run


@pytest.mark.slow
def test_runs_read_from_bags_are_in_plot_units_and_labelled_like_the_paper(built):
    runs = built[1]["runs"]
    run = runs[0]
    assert [r.label for r in runs] == [CONTROLLER_LABEL["tank"], CONTROLLER_LABEL["conventional"]]
    assert run.x.shape[1] == 3 and 1900.0 < run.x[0, 0] < 2100.0  # mm: starts at x = 2000 mm
    assert run.wall_x[0] == pytest.approx(2200.0) and run.wall_x[-1] == pytest.approx(2530.0)
    assert run.T_u_j == 32.0 and run.force_desired_n == 100.0
    assert run.detection_time_s == pytest.approx(run.summary["detection_time_s"])
    assert run.gains == (2.0, 3.0)
    assert runs[1].detection_time_s is None and np.all(runs[1].beta == 1.0)


@pytest.mark.slow
def test_the_same_controller_twice_is_labelled_by_bag_name(built, bags):
    runs = [copy.copy(built[1]["runs"][0]), copy.copy(built[1]["runs"][0])]
    label_runs(runs, [bags["tank"], bags["tank"].with_name("other.mcap")])
    assert [r.label for r in runs] == ["tank (step_wall_tank)", "tank (other)"]


@pytest.mark.slow
def test_a_single_bag_gives_the_figures_too(bags, tmp_path):
    assert main(["report", str(bags["tank"]), "--out", str(tmp_path)]) == 0
    assert all(_is_drawn(tmp_path / name) for name in FIGS)


def test_missing_or_unreadable_bag_is_one_line_and_exit_2(tmp_path, capsys):
    assert main(["report", str(tmp_path / "nope.mcap"), "--out", str(tmp_path / "o")]) == 2
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not a bag at all")
    assert main(["report", str(junk), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(line.startswith("kiro report: ") for line in err), err


@pytest.mark.slow
def test_figures_are_drawn_for_the_golden_bags(tmp_path):
    """The committed golden bags (windows around the loss) report like full runs."""
    from pathlib import Path

    golden = Path(__file__).resolve().parent.parent / "bags"
    bags = [golden / "step_wall_tank.mcap", golden / "step_wall_conventional.mcap"]
    build_report(bags, tmp_path)
    for name in FIGS:
        assert _is_drawn(tmp_path / name), name
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics[str(bags[0])]["detection_time_s"] == json.loads(bags[0].with_suffix(".json").read_text())[
        "detection_time_s"]
