"""Node-graph benchmarks (real processes, as `kiro run` starts them).

    python bench/bench_graph.py [--duration 12] [--runs 3] [--skip-ring]

1. executor choice: a 4-process ring passing one Float64MultiArray around (trivial work), cycles/s with
   rclpy's SingleThreadedExecutor vs the nodes' WaitLoop (hand-rolled wait-set/take loop);
2. lockstep real-time factor of the full graph with the recorder on, case 1 (median of --runs);
3. realtime: controller rate, p99 period, commands older than 2 ms at the plant, watchdog trips, summary.
Figures are printed; the machine's load average is printed too (other jobs share the 2 cores).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from kiro_hydraulic.cli.run import claim_domain, graph_env, recorder_available, run_graph, summary_from_bag  # noqa: E402
from kiro_hydraulic.config import load_config  # noqa: E402

RING_CHILD = r'''
import sys, time, rclpy
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray
from kiro_hydraulic.nodes.common import RELIABLE, WaitLoop
from kiro_hydraulic.bag import cdr
i, n, kind, cycles = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3], int(sys.argv[4])
rclpy.init()
node = Node(f"ring{i}")
pub = node.create_publisher(Float64MultiArray, f"ring{(i + 1) % n}", RELIABLE)
count = [0]
payload = cdr.encode_float64_multi_array([0.0] * 12)
def on(_m, _info=None):
    count[0] += 1
    pub.publish(payload)
if kind == "executor":
    node.create_subscription(Float64MultiArray, f"ring{i}", lambda m: on(m), RELIABLE, raw=True)
else:
    loop = WaitLoop(node); loop.subscribe(f"ring{i}", "std_msgs/msg/Float64MultiArray", on)
while pub.get_subscription_count() < 1 or node.count_publishers(f"ring{i}") < 1:
    time.sleep(0.05)
time.sleep(1.0)
t0 = time.perf_counter()
if i == 0:
    pub.publish(payload)
while count[0] < cycles and time.perf_counter() - t0 < 60:
    if kind == "executor":
        rclpy.spin_once(node, timeout_sec=0.1)
    else:
        loop.spin_once(0.1)
if i == 0:
    print(f"{cycles / (time.perf_counter() - t0):.0f}")
'''


def ring(kind: str, n: int = 4, cycles: int = 3000) -> float:
    with claim_domain() as domain:
        env = graph_env(domain)
        procs = [subprocess.Popen([sys.executable, "-c", RING_CHILD, str(i), str(n), kind, str(cycles)], env=env,
                                  stdout=subprocess.PIPE, text=True) for i in range(n)]
        out = procs[0].communicate(timeout=120)[0]
        for p in procs[1:]:
            p.kill()
            p.wait()
    return float(out.strip().splitlines()[-1])


def graph(mode: str, duration: float, tmp: Path, tag: str) -> dict:
    recorder = recorder_available()
    overrides = {"scenario.duration_s": duration, "graph.mode": mode, "graph.extra_subscribers": int(recorder)}
    cfg = load_config("step_wall", overrides=overrides)
    bag = tmp / f"{tag}.mcap"
    logs = tmp / tag
    logs.mkdir()
    res = run_graph(cfg, str(bag) if recorder else None, logs)
    res["summary"] = summary_from_bag(bag) if recorder and bag.is_file() else {}
    return res


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=12.0)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--skip-ring", action="store_true")
    a = ap.parse_args()
    print(f"load average at start: {os.getloadavg()}  (2 cores shared with other jobs)")
    if not a.skip_ring:
        for kind in ("executor", "waitloop"):
            print(f"4-process ring, {kind:9s}: {ring(kind):6.0f} cycles/s")
    with tempfile.TemporaryDirectory() as t:
        tmp = Path(t)
        rtf = []
        for i in range(a.runs):
            r = graph("lockstep", a.duration, tmp, f"lockstep{i}")
            p = r["timing"]["kiro_plant"]
            rtf.append(p["realtime_factor"])
            print(f"lockstep run {i}: RTF {p['realtime_factor']:.3f} (period p50 {p['period_p50_ms']:.3f} ms, "
                  f"p99 {p['period_p99_ms']:.3f} ms), recorder={r['recorder']}, load {os.getloadavg()[0]:.2f}")
        print(f"lockstep RTF, case 1, {a.duration:g} s, recording on: median {statistics.median(rtf):.3f} "
              f"over {a.runs} runs")
        r = graph("realtime", a.duration, tmp, "realtime")
        c, p = r["timing"]["kiro_controller"], r["timing"]["kiro_plant"]
        rate = c["cycles"] / a.duration
        print(f"realtime: controller {rate:.0f} Hz, period p50 {c['period_p50_ms']:.3f} / p99 {c['period_p99_ms']:.3f}"
              f" / max {c['period_max_ms']:.3f} ms, missed {c['missed_deadlines']}, sensor->command latency p50 "
              f"{c.get('latency_p50_ms')} p99 {c.get('latency_p99_ms')} ms")
        print(f"realtime: plant missed {p['missed_deadlines']} deadlines, commands older than 2 ms in "
              f"{100 * p.get('cmd_older_than_2ms_fraction', float('nan')):.2f} % of steps, watchdog trips "
              f"{p.get('watchdog_trips')}, RTF {p.get('realtime_factor')}")
        print("realtime summary:", json.dumps(r["summary"]))
    print(f"load average at end: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
