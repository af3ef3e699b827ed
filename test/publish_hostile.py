"""Test publisher process: well-formed lies and fuzzed payloads into a running graph (decision 0011).

    python test/publish_hostile.py PLAN_JSON

PLAN_JSON: {"stamps_at": T, "rogue_at": T, "rogue_s": D, "forge_at": T, "forge_s": D, "forge_node": NAME, "fuzz_at":
T or null, "fuzz_until": T, "fuzz_per_topic": N, "seed": S, "rt_priority": P, "realtime": B}; times are sim time [s]
read from /clock (realtime: extrapolated by the wall clock since the newest /clock); a phase whose time is missing
or null is left out. Two nodes: ``publish_hostile`` writes the stamp lies and the fuzz (a test trusts it with
graph.trusted_writers, so that they reach the decoders), and a second node (``forge_node``, default
``rogue_writer``; ``kiro_plant`` makes it a second plant) writes the rogue and the forged sensor, which no graph
node may take (nodes/writers.py). Waits (≤ 60 s) until every topic it writes has its graph readers matched (on its
side; at the end it waits for the readers' acknowledgements, so every sample reaches a reader that matched it later,
by repair), then, each phase once sim time reaches it (P > 0: the process was started at SCHED_FIFO priority P, a
realtime graph's; here every thread gets it, with the graph's runaway guard, kiro_hydraulic/rt.py, at 1 s):

* stamps: on joint_states and wrench, a copy of a valid message stamped +10 000 s ahead of sim time,
  one stamped −10 000 s from it (a negative stamp) and one 0.5 s behind it (3 per topic);
* rogue: valve_command at ±100 V (alternating), ≈ 6 kHz (bursts of 6 per ms of wall time), stamped
  with the newest sim time, for D s of sim time;
* forge: a wrench of +1e9 N in x, stamped with the newest sim time, ≈ 6 kHz, for D s of sim time;
* fuzz: N mutated payloads per topic (valves_enabled: no extended ones, Fast DDS will not send more
  than the 8 bytes of that bounded type) on every topic the nodes subscribe to except /clock (see
  ``mutations``), 10 per topic every 20 ms (500/s: a reader's 1000-deep queue holds 2 s of them, so
  a descheduled node loses none); stops at ``fuzz_until``.

No payload is empty: Fast DDS never delivers an empty serialized payload, and a reliable reader then
withholds every later sample of that writer (measured: 5 valid, one empty, 10 valid -> 5 arrive,
never acknowledged), so one empty payload would silently end the fuzz of its topic. Payloads of
1-3 bytes arrive, padded to 4 (every received payload is a multiple of 4 bytes long).

Every payload is bad by construction: undecodable (truncated, extended, random bytes), or decodable
with a stamp behind the graph's newest once the run is past 1.07 s (stamped 1 ns; bit flips after the
seconds field give at most 1 ns + 2^30 ns, or an invalid nanosecond field), or absurd values, or absurd
where there is no stamp (pressures 1e12 Pa, a Bool byte of 2..255). Prints one JSON line: what was sent
per topic and phase, the rogue's measured rate, whether all was acknowledged, and the sim time it was
ready at.
"""

import json
import os
import sys
import threading
import time

import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from ros_procs import acknowledged
from rosgraph_msgs.msg import Clock

from kiro_hydraulic import rt
from kiro_hydraulic.bag import cdr
from kiro_hydraulic.bag.msgdefs import message_class
from kiro_hydraulic.model.arm import JOINT_NAMES

NS = 1_000_000_000
TYPES = {"joint_states": "sensor_msgs/msg/JointState", "wrench": "geometry_msgs/msg/WrenchStamped",
         "joint_states_estimated": "sensor_msgs/msg/JointState", "joint_reference": "sensor_msgs/msg/JointState",
         "chamber_pressures": "std_msgs/msg/Float64MultiArray", "valve_command": "sensor_msgs/msg/JointState",
         "valves_enabled": "std_msgs/msg/Bool"}
READERS = {"joint_states": 3, "wrench": 2, "joint_states_estimated": 1, "joint_reference": 2,
           "chamber_pressures": 1, "valve_command": 1, "valves_enabled": 2}  # graph readers (+ recorder)
Q = np.radians([0.0, -55.6, 111.3, -55.7, 90.0, -90.0])


