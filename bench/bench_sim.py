"""Real-time factor of `kiro sim --scenario step_wall` (12 s at 1 kHz, writing the MCAP bag).

Prints the median of 5 runs, with and without the bag in the same session (ratios, not absolutes,
are what compare across these shared machines). Target: RTF >= 5, stretch >= 20.

``--profile``: instead, CPU time per period of each block of the engine loop (SOED, inner loop, outer
loop, trace recording, plant), median of ``--runs`` runs, thread CPU time (less sensitive to other
processes on the machine than wall time).
"""

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this checkout, not an installed copy

from kiro_hydraulic.cli.main import simulate  # noqa: E402


def profile_blocks(duration_s: float = 12.0) -> dict[str, float]:
    """µs of thread CPU time per period spent in each block of Engine.run's loop (same order of calls)."""
    from kiro_hydraulic.config import load_config
    from kiro_hydraulic.sim.engine import Engine, Trace

    e = Engine(load_config("step_wall", overrides={"scenario.duration_s": duration_s}), "tank")
    m = e.plant.reset()
    e.estimator.soed.reset(m.q)
    e.inner.reset()
    e.outer.reset(e.plant.q0)
    ref = (e.plant.q0.copy(), np.zeros(6), np.zeros(6))
    tr = e.trace = Trace(e.n_steps)
    spent = dict.fromkeys(("soed", "inner", "outer", "record", "plant"), 0.0)
    clock = time.thread_time
    for k in range(e.n_steps):
        t = k * e.dt
        c0 = clock()
        z = e.estimator.soed.step(m.q)
        c1 = clock()
        u = e.inner.step(m.q, z[1], m.p1, m.p2, m.wrench, *ref)
        c2 = clock()
        new_ref = e.outer.step(t, m.wrench, m.q)
        c3 = clock()
        e.record_period(tr, k, t, m, z, ref, u)
        c4 = clock()
        ref = new_ref
        if k + 1 < e.n_steps:
            m = e.plant.step(u)
        c5 = clock()
        for name, dt in zip(spent, (c1 - c0, c2 - c1, c3 - c2, c4 - c3, c5 - c4), strict=True):
            spent[name] += dt
    return {name: 1e6 * v / e.n_steps for name, v in spent.items()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--profile", action="store_true", help="CPU time per period by block instead of the RTF")
    args = ap.parse_args(argv)
    runs = args.runs
    simulate("step_wall", "tank", {"scenario.duration_s": 0.05})  # warm-up: numba kernels
    if args.profile:
        res = [profile_blocks() for _ in range(runs)]
        med = {name: statistics.median(r[name] for r in res) for name in res[0]}
        listed = "  ".join(f"{name} {v:.1f}" for name, v in med.items())
        print(f"kiro sim step_wall 12 s, us of CPU per period (median of {runs}): {listed}  "
              f"total {sum(med.values()):.1f}")
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        with_bag = [simulate("step_wall", "tank", out=os.path.join(tmp, f"r{i}.mcap"))["realtime_factor"]
                    for i in range(runs)]
    no_bag = [simulate("step_wall", "tank")["realtime_factor"] for _ in range(runs)]
    m_bag, m_no = statistics.median(with_bag), statistics.median(no_bag)
    listed = ", ".join(f"{r:.2f}" for r in with_bag)
    print(f"kiro sim step_wall 12 s: RTF median {m_bag:.2f} with MCAP (runs: {listed})")
    print(f"                         RTF median {m_no:.2f} without bag; bag costs {100 * (1 - m_bag / m_no):.0f} %")
    print(f"per simulated ms: {1000 / m_bag:.0f} us with MCAP (target RTF >= 5: <= 200 us)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
