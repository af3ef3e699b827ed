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
LATEST = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.BEST_EFFORT,
                    durability=DurabilityPolicy.VOLATILE)
"""Realtime readers that act on the newest sample only (controller, the plant's valve input): no backlog.

Best effort, not reliable: a reliable reader delivers in order, so after a stall it holds every sample
behind a gap (up to the writer's depth, 1000 per topic) until the writer's repairs fill it, and acts on
samples up to seconds old meanwhile; Fast DDS grows its change and payload pools to that backlog and
never shrinks them (bench/bench_soak.py watches the nodes' memory).
A best-effort reader keeps only the newest sample and drops what it missed, which is what these
readers want (the staleness checks and the valve watchdog handle losses). It matches the reliable writers."""
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)

LATCHED_TOPICS = tuple(t.name for t in T.PUBLISHED if t.qos == T.LATCHED_QOS)
"""Transient local: the newest value reaches late joiners."""


def publisher_qos(topic: str) -> QoSProfile:
    """The QoS of a node's writer of ``topic``: the ``qos`` text of its row of the topic table (topics.py)."""
    return qos_from_yaml(qos_yaml_from_text(T.BY_NAME[topic].qos))
