"""``kiro_recorder``: record graph topics to one MCAP bag (rosbag2 MCAP layout), never deserialising.

Parameters:

* ``bag_path`` (string, required): output ``.mcap`` file (overwritten);
* ``topics`` (string array): topics to record; empty (default) = every topic of
  :data:`kiro_hydraulic.topics.TOPICS`. A topic not in that table is recorded too if its type is
  discovered on the graph within ``discovery_timeout_s``;
* the parameters of the schema (kiro_hydraulic/config.py), read from the same params file(s) and
  ``-p`` overrides the graph's nodes get: the ``kiro_run`` Metadata record a summary needs
  (``scenario``, ``controller``, ``contact_loss_time_s``, ``force_desired_n``, ``dt_s``,
  ``config_yaml`` -- :func:`kiro_hydraulic.topics.run_metadata`) is made from them, so
  ``kiro summary`` works on a bag of nodes started one by one. A bad value stops start-up (exit 2);
* ``run_metadata_json`` (string): instead, a JSON object written as that record (tools that record
  something else than the graph); string values are stored as they are, other values as JSON text;
* ``diagnostics_period_s`` (double, 1.0): period of the recorder's own /diagnostics status
  (received counts); 0 disables it;
* ``flush_period_s`` (double, 0.5): a chunk is closed at least this often, so a crash (SIGKILL)
  loses at most this much data even at low message rates;
* ``discovery_timeout_s`` (double, 5.0);
* ``take_period_s`` (double, 0.005): the queues are drained this often; 0 = wake on every arrival;
* ``writer_backend`` (string, ``chunk``): :class:`~kiro_hydraulic.bag.BagWriter` backend, ``chunk`` (lean) or
  ``mcap`` (the mcap package's Writer, same bytes, slower; for comparison, bench/bench_recorder.py).

Times: the log time is the reception time [ns]: on the wall clock the middleware's reception
timestamp of each message (``received_timestamp``); with ``use_sim_time:=true`` the node's sim clock
at that reception (as ``ros2 bag record --use-sim-time``): the sim time of the newest /clock message
received before it (both reception times from the middleware); the publish time is the header
stamp of stamped types and ``rosgraph_msgs/Clock`` (read from the CDR bytes at offset 4), else the
log time.

The node runs the wait-set loop every node runs (:class:`~kiro_hydraulic.nodes.waitloop.WaitLoop`), not an
executor: a SingleThreadedExecutor costs far more per message (see docs/recording.md for the numbers).
Its subscriptions are batch subscriptions (one handler call per topic and pass). It sweeps every queue
each ``take_period_s`` (5 ms) instead of waking per arrival: one wake-up per ~60 messages instead of
per ~9; the queues (1000 deep) hold 1 s. ``take_period_s`` = 0 wakes on every arrival instead. SIGINT/SIGTERM
stop the loop and close the bag properly (summary, indexes, statistics). The parameter services are
served from the same wait set (``ros2 param get /kiro_recorder bag_path``).

Reports: every ``diagnostics_period_s`` a ``kiro_recorder: recording`` status (received counts); when
it stops, after closing the bag, the status once more with the message ``topics.TIMING_FINAL`` and
under ``summary`` a JSON object with the counts, the sequence gaps and the real-time settings granted
(``kiro run`` takes those settings from it; the counts it reports come from the bag's ``kiro_run_end``
record, written at the close), and a ``kiro_recorder counts`` line on stdout for a reader.
"""

from __future__ import annotations

import contextlib
import json
import signal
import struct
import sys
import time
from bisect import bisect_right

import rclpy
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from kiro_hydraulic import rt
from kiro_hydraulic import topics as T
from kiro_hydraulic.bag import BagWriter, msgdefs, qos_policies, qos_yaml
from kiro_hydraulic.config import ConfigError, trusted_writers
from kiro_hydraulic.nodes.log import NodeLog
from kiro_hydraulic.nodes.params import declare_config
from kiro_hydraulic.nodes.qos import publisher_qos
from kiro_hydraulic.nodes.waitloop import WaitLoop
from kiro_hydraulic.nodes.writers import WriterTrust, discovered_writers

