"""An external observer of a running graph (tests, benchmarks): raw subscriptions to every topic.

    with Probe(domain_id) as probe:      # its own rclpy context on that ROS domain, a thread spinning it
        ...run the graph...
    probe.messages[topic] -> [(bytes, received_monotonic_s), ...]

It counts as one of ``graph.extra_subscribers``. Messages are kept as bytes; decode them with
:mod:`kiro_hydraulic.nodes.wire` or ``rclpy.serialization.deserialize_message``.
"""

from __future__ import annotations

import threading
import time

import rclpy
from rclpy.node import Node

from kiro_hydraulic import topics as T
from kiro_hydraulic.bag import msgdefs
from kiro_hydraulic.nodes.common import CLOCK_QOS, LATCHED, LATCHED_TOPICS, RELIABLE, WaitLoop


def topic_schemas() -> dict[str, str]:
    """Every documented topic and its type, robot_description included."""
    schemas = {t.name: t.schema for t in T.TOPICS}
    schemas[T.ROBOT_DESCRIPTION] = msgdefs.STRING
    return schemas


class Probe:
    """Subscribes (raw) to ``topics`` (default: all documented) on ROS domain ``domain_id``."""

    def __init__(self, domain_id: int, topics: dict[str, str] | None = None, depth: int | None = None):
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = Node("kiro_probe", context=self.ctx, start_parameter_services=False)
        self.loop = WaitLoop(self.node)
        self.messages: dict[str, list] = {}
        self.types: dict[str, list[str]] = {}
        for topic, schema in (topics or topic_schemas()).items():
            qos = CLOCK_QOS if topic == T.CLOCK else LATCHED if topic in LATCHED_TOPICS else RELIABLE
            if depth and topic != T.CLOCK:
                qos = type(qos)(history=qos.history, depth=depth, reliability=qos.reliability,
                                durability=qos.durability)
            self.messages[topic] = []
            self.loop.subscribe(topic, schema, self._keep(topic), qos)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)

    def _keep(self, topic):
        box = self.messages[topic]

        def handler(buf, _info):
            box.append((buf, time.monotonic()))
        return handler

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.loop.spin_once(0.05)

    def graph_types(self) -> dict[str, list[str]]:
        """Topic name -> types, as the ROS graph reports them (discovery)."""
        return {name: types for name, types in self.node.get_topic_names_and_types()}

    def __enter__(self) -> Probe:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        self.loop.close()
        self.node.destroy_node()
        rclpy.shutdown(context=self.ctx)
