"""Does the real-time guard demote a process whose main thread is starved, or does the hard limit kill it?

    python bench/bench_rt_guard_starvation.py [--runs 3] [--variants fifo,rr,guard]

Why: kiro_hydraulic/rt.py guards a real-time node with ``RLIMIT_RTTIME``. At ``rt.guard_ms`` of CPU
without blocking the kernel sends SIGXCPU, and a Python handler demotes the process; 1 s later the hard
limit sends SIGKILL. A Python handler runs only in the main thread. In one realtime hostile-input test
(docs/flake-count.md) a node died with SIGKILL and said nothing of a demotion.

Each run is a child process given a node's settings by ``rt.apply`` (priority 40, CPU 1, the guard at
100 ms soft and 1.1 s hard; root needed). A thread in it multiplies matrices for 3 s: numpy releases
the GIL, and the thread never blocks, like a middleware thread that does not block. The main thread
sleeps 1 ms at a time.
Variants:

- ``fifo``: SCHED_FIFO and rt.py's Python handler (a node today);
- ``rr``: SCHED_RR and rt.py's Python handler (``rt.policy`` rr);
- ``guard``: SCHED_FIFO, with SIGXCPU blocked in every thread but a guard thread at priority 41 that
  waits for it with ``sigwait`` and demotes the process (``rt.release``).

Prints per variant how many runs survived, and when the main thread saw itself demoted (seconds after
the busy thread was started; the start itself may wait for the busy thread's first slice).
"""

from __future__ import annotations

import argparse
import os
import signal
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
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGXCPU})  # inherited by every thread started later
    g = rt.apply(want)  # a node's settings and guard, as rt.py gives them
    assert not g.refused, g.refused
    if variant == "guard":

        def guard():
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(PRIORITY + 1))
            signal.sigwait({signal.SIGXCPU})
            rt.release()

        threading.Thread(target=guard, daemon=True).start()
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
    ap.add_argument("--variants", default="fifo,rr,guard")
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
