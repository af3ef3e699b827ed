"""What the four nodes share: the node shell, a wait-set loop, timing statistics, the start-up handshake.

Executor choice (docs/architecture.md): rclpy's SingleThreadedExecutor spends most of a 1 ms period
on its own bookkeeping, so every node runs :class:`WaitLoop`, a hand-rolled wait-set/take loop over
the node's subscriptions and services (the parameter services included, so ``ros2 param get``
works). Subscriptions of the data topics are raw (bytes in, bytes out with the ``bag.cdr``
encoders); only rclpy's own ``/clock`` subscription (use_sim_time) and the services are deserialised.
The nodes of one process (kiro_container) share one wait set (:class:`LoopGroup`).

Start-up: a node is *ready* when each of its publishers has matched the graph's subscribers of that
topic (+ ``graph.extra_subscribers``, e.g. the recorder) and each of its subscriptions has a
publisher. Until the first measurement arrives it says so on /diagnostics every 0.1 s; the plant
starts stepping only after it has heard "ready" from the other three, so no message of step 0 is
published before its readers exist (reliable, volatile QoS would drop it otherwise). A node that is
not ready after :data:`WAIT_REPORT_S` says what it waits for (log WARN and /diagnostics), again
every :data:`WAIT_REPORT_S` (:meth:`GraphNode.report_waiting`).
"""

from __future__ import annotations

import json
import signal
import sys
import time
from contextlib import ExitStack

