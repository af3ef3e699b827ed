"""``kiro run``'s own node on the graph's domain: what the graph says about itself, and what kiro run says.

It reads /diagnostics for the plant's ``topics.GRAPH_STEPPING`` (every node is ready, period 0 is out:
fault injections count their times from it), each node's ``topics.GRAPH_JOINED`` (it takes its inputs),
each node's ``topics.GRAPH_DONE`` (its outputs of the last
period are out: the run can be stopped) and every ``topics.TIMING_FINAL`` status (the summary a process
sends when it stops: each node's ``<node>: timing``, the recorder's ``kiro_recorder: recording``, the
Foxglove bridge's ``kiro_foxglove: timing``), keeps the newest message and key-values of every status
(e.g. the bridge's port; the plant's 1 Hz timing, which kiro run's progress line shows), counts the ERROR
statuses, and publishes kiro run's own statuses (``kiro run: inject``). It is one more
reliable reader of /diagnostics, so a stopping node's last status is acknowledged before it goes.
"""

from __future__ import annotations

import json
import time

from kiro_hydraulic import topics as T
from kiro_hydraulic.bag import cdr, msgdefs

OBSERVER_NAME = "kiro_run"
"""kiro run's node: every node waits for its /diagnostics reader before the first step (``graph.status_readers``)."""
DIAG_DEPTH = 1000
"""/diagnostics history of the reader: low-rate statuses, never lost between two takes."""


class GraphObserver:
    """A ``kiro_run`` node (or ``name``: a test's watcher) in a context of its own on ROS domain ``domain``."""

    def __init__(self, domain: int, name: str = OBSERVER_NAME):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        self.rclpy = rclpy
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain)
        self.node = Node(name, context=self.ctx, start_parameter_services=False)
        qos = QoSProfile(depth=DIAG_DEPTH, reliability=ReliabilityPolicy.RELIABLE)
        diag = msgdefs.message_class(msgdefs.DIAGNOSTIC_ARRAY)
        self.pub = self.node.create_publisher(diag, T.DIAGNOSTICS, qos)
        self.sub = self.node.create_subscription(diag, T.DIAGNOSTICS, self._on_diagnostics, qos)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.stepping_at: float | None = None  # perf_counter() when the plant said it steps
        self.joined: set[str] = set()  # the nodes that have joined: they take every input from now on
        self.done: set[str] = set()  # the nodes that have published their outputs of the last period
        self.timing: dict[str, dict] = {}  # node name -> its final timing summary
        self.final: dict[str, dict] = {}  # status name ("kiro_recorder: recording") -> its final summary
        self.statuses: dict[str, tuple[str, dict[str, str]]] = {}  # status name -> newest (message, key-values)
        self.waiting: dict[str, str] = {}  # node name -> its latest "waiting for ..." (before it is ready)
        self.received = 0  # /diagnostics messages taken
        self.errors = 0  # ERROR statuses taken (a tripped valve watchdog, a sensor fault, ...): kiro run's progress

    def _on_diagnostics(self, msg) -> None:
        self.received += 1
        for st in msg.status:
            node, _, what = st.name.partition(": ")
            level = st.level[0] if isinstance(st.level, bytes) else int(st.level)
            self.errors += level == 2
            # the plant steps: its "stepping", or (for a reader matched too late for that) its first timing status
            stepping = (what, st.message) == ("graph", T.GRAPH_STEPPING)
            plant_steps = node == "kiro_plant" and (what == "timing" or stepping)
            if plant_steps and self.stepping_at is None:
                self.stepping_at = time.perf_counter()
            if (what, st.message) == ("graph", T.GRAPH_JOINED):
                self.joined.add(node)
            if (what, st.message) == ("graph", T.GRAPH_DONE):
                self.done.add(node)
            if what == "graph" and st.message.startswith("waiting for "):
                self.waiting[node] = st.message
            values = {v.key: v.value for v in st.values}
            self.statuses[st.name] = (st.message, values)
            if st.message == T.TIMING_FINAL and "summary" in values:
                try:
                    summary = json.loads(values["summary"])
                except ValueError:  # not one of ours
                    continue
                self.final[st.name] = summary
                if what == "timing":
                    self.timing[node] = summary

    def spin(self, timeout_s: float) -> None:
        """Take everything that has arrived, waiting at most ``timeout_s`` for the first message."""
        before = self.received
        self.executor.spin_once(timeout_sec=timeout_s)
        while self.received > before:
            before = self.received
            self.executor.spin_once(timeout_sec=0)

    def wait_done(self, nodes, timeout_s: float) -> bool:
        """Wait until each of ``nodes`` has said ``topics.GRAPH_DONE`` (False after ``timeout_s``)."""
        return self.wait(lambda: set(nodes) <= self.done, timeout_s)

    def wait(self, condition, timeout_s: float) -> bool:
        """Take /diagnostics until ``condition()`` holds (False after ``timeout_s``)."""
        deadline = time.monotonic() + timeout_s
        while not condition():
            if time.monotonic() >= deadline:
                return False
            self.spin(0.02)
        return True

    def publish(self, t_s: float, message: str) -> None:
        """A WARN ``kiro run: inject`` status, stamped ``t_s`` [s]."""
        self.pub.publish(cdr.encode_diagnostic_array(int(t_s * 1e9), [
            (1, "kiro run: inject", message, "kiro", [("t_s", f"{t_s:.3f}")])]))

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.ctx)
