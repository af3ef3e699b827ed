"""Nine-point case-2 sweep (rippled wall, K_pf {1, 1.75, 2} × K_if {1, 2, 3}): --jobs 2 vs --jobs 1.

Each run is a fresh ``run_sweep`` into an empty directory (bags, overlay signals and summaries written,
as ``kiro sweep`` does; no figures). Prints the wall times, the speed-up (target >= 1.7 on 2 cores)
and the per-point cost: engine wall time (the simulation), bag + files time, and the sweep's wall
time per point. Usage: ``bench_sweep.py [DURATION_S]`` (default: the scenario's 12 s).
"""

import os
import statistics
import sys
import tempfile
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this checkout, not an installed copy

from kiro_hydraulic.sim.sweep import grid_points, run_point, run_sweep  # noqa: E402

KPF, KIF = [1.0, 1.75, 2.0], [1.0, 2.0, 3.0]


def sweep(jobs: int, overrides: dict) -> tuple[float, list[dict]]:
    with tempfile.TemporaryDirectory(prefix="bench_sweep_") as tmp:
        res = run_sweep(grid_points("rippled_wall", KPF, KIF, overrides=overrides), tmp, jobs=jobs, progress=False)
        assert len(res.computed) == 9
        return res.wall_time_s, res.summaries


def main() -> int:
    overrides = {"scenario.duration_s": float(sys.argv[1])} if len(sys.argv) > 1 else {}
    run_point(grid_points("rippled_wall", [2.0], [3.0], overrides={"scenario.duration_s": 0.05})[0])  # warm-up
    load0 = os.getloadavg()[0]
    t1, s1 = sweep(1, overrides)
    t2, s2 = sweep(2, overrides)
    load1 = os.getloadavg()[0]
    sim_s = s1[0]["sim_time_s"]
    for jobs, wall, rows in ((1, t1, s1), (2, t2, s2)):
        engine = statistics.mean(r["wall_time_s"] for r in rows)
        point = statistics.mean(r["point_wall_time_s"] for r in rows)
        cpu = statistics.mean(r["point_cpu_s"] for r in rows)
        print(f"--jobs {jobs}: 9 points x {sim_s:g} s sim in {wall:6.1f} s wall  ({wall / 9:5.2f} s per point); "
              f"per point: engine {engine:5.2f} s (RTF {sim_s / engine:4.1f}), bag+files {point - engine:4.2f} s, "
              f"CPU {cpu:5.2f} s; cores used (sum CPU / wall) {9 * cpu / wall:4.2f}")
    print(f"speed-up --jobs 2 vs --jobs 1: {t1 / t2:.2f} (target >= 1.7 on 2 cores; cpus here: {os.cpu_count()})")
    # the speed-up is only meaningful on an otherwise idle machine: "cores used" well below 2 with
    # --jobs 2 (or a 1-minute load average above ~2.2) means other processes took part of the cores
    print(f"1-min load average before/after: {load0:.1f} / {load1:.1f} (this bench alone: ~1 then ~2)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