import numpy as np
import rclpy
from rclpy.duration import Duration
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from kiro_hydraulic import graph
from kiro_hydraulic import topics as T
from kiro_hydraulic.bag import cdr, msgdefs, qos_yaml_from_text
from kiro_hydraulic.bag.replay import qos_from_yaml
from kiro_hydraulic.config import ConfigError, parse_faults
from kiro_hydraulic.nodes import rt
from kiro_hydraulic.nodes.faults import wrap_publishers
from kiro_hydraulic.nodes.inputs import InputGuard
from kiro_hydraulic.nodes.params import declare_config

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
never shrinks them (the controller's RSS steps of bench_soak.py: ~12 MB in StatefulReader::processDataMsg).
A best-effort reader keeps only the newest sample and drops what it missed, which is what these
readers want (the staleness checks and the valve watchdog handle losses). It matches the reliable writers."""
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)

LATCHED_TOPICS = tuple(t.name for t in T.PUBLISHED if t.qos == T.LATCHED_QOS)  # the newest value reaches late joiners
STAMPED = (msgdefs.JOINT_STATE, msgdefs.WRENCH_STAMPED, msgdefs.POSE_STAMPED)  # header stamp first
GRAPH_NODES = tuple(s.name for s in graph.GRAPH)
PEERS = tuple(n for n in GRAPH_NODES if n != T.PLANT)
"""The graph nodes the plant waits for ("graph: ready") before it steps."""
READY = "graph: ready"
JOIN_TIMEOUT_S = 10.0
"""[s] The longest a node waits for the extra readers to match its writers and acknowledge its first
status (:meth:`GraphNode.wait_for_extra_readers`; measured: up to ~3 s); a reader that never matches or
acknowledges (incompatible QoS, killed but matched until its lease ends) costs this much once, with a
WARN, and the node goes on."""
JOINED_AFTER_S = 0.1
"""[s of sim time] A first input later than this joined a running graph; at a normal start it is period 0
(lockstep) or within a few periods (realtime: the controller's best-effort inputs may skip the first)."""
TIMING_LINE = "KIRO_TIMING "
WAIT_REPORT_S = 5.0
"""[s, wall] How often a node still waiting for its graph says what it waits for (a normal start,
all nodes launched together, is ready within 1-3 s here)."""


_msg_class = msgdefs.message_class


class Samples:
    """Appended floats in bounded memory: every value up to ``cap``, then a uniform reservoir of ``cap``.

    Count, sum (``total``) and maximum stay exact; percentiles of a longer run are estimated from the
    reservoir (a soak at 1 kHz would otherwise keep every period: ~32 MB per 10 minutes and node, and
    a 1 Hz percentile over all of them that costs more every second: bench/bench_soak.py).
    """

    def __init__(self, cap: int = 1 << 16, seed: int = 0):
        self.cap = cap
        self.n = 0
        self.total = 0.0
        self.max = -np.inf
        self._a = np.empty(min(cap, 1024))
        self._rng = np.random.default_rng(seed)
        self._draws = np.empty(0, dtype=np.int64)

    def append(self, x: float) -> None:
        self.n += 1
        self.total += x
        if x > self.max:
            self.max = x
        if self.n <= self.cap:
            if self.n > len(self._a):
                self._a = np.concatenate([self._a, np.empty(min(len(self._a), self.cap - len(self._a)))])
            self._a[self.n - 1] = x
            return
        if not len(self._draws):
            self._draws = self._rng.random(4096)
        j = int(self._draws[-1] * self.n)
        self._draws = self._draws[:-1]
        if j < self.cap:
            self._a[j] = x

    def values(self) -> np.ndarray:
        return self._a[:min(self.n, self.cap)]

    def __len__(self) -> int:
        return self.n

    def __iter__(self):
        return iter(self.values().tolist())


class TimingStats:
    """Loop periods [s] (start to start, wall clock) and optional latencies [s] of one node."""

    def __init__(self, period_s: float):
        self.period = period_s
        self.periods = Samples()
        self.latencies = Samples(seed=1)
        self.missed = 0
        self._last: float | None = None

    def tick(self, now: float) -> None:
        if self._last is not None:
            self.periods.append(now - self._last)
        self._last = now

    def summary(self) -> dict:
        out = {"cycles": len(self.periods) + (self._last is not None), "missed_deadlines": self.missed}
        out.update(_pcts("period", self.periods))
        if self.latencies:
            out.update(_pcts("latency", self.latencies))
        return out


def _pcts(prefix: str, values) -> dict:
    if not len(values):
        return {}
    a = (values.values() if isinstance(values, Samples) else np.asarray(values)) * 1e3
    top = values.max * 1e3 if isinstance(values, Samples) else a.max()
    p50, p99 = np.percentile(a, (50, 99))
    return {f"{prefix}_p50_ms": round(float(p50), 4), f"{prefix}_p99_ms": round(float(p99), 4),
            f"{prefix}_max_ms": round(float(top), 4)}


class WaitLoop:
    """One wait-set over a node's subscriptions and services; handlers get ``(bytes, info)``.

    In a process hosting several nodes (:class:`LoopGroup`, kiro_container) the loops of all its nodes
    share one wait set: a pass started by any node takes every node's ready messages, then runs the
    other nodes' :meth:`GraphNode.after_pass`, and waits no longer than their :meth:`GraphNode.timeout`.
    """

    def __init__(self, node: Node, owner: GraphNode | None = None, group: LoopGroup | None = None):
        self.node = node
        self.owner = owner
        self.raw_handlers: dict = {}
        self.group = group if group is not None else LoopGroup()
        self.group.loops.append(self)
        self.gid_subs: set = set()  # subscriptions whose handler gets info["publisher_gid"] (nodes/rcl_take.py)
        self._gid_taker = None
        self.errors = 0  # messages rclpy could not take or deserialise (non-raw subscriptions: /clock)

    def subscribe(self, topic: str, schema: str, handler, qos: QoSProfile = RELIABLE, with_gid: bool = False):
        """A raw subscription; ``with_gid``: the handler's info also has the sender's ``publisher_gid``."""
        sub = self.node.create_subscription(_msg_class(schema), topic, lambda _m: None, qos, raw=True)
        self.raw_handlers[sub.handle] = handler
        if with_gid:
            from kiro_hydraulic.nodes.rcl_take import GidTaker

            self._gid_taker = self._gid_taker or GidTaker()
            self.gid_subs.add(sub.handle)
        self.group.invalidate()
        return sub

    def spin_once(self, timeout_s: float) -> None:
        """Wait up to ``timeout_s`` and run everything that is ready (all queued messages)."""
        self.group.spin_once(timeout_s, self)

    def _take_all(self, sub):
        """Every message queued on ``sub``: ``(message, info)``; with the sender's GID for ``gid_subs``."""
        if sub.handle in self.gid_subs:
            while (got := self._gid_taker.take(sub)) is not None:
                yield got
            return
        if sub.raw:
            yield from _taken(sub)
            return
        while True:  # deserialised (rclpy's /clock): a payload rclpy cannot read must not kill the node
            try:
                got = sub.handle.take_message(sub.msg_type, sub.raw)
            except Exception:  # noqa: BLE001 - rclpy raises RuntimeError / ValueError on a bad payload
                self.errors += 1
                continue
            if got is None:
                return
            yield got

    def handle(self, sub, got) -> None:
        """Run ``sub``'s handler on one taken message (a raw handler, or rclpy's callback for /clock)."""
        handler = self.raw_handlers.get(sub.handle)
        if handler is not None:
            handler(got[0], got[1])
            return
        try:
            sub.callback(got[0])
        except Exception:  # noqa: BLE001 - e.g. a /clock with a negative time (rclpy: ValueError)
            self.errors += 1

    def drain(self, keep: tuple[str, ...] = ()) -> int:
        """Take and drop every queued message of this node, except on the topics in ``keep`` (handled as
        usual); returns how many were dropped."""
        dropped, kept = 0, {self.node.resolve_topic_name(t) for t in keep}
        for sub in self.raw_subscriptions():
            handler = self.raw_handlers[sub.handle] if sub.topic_name in kept else None
            for got in self._take_all(sub):
                if handler is None:
                    dropped += 1
                else:
                    handler(got[0], got[1])
        return dropped

    def raw_subscriptions(self) -> list:
        return [s for s in self.node.subscriptions if s.handle in self.raw_handlers]

    def close(self) -> None:
        self.group.close()


class LoopGroup:
    """The wait set of one process: every subscription and service of its nodes' :class:`WaitLoop` s."""

    def __init__(self):
        self.loops: list[WaitLoop] = []
        self._stack = ExitStack()
        self._ws = None
        self._count = -1

    def invalidate(self) -> None:
        self._ws = None

    def _entities(self) -> int:
        return sum(len(loop.node._subscriptions) for loop in self.loops)  # the list behind Node.subscriptions

    def _build(self):
        self._stack.close()
        self._stack = ExitStack()
        self.subs, self.srvs, self._handler = [], [], {}
        for loop in self.loops:
            for s in loop.node.subscriptions:
                self.subs.append(s)
                self._handler[s.handle.pointer] = (s, loop)
            self.srvs.extend(loop.node.services)
        for e in self.subs + self.srvs:
            self._stack.enter_context(e.handle)
        ctx = self.loops[0].node.context
        self._stack.enter_context(ctx.handle)
        self._ws = _rclpy.WaitSet(len(self.subs), 0, 0, 0, len(self.srvs), 0, ctx.handle)
        self._srv_by_ptr = {s.handle.pointer: s for s in self.srvs}
        self._count = self._entities()

    def spin_once(self, timeout_s: float, caller: WaitLoop | None = None) -> None:
        """One pass for ``caller`` (None: for every node): wait, take and handle everything ready, then the
        other nodes' after-pass work."""
        others = [loop.owner for loop in self.loops if loop is not caller and loop.owner is not None]
        for node in others:
            timeout_s = min(timeout_s, node.timeout())
        if self._ws is None or self._entities() != self._count:
            self._build()
        ws = self._ws
        ws.clear_entities()
        for s in self.subs:
            ws.add_subscription(s.handle)
        for s in self.srvs:
            ws.add_service(s.handle)
        ws.wait(max(0, int(timeout_s * 1e9)))
        # rclpy's own subscriptions (the /clock of the time source) first: the inputs' stamps are checked against
        # the node's clock (nodes/inputs.py), which must be the newest received, not the one of before a stall
        ready = sorted(ws.get_ready_entities("subscription"),
                       key=lambda p: self._handler[p][0].handle in self._handler[p][1].raw_handlers)
        for ptr in ready:
            sub, loop = self._handler[ptr]
            for got in loop._take_all(sub):
                loop.handle(sub, got)
        for ptr in ws.get_ready_entities("service"):
            srv = self._srv_by_ptr[ptr]
            got = srv.handle.service_take_request(srv.srv_type.Request)
            if got is not None and got[1] is not None:
                srv.send_response(srv.callback(got[0], srv.srv_type.Response()), got[1])
        for node in others:
            node.after_pass()

    def close(self) -> None:
        self._stack.close()


def writer_qos(topic: str) -> QoSProfile:
    """The QoS of the topic table's ``qos`` text for a writer of ``topic``."""
    return qos_from_yaml(qos_yaml_from_text(T.BY_NAME[topic].qos))


def _taken(sub):
    """Every message queued on ``sub``, taken one by one: ``(message, info)``."""
    while (got := sub.handle.take_message(sub.msg_type, sub.raw)) is not None:
        yield got


class GraphNode:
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
        self.loop = WaitLoop(self.node, self, group)
        self.rt = rt.Granted()  # what this process was granted (run_main / kiro_container apply it)
        self._rt_said = (False, False)  # (granted status sent, demotion sent)
        self.pub: dict = {}
        schemas = {t.name: t.schema for t in T.PUBLISHED}
        for topic in self.publishes:  # each with the QoS of the topic table
            self.pub[topic] = self.node.create_publisher(_msg_class(schemas[topic]), topic, writer_qos(topic))
        self.diag_pub = self.node.create_publisher(_msg_class(msgdefs.DIAGNOSTIC_ARRAY), T.DIAGNOSTICS,
                                                   writer_qos(T.DIAGNOSTICS))
        self.stats = TimingStats(self.dt)
        self.guard = InputGuard(self, float(self.cfg["graph.fault_report_period_s"]), self.cfg)
        self.t_ns = 0  # newest sim time this node has seen [ns]
        # graph.inject: the faults on this node's topics (nodes/faults.py); the publishers are wrapped
        self.faulty = wrap_publishers(self, parse_faults(self.cfg["graph.inject"]), schemas, STAMPED,
                                      int(self.cfg["sensors.seed"]))
        self.started = False
        self.running = True
        self._next_diag = time.monotonic() + 1.0
        self._next_wait_report = time.monotonic() + WAIT_REPORT_S

    def send(self, topic: str, stamp_ns: int, *values) -> None:
        """Publish ``values`` on ``topic`` with its encoder (``topics.ENCODE``, which the engine's bags use too);
        a topic of ``topics.AUX_TOPICS`` only every ``aux_every`` periods (realtime: graph.realtime_aux_rate_hz)."""
        if self.aux_every > 1 and topic in T.AUX_TOPICS and (stamp_ns // self.dt_ns) % self.aux_every:
            return
        self.pub[topic].publish(T.ENCODE[topic](stamp_ns, *values))

    def clock_ns(self) -> int:
        """This node's clock [ns] (sim time: the newest /clock) that input stamps are checked against."""
        return self.node.get_clock().now().nanoseconds

    # --- start-up handshake ---------------------------------------------------------------------
    def handshake_writers(self, with_diagnostics: bool = False) -> list:
        """``(topic, publisher)`` of the writers whose readers must have matched before this node
        publishes: not /clock, not the latched topics (late readers still get their newest value)."""
        writers = [*self.pub.items()] + ([(T.DIAGNOSTICS, self.diag_pub)] if with_diagnostics else [])
        return [(topic, pub) for topic, pub in writers if topic != T.CLOCK and topic not in LATCHED_TOPICS]

    def ready(self) -> bool:
        extra = int(self.cfg["graph.extra_subscribers"])
        for topic, pub in self.handshake_writers():
            want = sum(1 for r in T.readers(topic) if r != self.name) + extra
            if pub.get_subscription_count() < want:
                return False
        return all(s.get_publisher_count() >= 1 for s in self.loop.raw_subscriptions())

    def waiting_for(self) -> list[str]:
        """What :meth:`ready` still lacks, in words: readers of a writer, a publisher of an input."""
        extra = int(self.cfg["graph.extra_subscribers"])
        out = []
        for topic, pub in self.handshake_writers():
            graph_readers = [r for r in T.readers(topic) if r != self.name]
            want, have = len(graph_readers) + extra, pub.get_subscription_count()
            if have < want:
                who = graph_readers + ([f"{extra} more (graph.extra_subscribers, e.g. kiro_recorder)"] if extra else [])
                out.append(f"readers of {pub.topic_name}: {have} of {want} ({', '.join(who)})")
        out += [f"a publisher of {s.topic_name}" for s in self.loop.raw_subscriptions() if s.get_publisher_count() < 1]
        return out

    def report_waiting(self) -> None:
        """Every :data:`WAIT_REPORT_S` while not started: WARN what the node waits for (log, /diagnostics)."""
        now = time.monotonic()
        if now < self._next_wait_report:
            return
        self._next_wait_report = now + WAIT_REPORT_S
        missing = self.waiting_for()
        if missing:
            msg = "waiting for " + "; ".join(missing)
            self.publish_diag([(1, f"{self.name}: graph", msg, "kiro", [])])
            self.node.get_logger().warning(msg)

    def publish_diag(self, statuses) -> None:
        self.diag_pub.publish(cdr.encode_diagnostic_array(self.t_ns, statuses))

    def timing_status(self):
        s = self.stats.summary()
        level = 1 if self.mode == "realtime" and s["missed_deadlines"] else 0
        return (level, f"{self.name}: timing", f"{self.mode} loop", "kiro", [(k, str(v)) for k, v in s.items()])

    def housekeeping(self) -> None:
        """1 Hz (wall): before the start, the ready status; afterwards, the timing status (and once, the
        real-time settings granted; at once, a demotion by the guard)."""
        self.guard.report()
        if self.started and self._rt_said != (True, self.rt.demoted):
            self._rt_said = (True, self.rt.demoted)
            self.publish_diag([rt.status(self.name, self.rt)])
        now = time.monotonic()
        if not self.started:
            if now >= self._next_diag - 0.9 and self.ready():
                self._next_diag = now + 1.0
                self.publish_diag([(0, f"{self.name}: graph", READY, "kiro", [])])
            self.report_waiting()
            return
        if now >= self._next_diag:
            self._next_diag = now + 1.0
            self.publish_diag([self.timing_status()])

    def extra_readers_matched(self) -> bool:
        """Each writer (/diagnostics included) has matched ``graph.extra_subscribers`` readers outside the
        graph's own nodes (the recorder, tools), counted by node name (a reader whose node is not known
        yet does not count), and every reader discovered on its topic is matched (discovery lists a
        reader before the writer has matched it)."""
        extra = int(self.cfg["graph.extra_subscribers"])
        if not extra:
            return True
        for _topic, pub in self.handshake_writers(with_diagnostics=True):
            names = [i.node_name for i in self.node.get_subscriptions_info_by_topic(pub.topic_name)]
            outside = sum(1 for n in names if n not in GRAPH_NODES and not n.startswith("_NODE_NAME_UNKNOWN"))
            if outside < extra or pub.get_subscription_count() < len(names):
                return False
        return True

    def wait_for_extra_readers(self) -> None:
        """Take no input before the extra readers (:meth:`extra_readers_matched`) can receive this node's
        output, at most :data:`JOIN_TIMEOUT_S`; then drop the inputs queued meanwhile.

        A node restarted mid-run would otherwise publish before e.g. the recorder has matched its
        writers. A reliable writer repairs a reader that matched late only from its history (1 s of
        periods) and only at its next heartbeat (Fast DDS: every 3 s), so up to a second of the node's
        first outputs would not be in the bag. Both sides must have matched: this side by the endpoint
        counts, the readers' side by an acknowledged /diagnostics status ("extra readers matched"; the
        acknowledgement comes with that heartbeat, so a restart waits up to ~3 s). /diagnostics is this
        node's last writer, and a participant announces its writers in creation order, so a reader that
        has matched it has matched the others. The inputs queued meanwhile (up to DEPTH periods old) are
        dropped: a joining node starts from the newest period. At the start of a run nothing is queued
        yet (the plant steps once every node has said it is ready). Discovery runs in the middleware's
        threads, so this polls."""
        if not int(self.cfg["graph.extra_subscribers"]):
            return
        t0 = time.monotonic()
        deadline = t0 + JOIN_TIMEOUT_S
        while self.running and not self.extra_readers_matched() and time.monotonic() < deadline:
            time.sleep(0.02)
        if not self.running:
            return
        t1 = time.monotonic()
        matched = t1 < deadline
        self.publish_diag([(0 if matched else 1, f"{self.name}: graph",
                            "extra readers matched" if matched else "extra readers not matched: going on", "kiro", [])])
        # in slices, so that a stop is not held up; at least one try even after a timed-out match
        while (not (acked := self.diag_pub.wait_for_all_acked(Duration(seconds=0.1)))
               and self.running and time.monotonic() < deadline):
            pass
        if not self.running:
            return
        dropped = self.loop.drain(keep=LATCHED_TOPICS)
        line = (f"extra readers (graph.extra_subscribers) matched after {t1 - t0:.3f} s"
                f"{'' if matched else ' (timed out)'}, acknowledged after {time.monotonic() - t1:.3f} s"
                f"{'' if acked else ' (timed out)'}; {dropped} queued input message(s) dropped")
        if matched and acked:
            if dropped or time.monotonic() - t0 > 0.5:
                self.node.get_logger().info(line)
        else:
            self.node.get_logger().warning(line)

    def mark_started(self) -> None:
        """The first input has been taken (period ``t_ns``). A first input more than
        :data:`JOINED_AFTER_S` into the run means this node joined a running graph (a restart): say so."""
        self.started = True
        if self.t_ns > JOINED_AFTER_S * 1e9:
            msg = f"joined a running graph at sim time {self.t_ns * 1e-9:.3f} s"
            self.publish_diag([(0, f"{self.name}: graph", msg, "kiro", [])])
            self.node.get_logger().info(msg)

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
        """Print the timing line ``kiro run`` collects, tell /diagnostics, release the handles."""
        ended = [st for p in self.faulty for st in p.finish()]
        summary = {**self.stats.summary(), **self.extra_stats(), "rt": self.rt.summary()}
        if self.faulty:
            summary["injections"] = [a.summary(self.name) for p in self.faulty for a in p.faults]
        print(TIMING_LINE + json.dumps({"node": self.name, "mode": self.mode, **summary}), flush=True)
        try:
            self.publish_diag([self.timing_status()] + ([self.guard.status()] if self.guard.counts else []) + ended)
            self.wait_for_readers()
        except Exception:  # noqa: BLE001 - the context may already be gone
            pass
        self.loop.close()

    def wait_for_readers(self, timeout_s: float = 5.0) -> None:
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


def _bad_params_file(argv: list[str]) -> str | None:
    """One line naming the first ``--params-file`` that is missing or not valid YAML (rcl would print a traceback)."""
    import yaml

    for flag, path in zip(argv, argv[1:], strict=False):
        if flag != "--params-file":
            continue
        try:
            with open(path) as f:
                yaml.safe_load(f)
        except OSError as err:
            return f"params file {path}: {err.strerror}"
        except yaml.YAMLError as err:
            mark = getattr(err, "problem_mark", None)
            where = f" (line {mark.line + 1})" if mark is not None else ""
            return f"params file {path} is not valid YAML{where}"
    return None


def run_main(cls, argv: list[str] | None = None) -> int:
    """Entry point of one node process: exit 0 on a clean stop, 2 on a parameter error."""
    return run_nodes((cls,), argv, cls.name, cls.__doc__)


def run_nodes(classes, argv: list[str] | None, prog: str, doc: str | None) -> int:
    """Entry point of a process hosting the nodes ``classes`` (one, or several: kiro_container): their
    loops share one wait set (:class:`LoopGroup`), the process gets their real-time settings
    (nodes/rt.py); exit 0 on a clean stop, 2 on a parameter error."""
    argv = sys.argv if argv is None else argv
    bad = _bad_params_file(argv)
    if bad:
        print(f"{prog}: {bad}", file=sys.stderr, flush=True)
        return 2
    try:
        plain = rclpy.utilities.remove_ros_args(argv)[1:]
    except Exception as err:  # noqa: BLE001 - rcl's argument parser (RCLInvalidROSArgsError): one line
        print(f"{prog}: invalid ROS arguments: {str(err).splitlines()[0]}", file=sys.stderr, flush=True)
        return 2
    if any(a in ("-h", "--help") for a in plain):
        print(f"usage: {prog} [--ros-args --params-file FILE -p name:=value ...]\n\n{doc}\n"
              "Parameters: the schema of kiro_hydraulic/config.py (see config/kiro.yaml).")
        return 0
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    nodes: list[GraphNode] = []

    def stop(signum, _frame):
        if not nodes:
            raise KeyboardInterrupt
        for node in nodes:
            node.running = False

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    try:
        group = LoopGroup()
        try:
            built = [cls(None, group) for cls in classes]
        except ConfigError as err:
            print(f"{prog}: {err}", file=sys.stderr, flush=True)
            return 2
        nodes.extend(built)
        granted = rt.apply(rt.wanted(nodes[0].cfg, [n.name for n in nodes]))
        for node in nodes:
            node.rt = granted
        try:
            rc = spin_nodes(nodes)
        finally:
            rt.release()  # the loops are over: shutting down (teardown CPU work) at normal priority
            for node in nodes:
                node.finish()
        return rc
    except KeyboardInterrupt:
        return 0
    finally:
        if rclpy.ok():
            rclpy.shutdown()


def spin_nodes(nodes: list[GraphNode]) -> int:
    """Run the nodes of one process: a node that drives the graph (the plant's stepping loop) runs its
    own loop and the shared wait set serves the others on each of its passes; otherwise one loop serves
    all. Ends when a node stops (the driver at the end of the run, or all on a signal)."""
    if len(nodes) == 1:
        return nodes[0].spin()
    driver = next((n for n in nodes if n.drives), None)
    for node in nodes:
        if node is not driver:
            node.wait_for_extra_readers()
    if driver is not None:
        return driver.spin()
    group = nodes[0].loop.group
    while all(n.running for n in nodes):
        group.spin_once(0.1)
    return 0
