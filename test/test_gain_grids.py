"""Paper sec. 4.2 cases 2 and 3: the nine (K_pf, K_if) pairs of {1, 1.75, 2} × {1, 2, 3}."""

from __future__ import annotations

import pytest

from kiro_hydraulic.sim.sweep import run_grid

pytestmark = pytest.mark.slow  # full engine runs of every gain pair

KPF = [1.0, 1.75, 2.0]
KIF = [1.0, 2.0, 3.0]
LOSS = 7.62


@pytest.fixture(scope="module")
def rippled():
    return run_grid("rippled_wall", KPF, KIF, jobs=2)


@pytest.fixture(scope="module")
def friction():
    return run_grid("friction", KPF, KIF, jobs=2)


def test_rippled_wall_every_gain_pair_detects_within_40_ms_of_the_loss(rippled):
    assert len(rippled) == 9
    late = [(s["K_pf"], s["K_if"], s["detection_time_s"]) for s in rippled
            if s["detection_time_s"] is None or not 0.0 < s["detection_time_s"] - LOSS <= 0.04]
    assert not late, late


def test_friction_case_runs_all_pairs_and_reports_detection_times(friction, capsys):
    assert [(s["K_pf"], s["K_if"]) for s in friction] == [(p, i) for p in KPF for i in KIF]
    times = [s["detection_time_s"] for s in friction]
    with capsys.disabled():
        print("\ncase 3 detection times [s] (K_pf, K_if):",
              ", ".join(f"({s['K_pf']}, {s['K_if']}): {s['detection_time_s']}" for s in friction))
    # every pair still detects the loss after it happens (the paper: times differ between pairs)
    assert all(t is not None and t > LOSS for t in times), times
