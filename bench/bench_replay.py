"""Replay timing accuracy at --rate 1: deviation of each publish instant from the bag's relative log time.

    python bench/bench_replay.py [BAG] [--runs 3] [--clock]

Default bag: bags/step_wall_tank.mcap (13 topics, 1 kHz, 2.5 s). Prints p50/p99/max |deviation| [ms]
per run and the median over runs. Target: p99 <= 2 ms.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("bag", nargs="?", default=str(ROOT / "bags" / "step_wall_tank.mcap"))
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--clock", action="store_true", help="also publish /clock at every new log time")
    a = ap.parse_args()
    os.environ.setdefault("ROS_DOMAIN_ID", str(200 + os.getpid() % 30))
    import rclpy

    from kiro_hydraulic.bag.replay import Player, open_bag, select_topics

    rclpy.init(args=[])
    node = rclpy.create_node("bench_replay")
    info = open_bag(a.bag)
    player = Player(node, info, select_topics(info, None, None), clock=a.clock)
    p99s, p50s = [], []
    for run in range(a.runs):
        s = player.play(rate=1.0)
        n = sum(s.counts.values())
        p50, p99, pmax = s.percentile_ms(50), s.percentile_ms(99), s.percentile_ms(100)
        p50s.append(p50)
        p99s.append(p99)
        print(f"run {run}: {n} messages in {s.wall_s:.3f} s (bag span {(info.end_ns - info.start_ns) * 1e-9:.3f} s): "
              f"|deviation| p50 {p50:.3f} ms, p99 {p99:.3f} ms, max {pmax:.3f} ms")
    print(f"replay --rate 1 ({Path(a.bag).name}{', --clock' if a.clock else ''}): median over {a.runs} runs: "
          f"p50 {statistics.median(p50s):.3f} ms, p99 {statistics.median(p99s):.3f} ms (target p99 <= 2 ms; "
          f"load avg {os.getloadavg()[0]:.1f})")
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
