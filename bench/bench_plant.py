"""Benchmark: wall time of the plant per simulated millisecond (one control period).

Prints, for the configured ``plant.substeps`` (config/kiro.yaml):
  Plant.step       the whole period as the simulator calls it (plant_advance + measure())
  plant_advance    the compiled RK4 integration alone
  measure()        the sensor read-out alone (Pinocchio kinematics, contact force, Measurement)
and ``Plant.step`` again for substeps 2, 4 and 8 as ratios to the configured value. Each figure is
the median of RUNS runs of N_STEPS periods after a warm-up that triggers numba compilation; the
real-time factor is 1 ms / (wall time per period). Target: real-time factor ≥ 8.

The valve input is the varied one of test_plant.py (u_i = 1.5 sin(2π f_i t + i) V), so the arm
moves; every run starts from ``reset()``.

Run: .venv/bin/python bench/bench_plant.py [N_STEPS] [RUNS]
"""

import os

os.environ["OPENBLAS_NUM_THREADS"] = "1"  # before numpy is imported

import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

from kiro_hydraulic.config import load_config  # noqa: E402
from kiro_hydraulic.model.plant import Plant, plant_advance  # noqa: E402

N_STEPS = int(sys.argv[1]) if len(sys.argv) > 1 else 2000
RUNS = int(sys.argv[2]) if len(sys.argv) > 2 else 7
FREQ_HZ = np.array([0.7, 1.1, 1.7, 2.3, 2.9, 3.7])
TARGET_RTF = 8.0


def valve_inputs(n: int, dt: float) -> np.ndarray:
    t = np.arange(n)[:, None] * dt
    return 1.5 * np.sin(2.0 * np.pi * FREQ_HZ * t + np.arange(6))


def median_us_per_period(run) -> float:
    """Median over RUNS of (wall time of ``run()`` / N_STEPS) in µs; ``run`` does N_STEPS periods."""
    times = []
    for _ in range(RUNS):
        t0 = time.perf_counter()
        run()
        times.append((time.perf_counter() - t0) / N_STEPS * 1e6)
    return statistics.median(times)


def bench_step(plant: Plant, U: np.ndarray) -> float:
    def run():
        plant.reset()
        for u in U:
            plant.step(u)

    return median_us_per_period(run)


def bench_advance(plant: Plant, U: np.ndarray) -> float:
    args, dt, substeps = plant.model_args, plant.dt, plant.substeps

    def run():
        y = plant.initial_state()
        for k, u in enumerate(U):
            y = plant_advance(k * dt, dt, substeps, y, u, *args)

    return median_us_per_period(run)


def bench_measure(plant: Plant) -> float:
    def run():
        for _ in range(N_STEPS):
            plant.measure()

    return median_us_per_period(run)


def main() -> None:
    cfg = load_config()
    configured = int(cfg["plant.substeps"])
    plant = Plant(cfg)
    U = valve_inputs(N_STEPS, plant.dt)
    period_us = plant.dt * 1e6
    for u in U[:50]:  # warm-up: numba compilation (or cache load) and Pinocchio first calls
        plant.step(u)
    plant_advance(0.0, plant.dt, configured, plant.y, U[0], *plant.model_args)

    print(
        f"plant benchmark: {RUNS} runs x {N_STEPS} periods of {plant.dt * 1e3:g} ms, median; "
        f"substeps = {configured} (configured)"
    )
    step_us = bench_step(plant, U)
    advance_us = bench_advance(plant, U)
    measure_us = bench_measure(plant)
    rtf = period_us / step_us
    print(
        f"  Plant.step       {step_us:8.1f} us per simulated ms   real-time factor {rtf:6.2f}"
        f"   ({'meets' if rtf >= TARGET_RTF else 'BELOW'} target {TARGET_RTF:g})"
    )
    print(
        f"  plant_advance    {advance_us:8.1f} us   ({100 * advance_us / step_us:5.1f} % of step)"
        f"   real-time factor {period_us / advance_us:6.2f}"
    )
    print(f"  measure()        {measure_us:8.1f} us   ({100 * measure_us / step_us:5.1f} % of step)")
    print(f"  rest (Python)    {step_us - advance_us - measure_us:8.1f} us")

    print("substeps sweep (Plant.step):")
    for s in (2, 4, 8):
        p = plant if s == configured else Plant(load_config(overrides={"plant.substeps": s}))
        for u in U[:50]:
            p.step(u)
        us = bench_step(p, U)  # the configured value is measured again: its ratio shows the run-to-run noise
        print(
            f"  substeps {s}:  {us:8.1f} us per simulated ms   real-time factor {period_us / us:6.2f}"
            f"   x{us / step_us:5.2f} of configured"
        )


if __name__ == "__main__":
    main()