METADATA_NAME = T.RUN_METADATA
END_NAME = T.RUN_END_METADATA
ROBOT_DESCRIPTION_QOS = T.LATCHED_QOS
RECORD_DEPTH = 1000
"""Subscription history depth: a reliable writer is never made to overwrite what we have not taken."""

WAIT_TIMEOUT_NS = 50_000_000
"""Longest blocking wait [ns]; bounds the reaction time to SIGINT/SIGTERM."""

FINAL_ACK_S = 2.0
"""[s] The longest the recorder waits at exit for its readers to acknowledge its final status."""

TAKE_PERIOD_S = 0.005
"""Wall clock: the queues are drained this often (5 ms = 5 messages per 1 kHz topic of the 1000-deep queues)."""

OWN_PARAMETERS = {"bag_path": "", "topics": [""], "run_metadata_json": "", "diagnostics_period_s": 1.0,
                  "flush_period_s": 0.5, "discovery_timeout_s": 5.0, "writer_backend": "chunk",
                  "take_period_s": TAKE_PERIOD_S,
                  # > 0: real-time priority (kiro_hydraulic/rt.py; kiro run: rt.priority_recorder)
                  "rt_priority": 0, "rt_policy": "fifo", "rt_lock_memory": False, "rt_guard_ms": 100.0}
"""The recorder's parameters besides the schema, with their defaults."""

CLOCK_HISTORY = 256
"""/clock messages kept to map reception times to sim time (256 ms at 1 kHz, > any sweep)."""

_STAMP = struct.Struct("<iI")
_STAMPED = frozenset({msgdefs.JOINT_STATE, msgdefs.WRENCH_STAMPED, msgdefs.POSE_STAMPED,
                      msgdefs.DIAGNOSTIC_ARRAY, msgdefs.CLOCK, "std_msgs/msg/Header"})


def parse_qos(text: str) -> tuple[QoSProfile, str]:
    """``"reliable, volatile, keep_last 10"`` (the topic table's form) -> (profile, offered-QoS YAML)."""
    reliability, durability, history, depth = qos_policies(text)
    profile = QoSProfile(
        reliability=ReliabilityPolicy.RELIABLE if reliability == "reliable" else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if durability == "transient_local"
                    else DurabilityPolicy.VOLATILE),
        history=HistoryPolicy.KEEP_LAST if history == "keep_last" else HistoryPolicy.KEEP_ALL,
        depth=depth)
    return profile, qos_yaml(reliability, durability, history, depth)


def table_entries() -> dict[str, tuple[str, str]]:
    """Topic name -> (schema name, QoS text) for every topic the graph knows."""
    entries = {t.name: (t.schema, t.qos) for t in T.TOPICS}
    entries[T.ROBOT_DESCRIPTION] = (msgdefs.STRING, ROBOT_DESCRIPTION_QOS)
    return entries


def metadata_record(text: str) -> dict[str, str] | None:
    """``run_metadata_json`` -> string key/values (None when empty).

    Raises:
        ValueError: not a JSON object.
    """
    if not text.strip():
        return None
    data = json.loads(text)
    if not isinstance(data, dict):
        raise ValueError("run_metadata_json must be a JSON object")
    return {str(k): v if isinstance(v, str) else json.dumps(v) for k, v in data.items()}


FOREIGN_SUFFIX = "/foreign"
"""Samples of a writer the graph's nodes refuse (nodes/writers.py) go to the topic ``<topic>/foreign`` of the bag."""


class _Channel:
    __slots__ = ("topic", "schema", "sub", "channel_id", "count", "stamped", "last_seq", "gaps", "offered", "foreign")

    def __init__(self, schema: str):
        self.topic, self.schema, self.sub, self.channel_id = "", schema, None, -1
        self.count = 0
        self.stamped = schema in _STAMPED
        self.last_seq = None
        self.gaps = 0
        self.offered = ""
        self.foreign: _Channel | None = None  # where its foreign writers' samples go (made at the first one)


