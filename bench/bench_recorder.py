"""Recorder CPU share and drops at 12 topics x 1 kHz (publisher in a separate process).

    python bench/bench_recorder.py [--seconds 12] [--topics 12] [--rate 1000] [--executor] [--runs N]
        [--sim-time] [--writer chunk|mcap] [--take-period S] [--pub-depth D] [--profile OUT]

Prints the recorder's CPU share of one core over the publishing window (utime+stime from /proc),
messages published / recorded / dropped. ``--executor`` measures the alternative: a plain rclpy
SingleThreadedExecutor with raw-subscription callbacks writing to the same BagWriter.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
TICK = os.sysconf("SC_CLK_TCK")


def cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK


PROFILED_RECORDER = """
import cProfile, sys, time
from kiro_hydraulic.nodes.recorder_node import main
out = sys.argv.pop(1)
profile = cProfile.Profile(time.thread_time)  # CPU time of the main thread: preemption by other load not counted
profile.enable()
try:
    main(sys.argv)
finally:
    profile.disable()
    profile.dump_stats(out)
"""


def thread_cpu_s(pid: int) -> dict[str, float]:
    """CPU seconds per thread (name -> sum over threads of that name) of process ``pid``."""
    out: dict[str, float] = {}
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            text = (task / "stat").read_text()
        except OSError:
            continue
        name = text.split("(", 1)[1].rsplit(")", 1)[0]
        if task.name == str(pid):
            name = "main"
        fields = text.rsplit(")", 1)[1].split()
        out[name] = out.get(name, 0.0) + (int(fields[11]) + int(fields[12])) / TICK
    return out


def publisher(topics: int, rate: float, seconds: float, depth: int, sim_time: bool = False) -> None:
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from kiro_hydraulic.bag import cdr

    rclpy.init(args=[])
    node = rclpy.create_node("bench_publisher")
    pubs = [node.create_publisher(JointState, f"bench_{i}", depth) for i in range(topics)]
    clock = (node.create_publisher(Clock, "/clock", QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
             if sim_time else None)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and not all(p.get_subscription_count() for p in pubs + [clock] if p):
        time.sleep(0.02)
    time.sleep(0.5)
    print("START", flush=True)
    n = int(seconds * rate)
    t0 = time.perf_counter()
    names = [f"joint_{i}" for i in range(1, 7)]
    for k in range(n):
        if clock is not None:  # the plant's order: /clock first (serialized Clock = 4 bytes + the stamp)
            clock.publish(cdr.encode_clock(k * 1_000_000))
        data = cdr.encode_joint_state(k * 1_000_000, "", names, [0.1 * k] * 6, [0.0] * 6, [1.0] * 6)
        for p in pubs:
            p.publish(data)
        delay = t0 + (k + 1) / rate - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
    print("END " + json.dumps({"published": n * topics, "wall_s": time.perf_counter() - t0}), flush=True)
    time.sleep(1.0)
    node.destroy_node()
    rclpy.try_shutdown()


def executor_recorder(bag: str, topics: int) -> None:
    """The SingleThreadedExecutor alternative (for comparison only)."""
    import signal

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile
    from sensor_msgs.msg import JointState

    from kiro_hydraulic.bag import BagWriter, msgdefs

    rclpy.init(args=[])
    node = rclpy.create_node("bench_ste_recorder")
    writer = BagWriter(bag)
    counts = [0] * topics
    for i in range(topics):
        ch = writer.add_topic(f"/bench_{i}", msgdefs.JOINT_STATE)

        def cb(data, ch=ch, i=i):
            writer.write(ch, time.time_ns(), data)
            counts[i] += 1
        node.create_subscription(JointState, f"bench_{i}", cb, QoSProfile(depth=1000), raw=True)
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    while not stop:
        ex.spin_once(timeout_sec=0.05)
    writer.close()
    print("kiro_recorder counts " + json.dumps({"counts": {str(i): c for i, c in enumerate(counts)}}), flush=True)


def run(seconds: float, topics: int, rate: float, executor: bool, profile: str | None = None,
        writer: str = "chunk", take_period_s: float | None = None, pub_depth: int = 1000,
        sim_time: bool = False) -> dict:
    env = dict(os.environ, PYTHONPATH=str(ROOT), ROS_DOMAIN_ID=str(200 + os.getpid() % 30), PYTHONUNBUFFERED="1")
    with tempfile.TemporaryDirectory() as tmp:
        bag = f"{tmp}/bench.mcap"
        if executor:
            cmd = [sys.executable, __file__, "--_ste", bag, "--topics", str(topics)]
        else:
            names = "[" + ", ".join(f"bench_{i}" for i in range(topics)) + "]"
            module = ["-c", PROFILED_RECORDER, profile] if profile else ["-m", "kiro_hydraulic.nodes.recorder_node"]
            cmd = [sys.executable, *module, "--ros-args",
                   "-p", f"bag_path:={bag}", "-p", f"topics:={names}", "-p", "diagnostics_period_s:=0.0",
                   "-p", "discovery_timeout_s:=20.0", "-p", f"writer_backend:={writer}"]
            if sim_time:
                cmd += ["-p", "use_sim_time:=true"]
            if take_period_s is not None:
                cmd += ["-p", f"take_period_s:={take_period_s!r}"]
        rec = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        pub = subprocess.Popen([sys.executable, __file__, "--_publish", "--topics", str(topics), "--rate", str(rate),
                                "--seconds", str(seconds), "--pub-depth", str(pub_depth)]
                               + (["--sim-time"] if sim_time else []),
                               env=env, stdout=subprocess.PIPE, text=True)
        assert pub.stdout.readline().strip() == "START"
        c0, t0, th0 = cpu_s(rec.pid), time.monotonic(), thread_cpu_s(rec.pid)
        end = json.loads(pub.stdout.readline().split(" ", 1)[1])
        time.sleep(0.3)
        c1, t1, th1 = cpu_s(rec.pid), time.monotonic(), thread_cpu_s(rec.pid)
        pub.wait(timeout=30)
        rec.send_signal(2)
        out, _ = rec.communicate(timeout=60)
        report = json.loads([ln for ln in out.splitlines() if ln.startswith("kiro_recorder counts")][-1]
                            .split(" ", 2)[2])
        counts = report["counts"]
        recorded = sum(counts.values())
        size = Path(bag).stat().st_size
    return {"mode": "SingleThreadedExecutor" if executor else "kiro_recorder",
            "published": end["published"], "recorded": recorded, "dropped": end["published"] - recorded,
            "sequence_gaps": sum(report.get("gaps", {}).values()),
            "cpu_share_of_one_core": round((c1 - c0) / (t1 - t0), 3), "publish_wall_s": round(end["wall_s"], 2),
            "thread_cpu_share": {k: round((v - th0.get(k, 0.0)) / (t1 - t0), 3) for k, v in th1.items()
                                 if v - th0.get(k, 0.0) > 0},
            "bag_mb": round(size / 1e6, 2), "load_avg_1min": os.getloadavg()[0]}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=12.0)
    ap.add_argument("--topics", type=int, default=12)
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--executor", action="store_true", help="also measure a SingleThreadedExecutor recorder")
    ap.add_argument("--profile", metavar="OUT", help="run the recorder under cProfile (main-thread CPU time), stats to "
                    "OUT (the CPU figure then includes the profiler's overhead)")
    ap.add_argument("--writer", choices=["chunk", "mcap"], default="chunk",
                    help="the recorder's BagWriter backend (mcap: the mcap package's Writer, the old path)")
    ap.add_argument("--take-period", type=float, default=None, metavar="S",
                    help="the recorder's take_period_s (0: wake on every arrival, the old loop)")
    ap.add_argument("--pub-depth", type=int, default=1000,
                    help="publisher history depth (1000: the topic table's keep_last 1000, as the graph publishes)")
    ap.add_argument("--sim-time", action="store_true",
                    help="as kiro run records: the publisher sends /clock (k ms) before each step, "
                    "the recorder runs on use_sim_time")
    ap.add_argument("--runs", type=int, default=1, help="repeat, and print the median CPU share and drops")
    ap.add_argument("--_publish", dest="child_publish", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--_ste", dest="child_ste", metavar="BAG", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child_publish:
        publisher(a.topics, a.rate, a.seconds, a.pub_depth, a.sim_time)
        return 0
    if a.child_ste:
        executor_recorder(a.child_ste, a.topics)
        return 0
    for executor in ([False, True] if a.executor else [False]):
        results = []
        for _ in range(a.runs):
            r = run(a.seconds, a.topics, a.rate, executor, None if executor else a.profile, a.writer, a.take_period,
                    a.pub_depth, a.sim_time)
            r["writer"], r["take_period_s"], r["sim_time"] = a.writer, a.take_period, a.sim_time
            results.append(r)
            print(f"recorder ({r['mode']}, writer {a.writer}, take_period_s {a.take_period}, publisher depth "
                  f"{a.pub_depth}{', sim time' if a.sim_time else ''}): {a.topics} topics x {a.rate:.0f} Hz for "
                  f"{a.seconds:.0f} s: "
                  f"published {r['published']}, recorded {r['recorded']}, dropped {r['dropped']}, "
                  f"CPU {100 * r['cpu_share_of_one_core']:.1f} % of one core, bag {r['bag_mb']} MB "
                  f"(load avg {r['load_avg_1min']:.1f})", flush=True)
            print(json.dumps(r), flush=True)
        if a.runs > 1:
            cpu = statistics.median(r["cpu_share_of_one_core"] for r in results)
            print(f"median of {a.runs} runs: CPU {100 * cpu:.1f} % of one core, dropped "
                  f"{statistics.median(r['dropped'] for r in results):.0f} (per run: "
                  + ", ".join(f"{100 * r['cpu_share_of_one_core']:.1f} %/{r['dropped']}" for r in results) + ")")
    return 0


if __name__ == "__main__":
    sys.exit(main())
