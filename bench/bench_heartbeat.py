"""How long a reliable writer waits for its reader's acknowledgement, with Fast DDS's default writer
timing and with the package's profiles (``launcher.domain.FASTDDS_PROFILES``: a 50 ms heartbeat).

    python bench/bench_heartbeat.py [--messages 8] [--arms default,shm,udp]

Why: a graph node waits for acknowledgements when it joins (``wait_for_extra_readers``) and before it
exits (``wait_for_readers``), and a reliable reader asks for a lost sample again only when a heartbeat
reaches it. Fast DDS sends one every 3 s by default (docs/decisions/0018).

Per arm, on a ROS domain of its own: a subscriber process and a publisher process (a RELIABLE topic,
depth 10). Once matched, the publisher sends ``--messages`` single messages 0.3 s apart and times
``wait_for_all_acked`` after each. Arms: ``default`` (the LOCALHOST range, no profile: what a plain
``ros2 run`` gets), ``shm`` and ``udp`` (``transport_env`` of each, as kiro run starts its nodes).
Prints each arm's waits [s] and their median. About 5 s per arm.

The cost, with ``--idle-topics N``: then each arm also runs ``N`` reliable topics between the two
processes (a writer in one, a matched reader in the other) for ``--idle-s`` s, publishing 200-byte
strings at ``--rate`` Hz on each (0: nothing), and prints the CPU both processes used meanwhile. A
writer sends periodic heartbeats only while a sample is unacknowledged, so a stream (``--rate``)
pays them and an idle writer does not; compare the arms of one run.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from kiro_hydraulic.launcher.domain import claim_domain, transport_env  # noqa: E402

TOPIC = "/bench_heartbeat"


def role(which: str, messages: int, idle_topics: int = 0, idle_s: float = 0.0, rate_hz: float = 0.0) -> int:
    import rclpy
    import rclpy.executors
    from rclpy.duration import Duration
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                     durability=DurabilityPolicy.VOLATILE)
    rclpy.init()
    node = rclpy.create_node(f"bench_heartbeat_{which}")
    if which == "sub":
        node.create_subscription(String, TOPIC, lambda _m: None, qos)
        for i in range(idle_topics):
            node.create_subscription(String, f"{TOPIC}_idle{i}", lambda _m: None, qos)
        try:
            rclpy.spin(node)
        except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
            pass
        return 0
    pub = node.create_publisher(String, TOPIC, qos)
    deadline = time.monotonic() + 30
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(0.5)  # the reader's side of the match
    waits = []
    for i in range(messages):
        pub.publish(String(data=str(i)))
        t = time.monotonic()
        acked = pub.wait_for_all_acked(Duration(seconds=10))
        waits.append(time.monotonic() - t if acked else float("inf"))
        time.sleep(0.3)
    print("WAITS " + " ".join(f"{w:.3f}" for w in waits), flush=True)
    if idle_topics:
        idle = [node.create_publisher(String, f"{TOPIC}_idle{i}", qos) for i in range(idle_topics)]
        deadline = time.monotonic() + 30
        while any(p.get_subscription_count() == 0 for p in idle) and time.monotonic() < deadline:
            time.sleep(0.05)
        for p in idle:  # one sample each: a writer with nothing sent has nothing to announce
            p.publish(String(data="x"))
        time.sleep(1.0)
        print("IDLE_START", flush=True)
        msg, end = String(data="x" * 200), time.monotonic() + idle_s
        next_t = time.monotonic()
        while rate_hz > 0 and next_t < end:
            for p in idle:
                p.publish(msg)
            next_t += 1.0 / rate_hz
            time.sleep(max(0.0, next_t - time.monotonic()))
        time.sleep(max(0.0, end - time.monotonic()))
        print("IDLE_END", flush=True)
    return 0


def _cpu_s(pid: int) -> float:
    """User + system CPU [s] process ``pid`` has used, all its threads."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def arm(name: str, messages: int, idle_topics: int, idle_s: float,
        rate_hz: float) -> tuple[list[float], float | None]:
    """(the waits [s], CPU [s] both processes used while idle, or None without ``idle_topics``)."""
    with claim_domain() as domain:
        env = {k: v for k, v in os.environ.items() if k not in ("FASTRTPS_DEFAULT_PROFILES_FILE", "ROS_LOCALHOST_ONLY")}
        env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        if name != "default":
            env.update(transport_env(name, env))
        me = [sys.executable, str(Path(__file__).resolve()), "--idle-topics", str(idle_topics), "--idle-s",
              str(idle_s), "--rate", str(rate_hz), "--role"]
        sub = subprocess.Popen([*me, "sub"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        pub = subprocess.Popen([*me, "pub", "--messages", str(messages)], env=env, stdout=subprocess.PIPE,
                               stderr=subprocess.DEVNULL, text=True)
        waits, cpu, start = None, None, None
        try:
            for line in pub.stdout:
                if line.startswith("WAITS"):
                    waits = [float(w) for w in line.split()[1:]]
                elif line.startswith("IDLE_START"):
                    start = _cpu_s(pub.pid) + _cpu_s(sub.pid)
                elif line.startswith("IDLE_END") and start is not None:
                    cpu = _cpu_s(pub.pid) + _cpu_s(sub.pid) - start
            pub.wait(timeout=60)
        finally:
            sub.terminate()
            sub.wait(timeout=10)
    if waits is None:
        raise SystemExit(f"{name}: the publisher printed no waits")
    return waits, cpu


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--messages", type=int, default=8)
    p.add_argument("--arms", default="default,shm,udp")
    p.add_argument("--idle-topics", type=int, default=0)
    p.add_argument("--idle-s", type=float, default=10.0)
    p.add_argument("--rate", type=float, default=0.0, help="publish on every --idle-topics topic at this rate [Hz]")
    p.add_argument("--role", choices=("pub", "sub"), help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.role:
        return role(args.role, args.messages, args.idle_topics, args.idle_s, args.rate)
    for name in args.arms.split(","):
        waits, cpu = arm(name, args.messages, args.idle_topics, args.idle_s, args.rate)
        cost = (f"; {args.idle_topics} reliable topics at {args.rate:g} Hz: {cpu:.3f} CPU s in {args.idle_s:g} s "
                f"({100 * cpu / args.idle_s:.2f} % of a core)" if cpu is not None else "")
        print(f"{name:8s} acknowledged after [s]: {' '.join(f'{w:.3f}' for w in waits)}; "
              f"median {statistics.median(waits):.3f}{cost}", flush=True)
    print(f"load average at end: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