class Recorder:
    """Batch subscriptions on a :class:`WaitLoop` + BagWriter (5 ms sweeps, or wake-ups per arrival) on one node.

    Args:
        node: the node the subscriptions are created on (its clock gives log times).
        bag_path: output file.
        topics: names to record ([] = the whole topic table).
        metadata: the ``kiro_run`` record, or None.
        discovery_timeout_s: how long to wait for the type of a topic not in the table [s].
        flush_period_s: a chunk is closed at least this often [s].
        writer_backend: :class:`~kiro_hydraulic.bag.BagWriter` backend (``chunk`` or ``mcap``).
        take_period_s: the queues are drained this often [s]; 0 = wake on every arrival.
        trusted: ``config.trusted_writers`` of the graph being recorded, or None: then every sample of a topic is
            written to it. Given, a graph topic's samples are written to it only from the writers the graph's
            nodes trust (nodes/writers.py), the others to ``<topic>/foreign``: a bag's summary is that of the
            samples the graph used, and a foreign writer's are kept for forensics.
    """

    def __init__(self, node: Node, bag_path: str, topics: list[str], metadata: dict[str, str] | None = None,
                 discovery_timeout_s: float = 5.0, flush_period_s: float = 0.5, writer_backend: str = "chunk",
                 take_period_s: float = TAKE_PERIOD_S, trusted: dict[str, tuple[str, ...]] | None = None):
        self.node = node
        self.log = NodeLog(node)
        table = table_entries()
        wanted = list(topics) or [t.name for t in T.TOPICS]
        trusted_topics = set(trusted or ())
        unknown = [t for t in wanted if t not in table and t.lstrip("/") not in table]
        discovered = self._discover(unknown, discovery_timeout_s) if unknown else {}
        self.writer = BagWriter(bag_path, backend=writer_backend)
        if metadata:
            self.writer.add_metadata(METADATA_NAME, metadata)
        self.loop = WaitLoop(node)  # the parameter services and rclpy's /clock (use_sim_time) are in it too
        if trusted is not None:
            self.loop.writers = WriterTrust(node.get_name(), node.get_namespace(),
                                            lambda topic: discovered_writers(node, topic), trusted,
                                            lambda _topic, _what: None, self._log_status)
        self._pending: list[tuple[_Channel, list]] = []  # (channel, [(bytes, info)]) taken in this pass
        self.channels: list[_Channel] = []
        for name in wanted:
            schema, qos_text = table.get(name) or table.get(name.lstrip("/")) or discovered[name]
            profile, offered = parse_qos(qos_text)
            profile.depth = max(profile.depth, RECORD_DEPTH)
            if profile.history == HistoryPolicy.KEEP_LAST and profile.reliability == ReliabilityPolicy.BEST_EFFORT:
                profile.depth = RECORD_DEPTH
            c = _Channel(schema)
            table_topic = name.lstrip("/") if name.lstrip("/") in trusted_topics else None
            if trusted is not None and table_topic is not None:
                c.sub = self.loop.subscribe(name, schema, lambda batch, c=c, t=table_topic: self._split(c, t, batch),
                                            profile, batch=True, with_gid=True)
            else:
                c.sub = self.loop.subscribe(name, schema, lambda batch, c=c: self._pending.append((c, batch)), profile,
                                            batch=True)
            c.topic, c.channel_id = c.sub.topic_name, self.writer.add_topic(c.sub.topic_name, schema, offered)
            c.offered = offered
            self.channels.append(c)
        self._sim_time = node.get_parameter("use_sim_time").value
        self._clock = node.get_clock()
        self.flush_period_s = flush_period_s
        self.take_period_s = take_period_s
        self._sweeping = take_period_s > 0
        self._clock_recv: list[int] = []  # reception times [ns, system clock] of the /clock messages taken
        self._clock_sim: list[int] = []  # ... and their sim times [ns]
        if self._sweeping and self._sim_time:  # after the channels: a sweep takes it after their messages
            self.loop.subscribe(T.CLOCK, msgdefs.CLOCK, self._clock_history,
                                QoSProfile(depth=RECORD_DEPTH, reliability=ReliabilityPolicy.BEST_EFFORT), batch=True)
        self._next_sweep = time.monotonic()
        self._last_flush = time.monotonic()
        self.closed = False

    def _split(self, c: _Channel, topic: str, batch: list) -> None:
        """A batch of a graph topic: the trusted writers' samples to ``c``, the others to its foreign channel; the
        samples of a writer not named yet wait (nodes/writers.py) and are written to ``c`` when it is named
        trusted, to the foreign channel when it is named foreign or not named in time (nothing is lost)."""
        admit = self.loop.writers.admit
        ours, theirs = [], []
        for got in batch:
            verdict = admit(topic, got, lambda g, c=c: self._pending.append((c, [g])),
                            lambda g, c=c: self._pending.append((self._foreign(c), [g])))
            if verdict:
                ours.append(got)
            elif verdict is False:
                theirs.append(got)
        if ours:
            self._pending.append((c, ours))
        if theirs:
            self._pending.append((self._foreign(c), theirs))

    def _foreign(self, c: _Channel) -> _Channel:
        """``c``'s channel ``<topic>/foreign`` in the bag (made at its first sample)."""
        if c.foreign is None:
            c.foreign = _Channel(c.schema)
            c.foreign.topic = c.topic + FOREIGN_SUFFIX
            c.foreign.channel_id = self.writer.add_topic(c.foreign.topic, c.schema, c.offered)
            self.channels.append(c.foreign)
        return c.foreign

    def _log_status(self, level: int, _name: str, message: str, _values) -> None:
        (self.log.warning if level else self.log.info)(message)

    def _discover(self, names: list[str], timeout_s: float) -> dict[str, tuple[str, str]]:
        """Types of topics not in the table, from the ROS graph (waits up to ``timeout_s``)."""
        found: dict[str, tuple[str, str]] = {}
        deadline = time.monotonic() + timeout_s
        resolved = {n: self.node.resolve_topic_name(n) for n in names}
        while True:
            graph = dict(self.node.get_topic_names_and_types())
            for name, full in resolved.items():
                if name not in found and graph.get(full):
                    found[name] = (graph[full][0], "reliable, volatile, keep_last 10")
            if len(found) == len(names) or time.monotonic() > deadline:
                break
            time.sleep(0.05)
        missing = [n for n in names if n not in found]
        if missing:
            raise ValueError(f"no type known for topic(s) {missing}: not in the topic table and not discovered "
                             f"within {timeout_s} s")
        return found

    def spin_once(self, timeout_ns: int = WAIT_TIMEOUT_NS) -> int:
        """Take what has arrived and write it; return the messages written.

        With ``take_period_s`` > 0: sleep until the next sweep (at most ``timeout_ns``), take every queue;
        when nothing had arrived, block on the wait set (up to ``timeout_ns``) and take every queue again.
        Otherwise: wait up to ``timeout_ns`` for data, then take what is ready. The services and rclpy's
        /clock are served in the same passes.
        """
        timeout_s = timeout_ns * 1e-9
        if self._sweeping:
            delay = self._next_sweep - time.monotonic()
            if delay > 0 and timeout_ns > 0:
                time.sleep(min(delay, timeout_s))
            self._next_sweep = max(self._next_sweep + self.take_period_s, time.monotonic())
            self.loop.spin_once(0, take_all=True)
            written = self._write_pending()
            if not written and timeout_ns > 0:
                self.loop.spin_once(timeout_s, take_all=True)
                written = self._write_pending()
        else:
            self.loop.spin_once(timeout_s)
            written = self._write_pending()
        if time.monotonic() - self._last_flush >= self.flush_period_s:
            self.writer.flush()
            self._last_flush = time.monotonic()
        return written

    def _clock_history(self, batch: list) -> None:
        """The /clock messages of one sweep -> (reception time, sim time) history.

        Its own subscription, 1000 deep: the time source's keeps only the newest message, and a
        sweep every 5 ms would see one /clock in five."""
        recv, sims = self._clock_recv, self._clock_sim
        for data, info in batch:
            if info["received_timestamp"] and len(data) >= 12:
                sec, nsec = _STAMP.unpack_from(data, 4)
                recv.append(info["received_timestamp"])
                sims.append(sec * 1_000_000_000 + nsec)
        if len(recv) > 2 * CLOCK_HISTORY:
            del recv[:-CLOCK_HISTORY], sims[:-CLOCK_HISTORY]

    def _write_pending(self) -> int:
        """Write what the last pass took. Log time: on the wall clock the middleware's reception time; with sim
        time the sim time of the newest /clock received before the message (what the node clock read at its
        reception; sweeps), or the node clock after the pass (wake-ups: rclpy's /clock is taken first)."""
        pending, self._pending = self._pending, []
        if not pending:
            return 0
        written = 0
        if not self._sim_time:
            for c, batch in pending:
                written += self._write_batch(c, batch, [info["received_timestamp"] or time.time_ns()
                                                        for _, info in batch])
            return written
        fallback = self._clock.now().nanoseconds
        if not self._sweeping:
            for c, batch in pending:
                written += self._write_batch(c, batch, [fallback] * len(batch))
            return written
        recv, sims = self._clock_recv, self._clock_sim
        for c, batch in pending:
            log_times = []
            for _, info in batch:
                r = info["received_timestamp"]
                i = bisect_right(recv, r) - 1 if r else -1
                log_times.append(sims[i] if i >= 0 else (sims[0] if r and sims else fallback))
            written += self._write_batch(c, batch, log_times)
        return written

    def _write_batch(self, c, batch: list, log_times: list[int]) -> int:
        """Write the taken ``batch`` [(data, info)] of channel ``c`` at ``log_times`` [ns]; publish time =
        the header stamp of stamped types, else the log time. Counts messages and publisher sequence gaps."""
        write, unpack = self.writer.write, _STAMP.unpack_from
        channel_id, stamped = c.channel_id, c.stamped
        last_seq, gaps = c.last_seq, 0
        for (data, info), log_ns in zip(batch, log_times, strict=True):
            if stamped and len(data) >= 12:
                sec, nsec = unpack(data, 4)
                # a negative stamp (a foreign or damaged message) is no MCAP time: the log time stands in
                write(channel_id, log_ns, data, sec * 1_000_000_000 + nsec if sec >= 0 else log_ns)
            else:
                write(channel_id, log_ns, data, log_ns)
            seq = info["publication_sequence_number"]
            if seq is not None:
                if last_seq is not None and seq > last_seq + 1:
                    gaps += seq - last_seq - 1
                last_seq = seq
        c.last_seq, c.gaps, c.count = last_seq, c.gaps + gaps, c.count + len(batch)
        return len(batch)

    def counts(self) -> dict[str, int]:
        """Messages received (= written) per recorded topic."""
        return {c.topic: c.count for c in self.channels}

    def gaps(self) -> dict[str, int]:
        """Publisher sequence-number gaps per topic: messages lost before reaching us (exact with one
        publisher per topic; several publishers on one topic interleave sequences and can inflate it)."""
        return {c.topic: c.gaps for c in self.channels}

    def close(self) -> None:
        """Take what is still queued, then close the bag (idempotent)."""
        if self.closed:
            return
        try:
            while self.spin_once(0):
                pass
        finally:
            self.closed = True
            try:
                self.writer.add_metadata(END_NAME, T.end_record(True, "recorder closed cleanly", "recorder",
                                                                counts=self.counts(), gaps=self.gaps()))
            finally:
                self.writer.close()
                self.loop.close()


