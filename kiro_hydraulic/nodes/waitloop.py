"""The wait-set loop every node runs: one wait set over a process's subscriptions and services.

rclpy's SingleThreadedExecutor spends most of a 1 ms period on its own bookkeeping (docs/architecture.md,
"Executor / loop decision"), so every node runs :class:`WaitLoop`, a wait-set/take loop over the node's
subscriptions and services (the parameter services included, so ``ros2 param get`` works).
Subscriptions of the data topics are raw (bytes in, bytes out with the ``bag.cdr`` encoders); only the
services are deserialised. rclpy's own ``/clock`` subscription (its time source, use_sim_time) is taken raw
too and the newest time set on the node's clock directly (:meth:`WaitLoop._take_clock`): the deserialised
take with the time source's callback cost 30-45 us a period in every node. The nodes of one process
(kiro_container) share one wait set (:class:`LoopGroup`).

The recorder runs the same loop: its subscriptions are *batch* subscriptions (the handler gets every
message queued on the subscription in one list, once per pass), and it sweeps (``take_all``: every
queue is taken, not only those the wait set reported ready), so its cost per message is one take.
"""

from __future__ import annotations

import os
import time
from contextlib import ExitStack
from typing import Protocol

from rclpy.clock_type import ClockType
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.time import Time
from rclpy.time_source import TimeSource

from kiro_hydraulic.bag import wire
from kiro_hydraulic.bag.msgdefs import message_class
from kiro_hydraulic.nodes.qos import RELIABLE

SLOWDOWN = float(os.environ.get("KIRO_BENCH_SLOWDOWN", "0") or 0)
"""Benchmarks only (bench/bench_graph.py --slowdown F): before each wait the loop thread spends F times the CPU it
used since the last one again, so the graph costs what it would on a machine 1 + F times slower (a slow hour of this
shared machine: F = 1). 0, the default: nothing."""
SERVICE_EVERY = 10
"""A pass of a busy loop (one that waits less than :data:`SERVICE_WAIT_S`) takes the services (rclpy's parameter
services: seven per node) only every this many passes: each in the wait set cost ~1 us of every rcl_wait, 8 us a
pass in all, and a ``ros2 param`` request waits at most that many passes (10 ms at 1 kHz) longer."""
SERVICE_WAIT_S = 0.005
"""[s] A pass that may wait this long or longer always takes the services (an idle loop answers at once)."""


def _slow_down(since_cpu: float) -> float:
    """Spin for SLOWDOWN x the thread CPU used since ``since_cpu`` [s]; returns the thread CPU now."""
    now = time.thread_time()
    until = now + SLOWDOWN * (now - since_cpu)
    while time.thread_time() < until:
        pass
    return time.thread_time()


class PassOwner(Protocol):
    """What a loop's owner (a graph node) does around the passes another node of its process starts."""

    def timeout(self) -> float:
        """The longest this owner lets a pass wait [s]."""

    def after_pass(self) -> None:
        """Its work after every pass (housekeeping, a due tick)."""