def valid(topic: str, ns: int, rng) -> bytes:
    """A well-formed message of ``topic`` stamped ``ns`` with plausible values."""
    if topic == "wrench":
        return cdr.encode_wrench_stamped(ns, "base_link", [100.0, 0.0, 0.0], np.zeros(3))
    if topic == "chamber_pressures":
        return cdr.encode_float64_multi_array(np.full(12, 5e6))
    if topic == "valves_enabled":
        return cdr.encode_bool(True)
    if topic == "joint_states":
        return cdr.encode_joint_state(ns, "", JOINT_NAMES, Q, (), np.zeros(6))
    if topic == "valve_command":
        return cdr.encode_joint_state(ns, "", JOINT_NAMES, (), (), rng.uniform(-10, 10, 6))
    return cdr.encode_joint_state(ns, "", JOINT_NAMES, Q, np.zeros(6), np.zeros(6))


def absurd(topic: str, ns: int, rng) -> bytes:
    if topic == "chamber_pressures":
        return cdr.encode_float64_multi_array(np.full(12, rng.choice([1e12, -1e7])))
    if topic == "valves_enabled":
        return b"\x00\x01\x00\x00" + bytes([int(rng.integers(2, 256))]) + b"\x00\x00\x00"
    if topic == "wrench":
        return cdr.encode_wrench_stamped(ns, "base_link", [1e300, -1e9, 5e5], [1e6, 0, 0])
    big = np.full(6, rng.choice([1e300, -1e9, 1e6]))
    return cdr.encode_joint_state(ns, "", JOINT_NAMES, big, big, big)


def mutations(topic: str, rng, n: int):
    """``n`` bad payloads of ``topic``: (kind, bytes)."""
    kinds = ["truncated", "extended", "random", "absurd"] + (["bitflip"] if topic not in (
        "chamber_pressures", "valves_enabled") else [])
    if topic == "valves_enabled":  # a bounded type: Fast DDS refuses to send more than its 8 bytes (measured)
        kinds.remove("extended")
    stale = 1  # [ns] a stamp behind anything the graph has sent after its first period
    for i in range(n):
        kind = kinds[i % len(kinds)]
        base = valid(topic, stale, rng)
        if kind == "truncated":  # never empty (see the module docstring)
            buf = base[:int(rng.integers(1, max(2, len(base) - 16)))]
        elif kind == "extended":
            buf = base + rng.bytes(int(rng.integers(9, 64)))
        elif kind == "random":
            buf = rng.bytes(int(rng.integers(1, 9 if topic == "valves_enabled" else 300)))
        elif kind == "absurd":
            buf = absurd(topic, stale, rng)
        else:  # bit flips anywhere after the stamp's seconds (the nanoseconds, names, values)
            b = bytearray(base)
            for _ in range(int(rng.integers(1, 4))):
                j = int(rng.integers(8, len(b)))
                b[j] ^= 1 << int(rng.integers(0, 8))
            buf = bytes(b)
        yield kind, buf


