"""Gain sweeps over the in-process engine (paper sec. 4.2: K_pf × K_if grids), in parallel.

Each grid point is an independent ``kiro sim`` run; points are farmed out to a process pool
(``jobs`` workers, spawn context so no state leaks between points). Returns the summaries in
grid order.
"""

from __future__ import annotations

import itertools
import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor


def _point(args) -> dict:
    scenario, controller, kpf, kif, overrides = args
    from kiro_hydraulic.cli.main import simulate

    summary = simulate(scenario, controller, {**overrides, "impedance.K_pf": [kpf] * 3, "impedance.K_if": [kif] * 3})
    summary.update({"K_pf": kpf, "K_if": kif})
    return summary


def run_grid(scenario: str, kpf: list[float], kif: list[float], controller: str = "tank",
             overrides: dict | None = None, jobs: int = 2) -> list[dict]:
    """Summaries for every (K_pf, K_if) pair, K_pf major (the paper's Fig. 11-15 grid)."""
    points = [(scenario, controller, p, i, overrides or {}) for p, i in itertools.product(kpf, kif)]
    if jobs <= 1:
        return [_point(p) for p in points]
    with ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn")) as pool:
        return list(pool.map(_point, points))