class WaitLoop:
    """One wait-set over a node's subscriptions and services; handlers get ``(bytes, info)``.

    In a process hosting several nodes (:class:`LoopGroup`, kiro_container) the loops of all its nodes
    share one wait set: a pass started by any node takes every node's ready messages, then runs the
    other nodes' :meth:`PassOwner.after_pass`, and waits no longer than their :meth:`PassOwner.timeout`.
    """

    def __init__(self, node: Node, owner: PassOwner | None = None, group: LoopGroup | None = None):
        self.node = node
        self.owner = owner
        self.raw_handlers: dict = {}  # subscription handle -> handler(bytes, info)
        self.batch_handlers: dict = {}  # subscription handle -> handler([(bytes, info), ...])
        self.group = group if group is not None else LoopGroup()
        self.group.loops.append(self)
        self.gid_subs: set = set()  # subscriptions whose handler gets info["publisher_gid"] (nodes/rcl_take.py)
        self._gid_taker = None
        self.polled: list = []  # subscriptions left out of the wait set, taken by poll() (set_polled)
        self.errors = 0  # messages rclpy could not take or deserialise (non-raw subscriptions: /clock)
        self.writers = None  # WriterTrust (nodes/writers.py): who may write the subscriptions of ``trusted``
        self.trusted: dict = {}  # subscription handle -> the topic-table topic whose writers are checked
        self._deliver: dict = {}

    def subscribe(self, topic: str, schema: str, handler, qos: QoSProfile = RELIABLE, with_gid: bool = False,
                  batch: bool = False, trust: str | None = None):
        """A raw subscription; ``with_gid``: the handler's info also has the sender's ``publisher_gid``;
        ``batch``: the handler gets every message taken in one pass as one list ``[(bytes, info), ...]``
        (called only when there is one); ``trust`` (a topic-table topic; implies ``with_gid``): the handler gets
        only the samples :attr:`writers` admits (nodes/writers.py), parked ones later."""
        if trust is not None:
            if batch or self.writers is None:
                raise ValueError("a trusted subscription needs the loop's writers and is not a batch one")
            with_gid = True
        sub = self.node.create_subscription(message_class(schema), topic, lambda _m: None, qos, raw=True)
        if trust is not None:
            self.trusted[sub.handle] = trust
        (self.batch_handlers if batch else self.raw_handlers)[sub.handle] = handler
        if with_gid:
            from kiro_hydraulic.nodes.rcl_take import GidTaker

            self._gid_taker = self._gid_taker or GidTaker()
            self.gid_subs.add(sub.handle)
        self.group.invalidate()
        return sub

    def set_polled(self, topics) -> None:
        """Leave this node's subscriptions of ``topics`` (the time source's /clock too, if named) out of the wait
        set: their queues are taken only by :meth:`poll`, when the owner is ready for them. A node on its own
        schedule that acts on the newest samples then wakes once per period, not once per arrival (the realtime
        controller: five 1 kHz inputs and /clock were six wake-ups per period, each a pass of rcl_wait)."""
        names = {self.node.resolve_topic_name(t) for t in topics}
        subs = [s for s in self.node.subscriptions if s.topic_name in names]
        # /clock (rclpy's own, deserialised) first, as in a pass: the inputs' stamps are checked against it
        self.polled = sorted(subs, key=self.is_raw)
        self.group.invalidate()

    def poll(self) -> None:
        """Take and handle everything queued on the polled subscriptions (:meth:`set_polled`)."""
        for sub in self.polled:
            self.take(sub, self.batch_handlers.get(sub.handle))

    def spin_once(self, timeout_s: float, take_all: bool = False) -> None:
        """Wait up to ``timeout_s`` and run everything that is ready (all queued messages); ``take_all``:
        then take every subscription's queue, ready or not (a sweep: what arrived after the wait too)."""
        self.group.spin_once(timeout_s, self, take_all)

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

    def take(self, sub, batch) -> None:
        """Take everything queued on ``sub`` and run its handler(s); ``batch``: its batch handler, or None."""
        if batch is not None:
            got = list(self._take_all(sub)) if sub.handle in self.gid_subs else _drained(sub)
            if got:
                batch(got)
            return
        topic = self.trusted.get(sub.handle)
        if topic is not None:
            admit = self.writers.admit
            deliver = self._deliverer(sub)
            for got in self._take_all(sub):
                if admit(topic, got, deliver):
                    self.handle(sub, got)
            return
        if self._is_time_source(sub):
            self._take_clock(sub)
            return
        for got in self._take_all(sub):
            self.handle(sub, got)

    def _is_time_source(self, sub) -> bool:
        """``sub`` is rclpy's time source subscription (/clock of a node with use_sim_time)."""
        return isinstance(getattr(sub.callback, "__self__", None), TimeSource) and not self.is_raw(sub)

    def _take_clock(self, sub) -> None:
        """Every /clock queued on rclpy's time source subscription, taken raw; the newest well-formed time goes to
        the node's clock, as ``TimeSource.clock_callback`` sets it, without the Clock and Time messages it builds. A
        malformed or negative time is counted in ``errors`` and not set (rclpy's callback raised on it)."""
        newest = None
        while (got := sub.handle.take_message(sub.msg_type, True)) is not None:
            try:
                newest = wire.read_time(got[0])
            except wire.Malformed:
                self.errors += 1
        if newest is not None:
            self.node.get_clock().set_ros_time_override(Time(nanoseconds=newest, clock_type=ClockType.ROS_TIME))

    def _deliverer(self, sub):
        """What runs a parked sample of ``sub`` once its writer is trusted (one callable per subscription)."""
        d = self._deliver.get(sub.handle)
        if d is None:
            d = self._deliver[sub.handle] = lambda got, sub=sub: self.handle(sub, got)
        return d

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
            if sub.topic_name in kept:
                self.take(sub, self.batch_handlers.get(sub.handle))
            else:
                dropped += sum(1 for _ in self._take_all(sub))
        return dropped

    def is_raw(self, sub) -> bool:
        """``sub`` is one of this loop's raw or batch subscriptions (not rclpy's own, e.g. /clock)."""
        return sub.handle in self.raw_handlers or sub.handle in self.batch_handlers

    def raw_subscriptions(self) -> list:
        return [s for s in self.node.subscriptions if self.is_raw(s)]

    def close(self) -> None:
        self.group.close()


