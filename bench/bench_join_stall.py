"""What a participant joining the domain costs real-time loops, by which threads run at real-time priority.

    python bench/bench_join_stall.py [--loops 4] [--joins 5] [--busy-ms 0.3] [--runs 2] [--variants data,all]

``--loops`` processes stand in for the graph's nodes: each an rclpy node with the endpoints of a graph node
(six publishers and five subscriptions of JointState, the parameter services), at SCHED_FIFO 40 through
``rt.apply`` with ``rt.threads`` = the variant, running a 1 kHz loop on the wait set (the WaitLoop) that spends
``--busy-ms`` of CPU per period (four loops at 0.3 ms are the graph's ~1.2 cores). Once all run, a fifth
process joins the domain (an rclpy node, as ``ros2 node list`` starts one) and leaves, ``--joins`` times, 1 s
apart. Printed per variant, alternating run by run: every loop's largest period while the joins go on and
before them, and the count of periods longer than 5 ms. The variants are the schema's ``rt.threads``:
``data`` (the loop and the DDS data path at the priority, discovery at normal scheduling) and ``all``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from kiro_hydraulic.launcher.domain import claim_domain, graph_env  # noqa: E402

LOOP = r'''
import json, sys, time
from kiro_hydraulic import rt
rt.block_guard_signal()
import rclpy
from sensor_msgs.msg import JointState
from kiro_hydraulic.nodes.waitloop import WaitLoop
i, variant, busy_s, seconds = int(sys.argv[1]), sys.argv[2], float(sys.argv[3]), float(sys.argv[4])
rclpy.init()
node = rclpy.create_node(f"stall_loop_{i}")
pubs = [node.create_publisher(JointState, f"t{i}_{k}", 10) for k in range(6)]
loop = WaitLoop(node)
for k in range(5):
    loop.subscribe(f"t{(i + 1) % 4}_{k}", "sensor_msgs/msg/JointState", lambda b, info: None)
time.sleep(1.0)
rt.apply({"policy": "fifo", "priority": 40, "cpus": None, "lock_memory": True, "guard_ms": 500.0,
          "threads": variant})
print("ready", flush=True)
periods, t0 = [], time.perf_counter()
nxt = t0
while time.perf_counter() - t0 < seconds:
    nxt += 0.001
    now = time.perf_counter()
    while now < nxt:
        loop.spin_once(nxt - now)
        now = time.perf_counter()
    periods.append((now - t0, now))
    end = time.thread_time() + busy_s
    while time.thread_time() < end:
        pass
rt.release()
ts = [t for t, _ in periods]
dts = [b[1] - a[1] for a, b in zip(periods, periods[1:])]
print(json.dumps({"t": ts[1:], "dt": dts}), flush=True)
'''

JOIN = "import time, rclpy; rclpy.init(); n = rclpy.create_node('stall_joiner'); time.sleep(0.5)"


def run(variant: str, a, domain: int) -> dict:
    env = graph_env(domain)
    seconds = 3.0 + a.joins * 1.0 + 1.0
    loops = [subprocess.Popen([sys.executable, "-c", LOOP, str(i), variant, str(a.busy_ms * 1e-3), str(seconds)],
                              env=env, stdout=subprocess.PIPE, text=True, cwd=ROOT) for i in range(a.loops)]
    for p in loops:
        assert p.stdout.readline().strip() == "ready"
    t_start = time.perf_counter()
    time.sleep(2.0)
    joins_from = time.perf_counter() - t_start
    for _ in range(a.joins):
        subprocess.run([sys.executable, "-c", JOIN], env=env, cwd=ROOT, check=True)
        time.sleep(0.5)
    joins_to = time.perf_counter() - t_start
    out = {"before_max_ms": [], "joins_max_ms": [], "joins_over_5ms": []}
    for p in loops:
        data = json.loads(p.stdout.readline())
        p.wait()
        before = [d for t, d in zip(data["t"], data["dt"], strict=True) if 0.5 < t < joins_from]
        during = [d for t, d in zip(data["t"], data["dt"], strict=True) if joins_from <= t < joins_to + 0.5]
        out["before_max_ms"].append(round(max(before) * 1e3, 2))
        out["joins_max_ms"].append(round(max(during) * 1e3, 2))
        out["joins_over_5ms"].append(sum(d > 0.005 for d in during))
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--loops", type=int, default=4)
    ap.add_argument("--joins", type=int, default=5)
    ap.add_argument("--busy-ms", type=float, default=0.3)
    ap.add_argument("--runs", type=int, default=2)
    ap.add_argument("--variants", default="data,all")
    a = ap.parse_args()
    print(f"load {os.getloadavg()}; {a.loops} loops at FIFO 40, {a.busy_ms} ms CPU per 1 ms period, {a.joins} joins",
          flush=True)
    got: dict[str, list[dict]] = {}
    for r in range(a.runs):
        for variant in a.variants.split(","):
            with claim_domain() as domain:
                res = run(variant, a, domain)
            got.setdefault(variant, []).append(res)
            print(f"  run {r} rt.threads={variant}: {json.dumps(res)} load {os.getloadavg()[0]:.2f}", flush=True)
    for variant, rows in got.items():
        joins = [max(r["joins_max_ms"]) for r in rows]
        before = [max(r["before_max_ms"]) for r in rows]
        over = [sum(r["joins_over_5ms"]) for r in rows]
        print(f"rt.threads={variant}: loop period max over the joins median {statistics.median(joins):.1f} ms "
              f"({joins}), before them {statistics.median(before):.1f} ms ({before}); periods > 5 ms in the joins "
              f"{over}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
