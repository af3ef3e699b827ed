"""The adapter the four graph nodes share between rclpy and their law: schema parameters, raw publishers, a wait
loop, timing, shutdown.

A :class:`NodeAdapter` is not an rclpy ``Node``: it owns one (``self.node``) and puts the law on it. It declares the
whole parameter schema (nodes/params.py), creates its publishers with the QoS of nodes/qos.py, takes its inputs
through a :class:`~kiro_hydraulic.nodes.waitloop.WaitLoop`, joins the graph by the protocol of nodes/join.py and
keeps its loop's timing (nodes/stats.py). At 1 Hz (wall) it reports its timing on /diagnostics; when it stops, its
final timing goes to /diagnostics as the status ``<node>: timing`` with message ``topics.TIMING_FINAL`` and the
whole summary as JSON under the key ``summary`` (what ``kiro run`` collects), and once more as a ``KIRO_TIMING``
line in its log for a reader.
"""

from __future__ import annotations

import json
import time

import rclpy
from rclpy.duration import Duration
from rclpy.node import Node

from kiro_hydraulic import rt
from kiro_hydraulic import topics as T
from kiro_hydraulic.bag import msgdefs
from kiro_hydraulic.config import parse_faults, trusted_writers
from kiro_hydraulic.graph import READERS_WAIT_S
from kiro_hydraulic.nodes.faults import wrap_publishers
from kiro_hydraulic.nodes.join import WAIT_REPORT_S, Joining
from kiro_hydraulic.nodes.log import NodeLog
from kiro_hydraulic.nodes.params import declare_config
from kiro_hydraulic.nodes.qos import EVERY, LATCHED_INPUT, LATCHED_TOPICS, RELIABLE, publisher_qos
from kiro_hydraulic.nodes.stats import TimingStats
from kiro_hydraulic.nodes.waitloop import LoopGroup, WaitLoop
from kiro_hydraulic.nodes.writers import LOCKSTEP_HOLD_S, WriterTrust, discovered_writers
from kiro_hydraulic.runtime.inputs import InputGuard

STAMPED = (msgdefs.JOINT_STATE, msgdefs.WRENCH_STAMPED, msgdefs.POSE_STAMPED)  # header stamp first
TIMING_LINE = "KIRO_TIMING "


