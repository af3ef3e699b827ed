"""Does the real-time guard demote a process whose main thread is starved, or does the hard limit kill it?

    python bench/bench_rt_guard_starvation.py [--runs 3] [--variants fifo,rr,guard]

Why: kiro_hydraulic/rt.py guards a real-time node with ``RLIMIT_RTTIME``. At ``rt.guard_ms`` of CPU
without blocking the kernel sends SIGXCPU, and a Python handler demotes the process; 1 s later the hard
limit sends SIGKILL. A Python handler runs only in the main thread. In one realtime hostile-input test
(docs/flake-count.md) a node died with SIGKILL and said nothing of a demotion.

Each run is a child process pinned to CPU 1 at priority 40 (root needed), guarded like a node (100 ms
soft, 1.1 s hard). A thread in it multiplies matrices for 3 s; numpy releases the GIL, and the thread
never blocks, like a middleware thread that does not block. The main thread sleeps 1 ms at a time.
Variants:

- ``fifo``: SCHED_FIFO and the Python handler (rt.py today);
- ``rr``: SCHED_RR and the Python handler (``rt.policy`` rr);
- ``guard``: SCHED_FIFO, with SIGXCPU blocked in every thread but a guard thread at priority 41 that
  waits for it with ``sigwait`` and demotes the process.

Prints per variant how many runs survived, and when the demotion came (seconds after the busy thread
was started; the start itself may wait for the busy thread's first slice).
"""

from __future__ import annotations

import argparse
import os
import resource
import signal
import subprocess
import sys
import threading
import time

PRIORITY = 40
SOFT_US, HARD_US = 100_000, 1_100_000
BUSY_S = 3.0


def _demote(demoted: list) -> None:
    for tid in os.listdir("/proc/self/task"):
        try:
            os.sched_setscheduler(int(tid), os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            pass
    demoted.append(time.monotonic())


def child(variant: str) -> None:
    import numpy as np

    os.sched_setaffinity(0, {1})
    demoted: list[float] = []
    signal.signal(signal.SIGXCPU, lambda *_: _demote(demoted))
    if variant == "guard":
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGXCPU})  # inherited by every thread started later

        def guard():
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(PRIORITY + 1))
            signal.sigwait({signal.SIGXCPU})
            _demote(demoted)

        threading.Thread(target=guard, daemon=True).start()
    resource.setrlimit(resource.RLIMIT_RTTIME, (SOFT_US, HARD_US))
    os.sched_setscheduler(0, os.SCHED_RR if variant == "rr" else os.SCHED_FIFO, os.sched_param(PRIORITY))
    a = np.random.default_rng(0).random((1500, 1500))

    def busy():
        end = time.monotonic() + BUSY_S
        while time.monotonic() < end:
            a @ a

    t0 = time.monotonic()
    t = threading.Thread(target=busy)
    t.start()
    while t.is_alive():
        time.sleep(0.001)
    print(f"{demoted[0] - t0:.3f}" if demoted else "never", flush=True)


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
