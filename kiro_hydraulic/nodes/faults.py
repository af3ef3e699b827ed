"""Publish-side fault injection (``graph.inject``, ``kiro run --inject drop/delay/freeze``).

The node that publishes a topic wraps that topic's publisher in :class:`FaultyPublisher` when
``graph.inject`` names the topic (docs/decisions/0004-fault-injection.md). Each fault switches on
when the node's sim time (the stamp of the period being published, ``NodeAdapter.t_ns``) reaches T and
off after DURATION (or at the end of the run); at both instants the node publishes a status
``<node>: inject`` on /diagnostics (WARN "…: started", OK "…: ended", with the counts), so the bag
shows it. What the receivers see:

* ``drop``: each message is withheld with probability FRACTION (a seeded RNG: ``sensors.seed`` and
  the topic name, so a run is repeatable); realtime only (the lockstep plant waits for every message);
* ``delay``: each message is held back SECONDS of wall time and then sent unchanged (its stamp is the
  original one, so a receiver sees its age); messages go out in order, due ones on the next publish of
  the topic (1 ms granularity at 1 kHz); realtime only;
* ``freeze``: the last message before T is sent again in place of every new one, with the new
  message's header stamp (stamped types) — a stuck sensor whose driver keeps publishing. Works in
  both modes: the stamps keep the lockstep pairing intact;
* ``offset``: VALUE is added to every angle [rad] of joint_states, every force component [N] of
  wrench, or every pressure [Pa] of chamber_pressures — a sensor that lies with well-formed messages
  (the receivers' plausibility checks must catch it: runtime/inputs.py). Both modes.

No rclpy here: the wrapper gets the publisher object and the node.
"""

from __future__ import annotations

import time
import zlib
from collections import deque

import numpy as np

from kiro_hydraulic import topics as T
from kiro_hydraulic.config import Fault
from kiro_hydraulic.runtime.faults import ScheduledFault, offset_values


class FaultyPublisher:
    """A publisher (``publish(bytes)``) with the faults of one topic; everything else is the wrapped one's."""

    def __init__(self, pub, topic: str, faults: list[Fault], gnode, stamped: bool, seed: int = 0):
        self._pub = pub
        self.topic = topic
        self.g = gnode
        self.stamped = stamped
        self.faults = [ScheduledFault(f, gnode.dt_ns) for f in faults]
        self.rng = np.random.default_rng([seed, zlib.crc32(topic.encode())])
        self.last: bytes | None = None  # the newest message sent before a freeze
        self.frozen: bytes | None = None
        self.queue: deque[tuple[float, bytes]] = deque()

    def __getattr__(self, name):
        return getattr(self._pub, name)

    def _status(self, a: ScheduledFault, level: int, what: str):
        return (level, f"{self.g.name}: inject", f"{a.describe()}: {what}", "kiro",
                [("kind", a.f.kind), ("topic", a.f.topic), ("spec", a.f.text()), ("t_s", f"{self.g.t_ns * 1e-9:.3f}"),
                 ("messages", str(a.seen)), ("affected", str(a.hit))])

    def _switch(self, now_ns: int) -> None:
        for a in self.faults:
            if a.starts(now_ns):
                if a.f.kind == "freeze":
                    self.frozen = None
                self.g.publish_diag([self._status(a, 1, "started")])
            if a.ends(now_ns):
                if a.f.kind == "delay":
                    self.flush(force=True)
                self.g.publish_diag([self._status(a, 0, "ended")])

    def publish(self, buf: bytes) -> None:
        self._switch(self.g.t_ns)
        for a in self.faults:
            if a.state != "active":
                continue
            a.seen += 1
            if a.f.kind == "freeze":
                if self.frozen is None:
                    self.frozen = self.last if self.last is not None else bytes(buf)
                if self.stamped:  # header stamp at bytes 4..12 (after the CDR encapsulation header)
                    buf = self.frozen[:4] + bytes(buf[4:12]) + self.frozen[12:]
                else:
                    buf = self.frozen
                a.hit += 1
            elif a.f.kind == "offset":
                buf = offset_message(self.topic, bytes(buf), a.f.value)
                a.hit += 1
            elif a.f.kind == "drop":
                if self.rng.random() < a.f.value:
                    a.hit += 1
                    return
            elif a.f.kind == "delay":
                a.hit += 1
                self.queue.append((time.monotonic() + a.f.value, bytes(buf)))
                self.flush()
                return
        if not any(a.state == "active" and a.f.kind == "freeze" for a in self.faults):
            self.last = bytes(buf)
        self.flush(force=not any(a.state == "active" and a.f.kind == "delay" for a in self.faults))
        self._pub.publish(buf)

    def flush(self, force: bool = False) -> None:
        """Send the delayed messages that are due (all of them with ``force``)."""
        now = time.monotonic()
        while self.queue and (force or self.queue[0][0] <= now):
            self._pub.publish(self.queue.popleft()[1])

    def finish(self) -> list:
        """End of the run: the statuses of faults still active (ended by the run's end)."""
        out = []
        for a in self.faults:
            if a.stop(self.g.t_ns):
                out.append(self._status(a, 0, "ended (end of the run)"))
        return out


def offset_message(topic: str, buf: bytes, value: float) -> bytes:
    """``buf`` (the plant's message) with ``value`` added to its angles (joint_states), forces (wrench) or
    pressures (both chambers), through the topic's decoder and encoder."""
    ns, *values = T.DECODE[topic](buf, finite=False)
    return T.ENCODE[topic](ns or 0, *offset_values(topic, values, value))


def wrap_publishers(gnode, faults, schemas: dict[str, str], stamped_schemas: tuple[str, ...], seed: int) -> list:
    """Replace ``gnode.pub[topic]`` by a :class:`FaultyPublisher` for every topic of ``faults`` it publishes."""
    wrapped = []
    for topic in list(gnode.pub):
        mine = [f for f in faults if f.topic == topic]
        if mine:
            gnode.pub[topic] = FaultyPublisher(gnode.pub[topic], topic, mine, gnode,
                                               schemas[topic] in stamped_schemas, seed)
            wrapped.append(gnode.pub[topic])
    return wrapped