class NodeAdapter(Joining):
    """An rclpy node with the schema parameters, raw publishers, a :class:`WaitLoop` and timing stats."""

    name = "kiro_node"
    publishes: tuple[str, ...] = ()
    drives = False  # True: spin() is the graph's stepping loop (the plant), which other nodes of its process ride on

    def __init__(self, args: list[str] | None, group: LoopGroup | None = None):
        self.node = Node(self.name, cli_args=args, automatically_declare_parameters_from_overrides=False,
                         parameter_overrides=[])
        self.cfg = declare_config(self.node)
        self.mode = self.cfg["graph.mode"]
        if "use_sim_time" not in self.node._parameter_overrides:  # lockstep on /clock; realtime: see the schema
            sim_time = self.mode == "lockstep" or bool(self.cfg["graph.realtime_clock_readers"])
            self.node.set_parameters([rclpy.parameter.Parameter("use_sim_time", value=sim_time)])
        self.dt = float(self.cfg["plant.dt_s"])
        self.dt_ns = int(round(self.dt * 1e9))
        self.aux_every = T.aux_every(self.mode, float(self.cfg["graph.realtime_aux_rate_hz"]), self.dt)
        self.n_steps = int(round(float(self.cfg["scenario.duration_s"]) / self.dt)) + 1
        self.log = NodeLog(self.node)  # the node's logger without rclpy's per-line caller search
        self.loop = WaitLoop(self.node, self, group)
        self.rt = rt.Granted()  # what this process was granted (run_main / kiro_container apply it)
        self._rt_said = (False, False)  # (granted status sent, demotion sent)
        self.pub: dict = {}
        schemas = {t.name: t.schema for t in T.PUBLISHED}
        for topic in self.publishes:  # each with the QoS of its row of the topic table
            self.pub[topic] = self.node.create_publisher(msgdefs.message_class(schemas[topic]), topic,
                                                         publisher_qos(topic))
        self.diag_pub = self.node.create_publisher(msgdefs.message_class(msgdefs.DIAGNOSTIC_ARRAY), T.DIAGNOSTICS,
                                                   publisher_qos(T.DIAGNOSTICS))
        self.stats = TimingStats(self.dt)
        self.guard = InputGuard(self, float(self.cfg["graph.fault_report_period_s"]), self.cfg)
        self.loop.writers = WriterTrust(self.name, self.node.get_namespace(),
                                        lambda topic: discovered_writers(self.node, topic),
                                        trusted_writers(self.cfg["graph.trusted_writers"]), self.guard.note,
                                        self.report_status, LOCKSTEP_HOLD_S if self.mode == "lockstep" else 0.0)
        self.t_ns = 0  # newest sim time this node has seen [ns]
        # graph.inject: the faults on this node's topics (nodes/faults.py); the publishers are wrapped
        self.faulty = wrap_publishers(self, parse_faults(self.cfg["graph.inject"]), schemas, STAMPED,
                                      int(self.cfg["sensors.seed"]))
        self.started = False
        self.done = False  # the outputs of the last period are out (topics.GRAPH_DONE said)
        self.running = True
        self._next_diag = time.monotonic() + 1.0
        self._next_wait_report = time.monotonic() + WAIT_REPORT_S

    def listen(self, topic: str, handler, qos=RELIABLE):
        """A raw subscription of ``topic`` (its message type from the topic table) for ``handler(bytes, info)``,
        with ``qos`` in realtime; in lockstep :data:`~kiro_hydraulic.nodes.qos.EVERY`, and a latched topic always
        :data:`~kiro_hydraulic.nodes.qos.LATCHED_INPUT` (both: a foreign flood cannot push a trusted sample out).
        which reads the bytes with ``self.guard.check(topic, buf)`` (the row's decoder). The table must list this
        node among the topic's ``readers`` (the handshake counts on it) and give the topic a decoder. The handler
        gets only the samples of the writers nodes/writers.py trusts (the row's publisher); ``info`` has the
        writer's ``publisher_gid``."""
        if self.name not in T.readers(topic):
            raise ValueError(f"{self.name} reads {topic}, but topics.py does not list it among its readers")
        if topic not in T.DECODE:
            raise ValueError(f"{self.name} reads {topic}, but its row in topics.py has no decoder")
        if topic in LATCHED_TOPICS:
            qos = LATCHED_INPUT
        elif self.mode == "lockstep":
            qos = EVERY
        return self.loop.subscribe(topic, T.BY_NAME[topic].schema, handler, qos, trust=topic)

    def report_status(self, level: int, name: str, message: str, values: list) -> None:
        """One status on /diagnostics, and the same line in the log (ERROR, WARN or INFO by ``level``)."""
        log = self.log
        (log.error if level >= 2 else log.warning if level == 1 else log.info)(message)
        self.publish_diag([(level, name, message, "kiro", values)])

    def send(self, topic: str, stamp_ns: int, *values) -> None:
        """Publish ``values`` on ``topic`` with its encoder (``topics.ENCODE``, which the engine's bags use too);
        a topic of ``topics.AUX_TOPICS`` only every ``aux_every`` periods (realtime: graph.realtime_aux_rate_hz)."""
        if self.aux_every > 1 and topic in T.AUX_TOPICS and (stamp_ns // self.dt_ns) % self.aux_every:
            return
        self.pub[topic].publish(T.ENCODE[topic](stamp_ns, *values))

    def clock_ns(self) -> int:
        """This node's clock [ns] (sim time: the newest /clock) that input stamps are checked against: what
        ``Clock.now().nanoseconds`` gives, without building the ``Time`` (every input sample asks)."""
        handle = self.node.get_clock().handle
        with handle:
            return handle.get_now().nanoseconds

    def publish_diag(self, statuses) -> None:
        self.diag_pub.publish(T.ENCODE[T.DIAGNOSTICS](self.t_ns, statuses))

    def timing_status(self, final: dict | None = None):
        """The ``<node>: timing`` status: the loop's figures; ``final`` (the whole summary at the end of the
        run) makes it the ``topics.TIMING_FINAL`` status, with that summary as JSON under ``summary``."""
        s = self.stats.summary()
        level = 1 if self.mode == "realtime" and s["missed_deadlines"] else 0
        values = [(k, str(v)) for k, v in s.items()] + ([("summary", json.dumps(final))] if final else [])
        return (level, f"{self.name}: timing", T.TIMING_FINAL if final else f"{self.mode} loop", "kiro", values)

    def housekeeping(self) -> None:
        """1 Hz (wall): before the start, the ready status; afterwards, the timing status (and once, the
        real-time settings granted; at once, a demotion by the guard). Once, after the pass that published
        the last period's outputs (``t_ns``, the period this node publishes): ``topics.GRAPH_DONE``."""
        self.guard.report()
        if self.started and self._rt_said != (True, self.rt.demoted):
            self._rt_said = (True, self.rt.demoted)
            self.publish_diag([rt.status(self.name, self.rt)])
        now = time.monotonic()
        if not self.started:
            self.announce_ready(now)
            return
        if not self.done and self.t_ns >= (self.n_steps - 1) * self.dt_ns:
            self.done = True
            self.publish_diag([(0, f"{self.name}: graph", T.GRAPH_DONE, "kiro", [])])
        if now >= self._next_diag:
            self._next_diag = now + 1.0
            self.publish_diag([self.timing_status()])

    # --- main loop ------------------------------------------------------------------------------
    def spin(self) -> int:
        self.wait_for_extra_readers()
        while self.running:
            self.loop.spin_once(self.timeout())
            self.after_pass()
        return 0

    def timeout(self) -> float:
        """Longest wait of one loop pass [s] (subclasses with deadlines return less)."""
        return 0.1

    def after_pass(self) -> None:
        """What runs after every pass of the wait set (also when another node of the process started it)."""
        self.housekeeping()

    def extra_stats(self) -> dict:
        """Node-specific figures added to the timing line (the plant's real-time factor, ...)."""
        return {}

    def finish(self) -> None:
        """The final timing on /diagnostics (what ``kiro run`` collects) and in the log, then let the readers
        acknowledge and release the handles."""
        ended = [st for p in self.faulty for st in p.finish()]
        summary = {**self.stats.summary(), **self.extra_stats(), "rt": self.rt.summary(),
                   "wait_passes": self.loop.group.passes}  # of its process's wait set (a container's: shared)
        if self.faulty:
            summary["injections"] = [a.summary(self.name) for p in self.faulty for a in p.faults]
        summary = {"node": self.name, "mode": self.mode, **summary}
        print(TIMING_LINE + json.dumps(summary), flush=True)
        try:
            self.publish_diag([self.timing_status(summary)] + ([self.guard.status()] if self.guard.counts else [])
                              + ended)
            self.wait_for_readers()
        except Exception:  # noqa: BLE001 - the context may already be gone
            pass
        self.loop.close()

    def wait_for_readers(self, timeout_s: float = READERS_WAIT_S) -> None:
        """Before the writers go away, let every reliable reader (e.g. a lagging recorder) acknowledge
        what was published: Fast DDS drops a destroyed writer's unacknowledged samples. /diagnostics
        first: it carries the node's final report. A SIGKILLed reader stays matched until its lease
        ends and never acknowledges, so this can take the whole ``timeout_s``; kiro run's SIGINT grace
        is longer (cli/run.py)."""
        deadline = time.monotonic() + timeout_s
        for pub in [self.diag_pub] + list(self.pub.values()):
            left = deadline - time.monotonic()
            if left <= 0:
                break
            pub.wait_for_all_acked(Duration(seconds=left))

