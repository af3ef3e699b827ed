"""Does the real-time guard demote a process whose main thread is starved, or does the hard limit kill it?

    python bench/bench_rt_guard_starvation.py [--runs 3] [--variants handler,rr,guard]

Why: kiro_hydraulic/rt.py guards a real-time node with ``RLIMIT_RTTIME``. At ``rt.guard_ms`` of CPU
without blocking the kernel sends SIGXCPU, and the guard demotes the process; 1 s later the hard limit
sends SIGKILL. A Python signal handler runs only in the main thread, so rt.py takes SIGXCPU in a guard
thread (``sigwait``, one priority above the loops) when every thread has it blocked
(``rt.block_guard_signal`` before any thread starts), and falls back to the handler otherwise. In one
realtime hostile-input test (an earlier session's test runs) a node with the handler died by SIGKILL and said
nothing of a demotion.

Each run is a child process given a node's settings by ``rt.apply`` (priority 40, CPU 1, the guard at
100 ms soft and 1.1 s hard; root needed). A thread in it multiplies matrices for 3 s: numpy releases
the GIL, and the thread never blocks, like a middleware thread that does not block. The main thread
sleeps 1 ms at a time.
Variants:

- ``handler``: SCHED_FIFO, SIGXCPU not blocked: rt.apply falls back to the main thread's handler;
- ``rr``: the same with SCHED_RR (``rt.policy`` rr);
- ``guard``: SCHED_FIFO after ``rt.block_guard_signal``: rt.apply's guard thread (a node today).

Prints per variant how many runs survived, and when the main thread saw itself demoted (seconds after
the busy thread was started; the start itself may wait for the busy thread's first slice).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import threading
import time

PRIORITY = 40
GUARD_MS = 100.0  # rt.guard_ms's default; rt.apply sets the hard limit 1 s above it
BUSY_S = 3.0


def child(variant: str) -> None:
    import numpy as np

    from kiro_hydraulic import rt

    want = {"priority": PRIORITY, "policy": "rr" if variant == "rr" else "fifo", "cpus": [1],
            "lock_memory": False, "guard_ms": GUARD_MS}
    if variant == "guard":
        rt.block_guard_signal()  # as a node does before rclpy.init: every thread started later inherits it
    g = rt.apply(want)  # a node's settings and guard, as rt.py gives them
    assert not g.refused, g.refused
    assert g.guard_by == ("thread" if variant == "guard" else "handler"), g.guard_by
    a = np.random.default_rng(0).random((1500, 1500))

    def busy():
        end = time.monotonic() + BUSY_S
        while time.monotonic() < end:
            a @ a

    t0 = time.monotonic()
    t = threading.Thread(target=busy)
    t.start()
    demoted = None
    while t.is_alive():
        if demoted is None and os.sched_getscheduler(0) == os.SCHED_OTHER:
            demoted = time.monotonic() - t0
        time.sleep(0.001)
    print(f"{demoted:.3f}" if demoted is not None else "never", flush=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--variants", default="handler,rr,guard")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(args.child)
        return 0
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    for variant in args.variants.split(","):
        outcomes = []
        for _ in range(args.runs):
            p = subprocess.run([sys.executable, __file__, "--child", variant], capture_output=True, text=True,
                               env=env, timeout=60)
            outcomes.append(f"demoted at {p.stdout.strip()} s" if p.returncode == 0 else
                            f"killed by signal {-p.returncode}" if p.returncode < 0 else f"exit {p.returncode}")
        survived = sum(o.startswith("demoted") for o in outcomes)
        print(f"{variant:6s} survived {survived} of {args.runs}: {'; '.join(outcomes)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
