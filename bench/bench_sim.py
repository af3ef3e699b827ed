"""Real-time factor of `kiro sim --scenario step_wall` (12 s at 1 kHz, writing the MCAP bag).

Prints the median of 5 runs, with and without the bag in the same session (ratios, not absolutes,
are what compare across these shared machines). Target: RTF >= 5, stretch >= 20.
"""

import os
import statistics
import sys
import tempfile

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from kiro_hydraulic.cli.main import simulate  # noqa: E402


def main(runs: int = 5) -> int:
    simulate("step_wall", "tank", {"scenario.duration_s": 0.05})  # warm-up: numba kernels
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
