"""Soak, the CI version of bench/bench_soak.py: a short realtime run of the whole graph.

45 s of realtime (the bench runs 10 minutes): each node's resident memory must not grow by more than
5 % after a 10 s warm-up, and the deadline figures must not trend: the plant's real-time factor per
10 s window must not fall by more than 0.15 per window (least-squares slope; a per-period cost that
grows with the run, like the old 1 Hz percentile over every period, shows here), and the
controller's missed-deadline rate must not rise by more than 0.25 per window over the windows in
which it ticked (on an overloaded machine the realtime controller idles when its newest joint_states
is older than 0.1 s, and has no rate in that window; with fewer than 3 such windows the controller
part is not checked). Realtime at 1 kHz cannot keep up on a 2-core machine, so the absolute rates
are not asserted. Plus the bounded timing statistics that make a long run possible.
"""

from __future__ import annotations

import importlib.util
import sys

import numpy as np
import pytest
from ros_procs import ROOT

from kiro_hydraulic.nodes.stats import Samples, TimingStats

SLOPE_TOL = 0.25
RTF_SLOPE_TOL = 0.15


def _bench():
    spec = importlib.util.spec_from_file_location("bench_soak", ROOT / "bench" / "bench_soak.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["bench_soak"] = mod
    spec.loader.exec_module(mod)
    return mod


def test_timing_statistics_keep_bounded_memory_and_exact_count_sum_and_max_over_a_long_run():
    stats = TimingStats(0.001)
    x = np.random.default_rng(3).exponential(0.001, 300_000)  # 5 minutes of 1 kHz periods
    ticks = np.cumsum(x)
    for t in ticks:
        stats.tick(float(t))
    x = np.concatenate([[0.0], np.diff(ticks)])  # the periods as the stats see them
    p = stats.periods
    assert isinstance(p, Samples) and len(p.values()) == p.cap < len(x)  # bounded
    assert p._a.nbytes <= 8 * p.cap
    s = stats.summary()
    assert s["cycles"] == len(x)
    assert abs(p.total - x[1:].sum()) < 1e-9 and p.max == x[1:].max()
    assert s["period_max_ms"] == round(float(x[1:].max() * 1e3), 4)
    # percentiles of the reservoir estimate those of the whole run
    assert abs(s["period_p50_ms"] - np.percentile(x[1:], 50) * 1e3) < 0.02
    assert abs(s["period_p99_ms"] - np.percentile(x[1:], 99) * 1e3) < 0.2


@pytest.mark.graph
def test_a_short_realtime_soak_grows_no_node_memory_and_its_missed_deadline_rate_does_not_drift():
    bench = _bench()
    out = bench.soak(45.0, window_s=10.0, warmup_s=10.0)
    assert set(out["rss"]) >= {"kiro_plant", "kiro_estimator", "kiro_controller", "kiro_impedance"}, out["rss"]
    for node, g in out["rss"].items():
        assert g["growth_pct"] <= 5.0, (node, g)
    ctrl = [r for r in out["missed_rate_per_window"]["kiro_controller"] if r is not None]
    if len(ctrl) >= 3:
        assert np.polyfit(np.arange(len(ctrl)), ctrl, 1)[0] <= SLOPE_TOL, out["missed_rate_per_window"]
    rtf = [r for r in out["missed_rate_per_window"]["plant_rtf"] if r is not None]
    assert len(rtf) >= 3 and np.polyfit(np.arange(len(rtf)), rtf, 1)[0] >= -RTF_SLOPE_TOL, rtf