class LoopGroup:
    """The wait set of one process: every subscription and service of its nodes' :class:`WaitLoop` s."""

    def __init__(self):
        self.loops: list[WaitLoop] = []
        self._stack = ExitStack()
        self._ws = None
        self._count = -1
        self._cpu_after_wait = time.thread_time()  # (SLOWDOWN)
        self.passes = 0  # waits so far (the timing summary's wait_passes)

    def invalidate(self) -> None:
        self._ws = None

    def _entities(self) -> int:
        return sum(len(loop.node._subscriptions) for loop in self.loops)  # the list behind Node.subscriptions

    def _build(self):
        self._stack.close()
        self._stack = ExitStack()
        self.subs, self.srvs, self._handler = [], [], {}
        for loop in self.loops:
            polled = {s.handle for s in loop.polled}
            for s in loop.node.subscriptions:
                if s.handle in polled:
                    continue
                self.subs.append(s)
                raw = loop.is_raw(s)
                self._handler[s.handle.pointer] = (s, loop, loop.batch_handlers.get(s.handle), raw)
            self.srvs.extend(loop.node.services)
        # the order of a pass: rclpy's own subscriptions (the /clock of the time source) first -- the inputs'
        # stamps are checked against the node's clock (runtime/inputs.py), which must be the newest received,
        # not the one of before a stall --, then the raw ones in the order they were created
        self._order = sorted((self._handler[s.handle.pointer] for s in self.subs), key=lambda h: h[3])
        for e in self.subs + self.srvs:
            self._stack.enter_context(e.handle)
        ctx = self.loops[0].node.context
        self._stack.enter_context(ctx.handle)
        self._ws = _rclpy.WaitSet(len(self.subs), 0, 0, 0, len(self.srvs), 0, ctx.handle)
        self._srv_by_ptr = {s.handle.pointer: s for s in self.srvs}
        self._count = self._entities()

    def spin_once(self, timeout_s: float, caller: WaitLoop | None = None, take_all: bool = False) -> None:
        """One pass for ``caller`` (None: for every node): wait, take and handle everything ready (``take_all``:
        every subscription's queue), then the other nodes' after-pass work."""
        others = [loop.owner for loop in self.loops if loop is not caller and loop.owner is not None]
        for node in others:
            timeout_s = min(timeout_s, node.timeout())
        trusts = [loop.writers for loop in self.loops if loop.writers is not None and loop.writers.parked]
        for w in trusts:  # samples of a writer discovery has not named yet: look again soon
            timeout_s = min(timeout_s, w.retry_in())
        if self._ws is None or self._entities() != self._count:
            self._build()
        ws = self._ws
        ws.clear_entities()
        for s in self.subs:
            ws.add_subscription(s.handle)
        self.passes += 1
        with_services = timeout_s >= SERVICE_WAIT_S or self.passes % SERVICE_EVERY == 0
        if with_services:
            for s in self.srvs:
                ws.add_service(s.handle)
        if SLOWDOWN:
            _slow_down(self._cpu_after_wait)
        ws.wait(max(0, int(timeout_s * 1e9)))
        if SLOWDOWN:
            self._cpu_after_wait = time.thread_time()
        if take_all:
            ready = self._order
        else:
            handler = self._handler
            ready = sorted((handler[p] for p in ws.get_ready_entities("subscription")), key=lambda h: h[3])
        for sub, loop, batch, _raw in ready:
            loop.take(sub, batch)
        for ptr in (ws.get_ready_entities("service") if with_services else ()):
            srv = self._srv_by_ptr[ptr]
            got = srv.handle.service_take_request(srv.srv_type.Request)
            if got is not None and got[1] is not None:
                srv.send_response(srv.callback(got[0], srv.srv_type.Response()), got[1])
        for loop in self.loops:  # samples parked in this pass or before (their writers' names may be known now)
            if loop.writers is not None and loop.writers.parked:
                loop.writers.retry()
        for node in others:
            node.after_pass()

    def close(self) -> None:
        self._stack.close()


def _taken(sub):
    """Every message queued on ``sub``, taken one by one: ``(message, info)``."""
    while (got := sub.handle.take_message(sub.msg_type, sub.raw)) is not None:
        yield got


def _drained(sub) -> list:
    """Every message queued on the raw ``sub``, as one list of ``(bytes, info)``."""
    take, msg_type, batch = sub.handle.take_message, sub.msg_type, []
    while (got := take(msg_type, True)) is not None:
        batch.append(got)
    return batch