class _Stop:
    """SIGINT/SIGTERM flag (checked by the loop at least every WAIT_TIMEOUT_NS)."""

    def __init__(self):
        self.requested = False
        self.signal = None

    def __call__(self, signum, _frame):
        self.requested = True
        self.signal = signum


def recording_status(name: str, recorder: Recorder, final: dict | None = None):
    """The ``<name>: recording`` status (counts per topic, sequence gaps if any); ``final`` (the recorder's
    closing summary) makes it the ``topics.TIMING_FINAL`` status, with that summary as JSON under ``summary``."""
    counts, gaps = recorder.counts(), recorder.gaps()
    values = [(t, str(n)) for t, n in counts.items()] + [(f"gaps {t}", str(n)) for t, n in gaps.items() if n]
    if final is not None:
        values.append(("summary", json.dumps(final)))
    message = T.TIMING_FINAL if final is not None else f"{sum(counts.values())} messages recorded"
    return (1 if any(gaps.values()) else 0, f"{name}: recording", message, "kiro", values)


def main(args: list[str] | None = None) -> int:
    rt.block_guard_signal()  # before rclpy starts the middleware's threads: they inherit the mask
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = _Stop()
    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    node = Node("kiro_recorder")
    log = NodeLog(node)
    for name, default in OWN_PARAMETERS.items():
        node.declare_parameter(name, default)
    p = {name: node.get_parameter(name).value for name in OWN_PARAMETERS}
    try:
        if not p["bag_path"]:
            raise ValueError("parameter 'bag_path' is required (-p bag_path:=run.mcap)")
        metadata = metadata_record(p["run_metadata_json"])
        trusted = None
        if metadata is None:  # a graph's run: its parameters say what it is and whom its nodes trust
            cfg = declare_config(node, own=tuple(OWN_PARAMETERS))
            metadata = T.run_metadata(cfg, cfg["controller.variant"])
            trusted = trusted_writers(cfg["graph.trusted_writers"])
        topics = [t for t in p["topics"] if t]
        recorder = Recorder(node, p["bag_path"], topics, metadata, p["discovery_timeout_s"], p["flush_period_s"],
                            p["writer_backend"], p["take_period_s"], trusted)
    except (ValueError, OSError, ConfigError) as err:
        print(f"kiro_recorder: {err}", file=sys.stderr)
        node.destroy_node()
        rclpy.try_shutdown()
        return 2
    diag_pub = node.create_publisher(msgdefs.message_class(msgdefs.DIAGNOSTIC_ARRAY), T.DIAGNOSTICS,
                                     publisher_qos(T.DIAGNOSTICS))

    def report(final: dict | None = None) -> None:
        diag_pub.publish(T.ENCODE[T.DIAGNOSTICS](node.get_clock().now().nanoseconds,
                                                 [recording_status(node.get_name(), recorder, final)]))

    log.info(f"recording {len(recorder.channels)} topics to {p['bag_path']}")
    granted = _realtime(node)
    rt.freeze_heap()
    next_diag = time.monotonic() + p["diagnostics_period_s"]
    try:
        while not stop.requested and rclpy.ok():
            recorder.spin_once()
            if p["diagnostics_period_s"] > 0 and time.monotonic() >= next_diag:
                report()
                next_diag += p["diagnostics_period_s"]
    finally:
        rt.release()
        recorder.close()
        counts = recorder.counts()
        log.info(f"closed {p['bag_path']}: {sum(counts.values())} messages; "
                 + ", ".join(f"{t}={n}" for t, n in counts.items()))
        closing = {"node": node.get_name(), "counts": counts, "gaps": recorder.gaps(), "rt": granted.summary()}
        with contextlib.suppress(Exception):  # the context may already be gone
            report(closing)
            diag_pub.wait_for_all_acked(Duration(seconds=FINAL_ACK_S))
        print("kiro_recorder counts " + json.dumps(closing), flush=True)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _realtime(node: Node) -> rt.Granted:
    """The real-time settings of the parameters rt_* (none at rt_priority 0); a refusal is logged (WARN)."""
    prio = int(node.get_parameter("rt_priority").value)
    want = {} if prio <= 0 else {"policy": node.get_parameter("rt_policy").value, "priority": prio, "cpus": None,
                                 "lock_memory": bool(node.get_parameter("rt_lock_memory").value),
                                 "guard_ms": float(node.get_parameter("rt_guard_ms").value)}
    granted = rt.apply(want)
    level, _name, message, *_ = rt.status(node.get_name(), granted)
    log = NodeLog(node)
    (log.warning if level else log.info)(f"realtime: {message}")
    return granted


if __name__ == "__main__":
    sys.exit(main())
