"""An external observer of a running graph (tests, benchmarks): raw subscriptions to every topic.

    with Probe(domain_id) as probe:      # its own rclpy context on that ROS domain, a thread spinning it
        ...run the graph...
        probe.settle()                   # everything delivered so far is in probe.messages
    probe.messages[topic] -> [(bytes, received_monotonic_s), ...]   # or source_times=True: (bytes, stamp_ns)

Not part of the installed package: tests and bench/ put tools/ on ``sys.path``.

It counts as one of ``graph.extra_subscribers``. Messages are kept as bytes; decode them with
:mod:`kiro_hydraulic.bag.wire` or ``rclpy.serialization.deserialize_message``.
"""

from __future__ import annotations

import threading
import time

import rclpy
from rclpy.node import Node

from kiro_hydraulic import topics as T
from kiro_hydraulic.nodes.qos import CLOCK_QOS, LATCHED, LATCHED_TOPICS, RELIABLE
from kiro_hydraulic.nodes.waitloop import WaitLoop


class Probe:
    """Subscribes (raw) to ``topics`` (default: all documented) on ROS domain ``domain_id``."""

    def __init__(self, domain_id: int, topics: dict[str, str] | None = None, depth: int | None = None,
                 source_times: bool = False):
        """``source_times``: keep each message's DDS source timestamp [ns] instead of its reception time."""
        self.source_times = source_times
        self.taken = 0  # messages handed to :attr:`messages`, all topics
        self._passes = 0  # spin passes finished
        self._idle_pass = -1  # the last pass that took nothing
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = Node("kiro_probe", context=self.ctx, start_parameter_services=False)
        self.loop = WaitLoop(self.node)
        self.messages: dict[str, list] = {}
        self.types: dict[str, list[str]] = {}
        for topic, schema in (topics or T.topic_schemas()).items():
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

        def handler(buf, info):
            box.append((buf, info["source_timestamp"] if self.source_times else time.monotonic()))
            self.taken += 1
        return handler

    def _spin(self) -> None:
        while not self._stop.is_set():
            before = self.taken
            self.loop.spin_once(0.05)
            if self.taken == before:
                self._idle_pass = self._passes
            self._passes += 1

    def settle(self, timeout_s: float = 10.0) -> bool:
        """Wait until a spin pass that began after this call found nothing to take (False after ``timeout_s``).

        Once the writers have had their messages acknowledged (a node does so before it exits), they are
        in this probe's queues; an idle pass then means every one of them is in :attr:`messages`."""
        first = self._passes + 1  # the pass under way may have begun before the call
        deadline = time.monotonic() + timeout_s
        while self._idle_pass < first:
            if time.monotonic() > deadline or not self._thread.is_alive():
                return False
            time.sleep(0.01)
        return True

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