def main():
    plan = json.loads(sys.argv[1])
    rng = np.random.default_rng(plan.get("seed", 0))
    rt.block_guard_signal()  # before rclpy's threads: rt.apply's guard thread takes SIGXCPU
    rclpy.init(args=[])
    node = rclpy.create_node("publish_hostile")
    now = {"ns": 0, "wall": time.perf_counter()}
    node.create_subscription(Clock, "/clock", lambda m: now.update(ns=m.clock.sec * NS + m.clock.nanosec,
                                                                   wall=time.perf_counter()),
                             QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                                        reliability=ReliabilityPolicy.BEST_EFFORT))
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)  # what the valves_enabled readers ask for
    pubs = {t: node.create_publisher(message_class(s), t, latched if t == "valves_enabled" else 1000)
            for t, s in TYPES.items()}
    other = rclpy.create_node(plan.get("forge_node") or "rogue_writer", context=node.context)
    rogue = other.create_publisher(message_class(TYPES["valve_command"]), "valve_command", 1000)
    forged = other.create_publisher(message_class(TYPES["wrench"]), "wrench", 1000)
    if plan.get("rt_priority"):
        got = rt.apply({"policy": "fifo", "priority": int(plan["rt_priority"]), "guard_ms": 1000.0})
        assert not got.refused, got.refused
    extra = int(plan.get("extra_readers", 1))
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and any(p.get_subscription_count() < READERS[t] + extra
                                              for t, p in [*pubs.items(), ("valve_command", rogue),
                                                           ("wrench", forged)]):
        time.sleep(0.05)
    ready_s = now["ns"] / NS  # sim time when every reader had matched (the phases need it before stamps_at)
    sent: dict[str, dict[str, int]] = {}

    def send(topic, kind, buf):
        pubs[topic].publish(buf)
        sent.setdefault(topic, {}).setdefault(kind, 0)
        sent[topic][kind] += 1

    def sim_ns() -> int:
        """The graph's sim time [ns]: the newest /clock, and in realtime (where sim time follows the wall clock)
        the wall time since it arrived. The spin thread that takes /clock starves while this thread floods a
        topic at 6 kHz (the GIL): on an overloaded machine the newest /clock was then 0.2 s old, and a phase
        that followed it alone started late and ended early."""
        if not plan.get("realtime"):
            return now["ns"]
        return now["ns"] + int((time.perf_counter() - now["wall"]) * NS) if now["ns"] else 0

    def wait_until(t_s):
        while sim_ns() < t_s * NS:
            time.sleep(0.001)

    if plan.get("stamps_at") is not None:
        wait_until(plan["stamps_at"])
        t = now["ns"]
        for topic in ("joint_states", "wrench"):
            send(topic, "ahead", valid(topic, t + 10_000 * NS, rng))
            neg = bytearray(valid(topic, 0, rng))
            neg[4:8] = int(t // NS - 10_000).to_bytes(4, "little", signed=True)
            send(topic, "negative", bytes(neg))
            send(topic, "behind", valid(topic, t - NS // 2, rng))
    report = {}
    for phase, pub in (("rogue", rogue), ("forge", forged)):
        if plan.get(f"{phase}_at") is None:
            continue
        wait_until(plan[f"{phase}_at"])
        report[f"{phase}_from_s"] = sim_ns() / NS
        end = (plan[f"{phase}_at"] + plan[f"{phase}_s"]) * NS
        n, w0, volt = 0, time.perf_counter(), 100.0
        while sim_ns() < end:
            while n < 6000 * (time.perf_counter() - w0):  # 6 kHz on average (bursts after a late wake-up)
                volt = -volt
                if phase == "rogue":
                    pub.publish(cdr.encode_joint_state(now["ns"], "", JOINT_NAMES, (), (), np.full(6, volt)))
                else:
                    pub.publish(cdr.encode_wrench_stamped(now["ns"], "base_link", [1e9, 0.0, 0.0], np.zeros(3)))
                n += 1
            time.sleep(0.0005)
        report[f"{phase}_hz"] = round(n / max(time.perf_counter() - w0, 1e-9))
        sent["valve_command" if phase == "rogue" else "wrench"] = {
            **sent.get("valve_command" if phase == "rogue" else "wrench", {}), phase: n}
    if plan.get("fuzz_at") is not None:
        wait_until(plan["fuzz_at"])
        streams = {tp: mutations(tp, rng, plan["fuzz_per_topic"]) for tp in TYPES}
        done = False
        while not done and now["ns"] < plan["fuzz_until"] * NS:
            done = True
            tick = time.perf_counter()
            for topic, gen in streams.items():
                for _ in range(10):
                    item = next(gen, None)
                    if item is None:
                        break
                    done = False
                    send(topic, "fuzz " + item[0], item[1])
            time.sleep(max(0.0, 0.02 - (time.perf_counter() - tick)))
    # every reader has every sample (one that matched us only on our side gets them repaired at its match);
    # waited for only now: the phases are timed in sim time, and a slow acknowledgement must not eat one
    acked = acknowledged(list(pubs.values()) + [rogue, forged])
    print(json.dumps({"sent": sent, "acked": acked, "ready_s": ready_s, **report}), flush=True)
    # leave the domain cleanly before the process ends: a participant that vanishes with its DDS threads running
    # can leave a shared-memory port locked, and a graph writer that pushes to it then blocks for ever inside
    # Fast DDS 2.14 (seen: the lockstep plant stuck in publish of /clock, SharedMemManager::Port::regenerate_port)
    executor.shutdown(timeout_sec=2.0)
    spinner.join(timeout=2.0)
    other.destroy_node()
    node.destroy_node()
    rclpy.shutdown()
    os._exit(0)  # DDS is down; skip the interpreter's teardown of what rclpy left


if __name__ == "__main__":
    main()
