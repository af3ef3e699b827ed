"""The QoS profiles of the graph's topics: one per kind of stream (nodes, kiro run, tools and tests use these)."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from kiro_hydraulic import topics as T
from kiro_hydraulic.bag import qos_yaml_from_text
from kiro_hydraulic.bag.replay import qos_from_yaml

DEPTH = 1000  # 1 s of 1 kHz samples: a reader (recorder, probe) may stall that long without a loss
RELIABLE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=DEPTH, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
NEWEST = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=32, reliability=ReliabilityPolicy.BEST_EFFORT,
                    durability=DurabilityPolicy.VOLATILE)
"""Realtime readers that act on the newest sample only (controller, the plant's valve input): no backlog.

32 deep, not 1: the queue is shared by every writer of the topic, and a foreign writer flooding it (6 kHz in
test_nodes_hostile.py) would push the trusted writer's newest sample out before the reader takes it. Each
period takes every queued sample; the writer check (nodes/writers.py) refuses the foreign ones and the newest
trusted one is kept.

Best effort, not reliable: a reliable reader delivers in order, so after a stall it holds every sample
behind a gap (up to the writer's depth, 1000 per topic) until the writer's repairs fill it, and acts on
samples up to seconds old meanwhile; Fast DDS grows its change and payload pools to that backlog and
never shrinks them (bench/bench_soak.py watches the nodes' memory).
A best-effort reader keeps only the newest sample and drops what it missed, which is what these
readers want (the staleness checks and the valve watchdog handle losses). It matches the reliable writers."""
ENCODER_CHAIN = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.BEST_EFFORT,
                           durability=DurabilityPolicy.VOLATILE)
"""The realtime controller's joint_states: like :data:`NEWEST` it acts on the newest sample, but it sees every one.

The encoder rate check (runtime/inputs.py) compares each sample with the last accepted one and allows the
motion the stamps between them could hold (``sensors.joint_rate_limit_rad_s`` x their gap). A 1-deep reader
that stalls for 30 ms sees a sample 30 ms after its last one, and then a +30 deg lie is within the allowance:
it was taken for motion and drove the valves to their limit. With 0.1 s of samples queued, a pass takes them
all in order, each 1 ms after the one before, and a stall shorter than that leaves no hole in the check."""
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
LATCHED_INPUT = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""A graph node's reader of a latched topic (valves_enabled): a late joiner gets the writer's newest value, and
100 deep so that a foreign flood on the topic cannot push out a change of the trusted writer before it is taken."""
EVERY = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.VOLATILE)
"""Every lockstep input: reliable and keep-all. A bounded history is shared by every writer of the topic: a
foreign writer flooding it (6 kHz in test_nodes_hostile.py) while the node is descheduled overflows it and pushes
out the trusted sample of the awaited period, and the period never completes (the plant's watchdog trips).
Keep-all never drops; a flooding writer is throttled by flow control instead."""

LATCHED_TOPICS = tuple(t.name for t in T.PUBLISHED if t.qos == T.LATCHED_QOS)
"""Transient local: the newest value reaches late joiners."""


def publisher_qos(topic: str) -> QoSProfile:
    """The QoS of a node's writer of ``topic``: the ``qos`` text of its row of the topic table (topics.py)."""
    return qos_from_yaml(qos_yaml_from_text(T.BY_NAME[topic].qos))
