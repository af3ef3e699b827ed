"""The start-up and join protocol of the graph: who reads what, when a node is ready, how a restarted node joins.

A node is *ready* when each of its publishers has matched the graph's subscribers of that topic (its
``readers`` in the topic table, + ``graph.extra_subscribers``, e.g. the recorder) and each of its
subscriptions has a publisher, and its /diagnostics writer has discovered the reader of each node named in
``graph.status_readers`` (kiro run's own). Until its first input arrives a ready node says ``topics.GRAPH_READY`` on
/diagnostics every 0.1 s; the plant starts stepping only after it has heard that from every one of
:data:`PEERS`, so no message of period 0 is published before its readers exist (reliable, volatile QoS would
drop it otherwise), and then says ``topics.GRAPH_STEPPING`` (kiro run starts its fault injections on it). A
node that is not ready after :data:`WAIT_REPORT_S` says what it waits for (log WARN and /diagnostics), again
every :data:`WAIT_REPORT_S`.
A node started into a running graph first waits for the extra readers to match and acknowledge
(:meth:`Joining.wait_for_extra_readers`), then drops what queued meanwhile.
"""

from __future__ import annotations

import time

from rclpy.duration import Duration

from kiro_hydraulic import graph
from kiro_hydraulic import topics as T
from kiro_hydraulic.config import status_readers
from kiro_hydraulic.nodes.qos import LATCHED_TOPICS

GRAPH_NODES = tuple(s.name for s in graph.GRAPH)
PEERS = tuple(n for n in GRAPH_NODES if n != T.PLANT)
"""The graph nodes the plant waits for before it steps."""
JOIN_TIMEOUT_S = 10.0
"""[s] The longest a node waits for the extra readers to match its writers and acknowledge its first
status (:meth:`Joining.wait_for_extra_readers`; measured: about a heartbeat, 50 ms with kiro run's
profiles and up to ~3 s with Fast DDS's default); a reader that never matches or
acknowledges (incompatible QoS, killed but matched until its lease ends) costs this much once, with a
WARN, and the node goes on."""
JOINED_AFTER_S = 0.1
"""[s of sim time] A first input later than this joined a running graph; at a normal start it is period 0
(lockstep) or within a few periods (realtime: the controller's best-effort inputs may skip the first)."""
WAIT_REPORT_S = 5.0
"""[s, wall] How often a node still waiting for its graph says what it waits for (a normal start,
all nodes launched together, is ready within 1-3 s here)."""



class Joining:
    """The join protocol of a :class:`~kiro_hydraulic.nodes.adapter.NodeAdapter` (a mixin: it uses the
    node's ``cfg``, ``name``, ``node``, ``pub``, ``diag_pub``, ``loop``, ``running``, ``started``, ``t_ns``,
    the wall times ``_next_diag`` and ``_next_wait_report``, and :meth:`publish_diag`)."""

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
        if self.status_readers_missing():
            return False
        return all(s.get_publisher_count() >= 1 for s in self.loop.raw_subscriptions())

    def status_readers_missing(self) -> list[str]:
        """The nodes of ``graph.status_readers`` whose /diagnostics reader this node has not discovered yet.

        Discovering a reader is what matches this node's writer to it (the middleware does both on one
        announcement), and a matched reader is one :meth:`wait_for_readers` waits for at exit: so the node's
        final timing status reaches e.g. kiro run, however late its reader was announced."""
        wanted = status_readers(self.cfg["graph.status_readers"])
        if not wanted:
            return []
        seen = {i.node_name for i in self.node.get_subscriptions_info_by_topic(self.diag_pub.topic_name)}
        return [n for n in wanted if n not in seen]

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
        missing = self.status_readers_missing()
        if missing:
            out.append(f"readers of {self.diag_pub.topic_name}: {', '.join(missing)} (graph.status_readers)")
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
            self.log.warning(msg)

    def announce_ready(self, now: float) -> None:
        """Before the first input (every 0.1 s, wall): ``GRAPH_READY`` once ready, else what is missing."""
        if now >= self._next_diag - 0.9 and self.ready():
            self._next_diag = now + 1.0
            self.publish_diag([(0, f"{self.name}: graph", T.GRAPH_READY, "kiro", [])])
        self.report_waiting()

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
        periods) and only at its next heartbeat (50 ms with kiro run's Fast DDS profiles, else every
        3 s: decision 0018), so the node's first outputs could be missing from the bag. Both sides must
        have matched: this side by the endpoint counts, the readers' side by an acknowledged
        /diagnostics status ("extra readers matched"; the acknowledgement comes with that heartbeat).
        /diagnostics is this node's last writer, and a participant announces its writers in creation
        order, so a reader that has matched it has matched the others. The inputs queued meanwhile (up
        to DEPTH periods old) are dropped: a joining node starts from the newest period, and says
        ``topics.GRAPH_JOINED`` (a tool feeding a standalone node waits for it). At the start of a run
        nothing is queued yet (the plant steps once every node has said it is ready). Discovery runs in
        the middleware's threads, so this polls."""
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
        self.publish_diag([(0, f"{self.name}: graph", T.GRAPH_JOINED, "kiro", [("dropped", str(dropped))])])
        line = (f"extra readers (graph.extra_subscribers) matched after {t1 - t0:.3f} s"
                f"{'' if matched else ' (timed out)'}, acknowledged after {time.monotonic() - t1:.3f} s"
                f"{'' if acked else ' (timed out)'}; {dropped} queued input message(s) dropped")
        if matched and acked:
            if dropped or time.monotonic() - t0 > 0.5:
                self.log.info(line)
        else:
            self.log.warning(line)

    def mark_started(self) -> None:
        """The first input has been taken (period ``t_ns``). A first input more than
        :data:`JOINED_AFTER_S` into the run means this node joined a running graph (a restart): say so."""
        self.started = True
        if self.t_ns > JOINED_AFTER_S * 1e9:
            msg = f"joined a running graph at sim time {self.t_ns * 1e-9:.3f} s"
            self.publish_diag([(0, f"{self.name}: graph", msg, "kiro", [])])
            self.log.info(msg)
