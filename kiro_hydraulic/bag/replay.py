"""Replay an MCAP bag onto ROS topics (``kiro replay``), like ``ros2 bag play``.

Messages are published as the serialized bytes stored in the bag (no decode/encode), each on its
topic (after ``remap``) with the QoS of the channel's first ``offered_qos_profiles`` entry, in
log-time order, at ``t_wall = t0 + (log_time - start) / rate``.

``clock=True`` publishes ``/clock`` (rosgraph_msgs/Clock) with the bag's log time every time the
log time advances, just before the messages of that time, so ``use_sim_time`` nodes run on the
bag's time (for a 1 kHz bag: a 1 kHz clock, like the plant's lockstep clock). The bag's own
``/clock`` channel is then not replayed. With ``loop`` the bag time jumps back at every restart.

Deviations of the actual publish instant from the schedule are kept per message [ns] (see
:class:`PlayStats`); they are what ``bench/bench_replay.py`` reports.
"""

from __future__ import annotations

import re
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from mcap.reader import make_reader

from .check import OK, TRUNCATED, BagError, check
from .msgdefs import CLOCK, message_class

CLOCK_TOPIC = "/clock"
PRELOAD_MAX_BYTES = 256 * 1024 * 1024
"""Bags up to this size are read into memory before playing: decompressing a chunk while playing would
delay the messages behind it by ~10 ms. Larger bags are streamed (timing then less accurate)."""


def _norm(topic: str) -> str:
    return topic if topic.startswith("/") else "/" + topic


@dataclass
class BagInfo:
    """Channels of a bag: topic -> (schema name, offered QoS YAML or '')."""

    path: Path
    topics: dict[str, tuple[str, str]]
    start_ns: int
    end_ns: int


def open_bag(path: str | Path) -> BagInfo:
    """Validate ``path`` for replay and list its channels.

    Raises:
        BagError: missing file, not MCAP, truncated (with the recover hint), or unreadable.
    """
    report = check(path)
    if report.status == TRUNCATED:
        raise BagError(f"{path}: truncated bag ({report.scan.messages} messages recoverable); "
                       f"run `kiro bag recover {path} OUT.mcap` and replay OUT.mcap")
    if report.status != OK:
        raise BagError(report.lines()[0])
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    topics = {}
    for ch in summary.channels.values():
        schema = summary.schemas.get(ch.schema_id)
        topics[ch.topic] = (schema.name if schema else "", ch.metadata.get("offered_qos_profiles", ""))
    st = summary.statistics
    return BagInfo(Path(path), topics, st.message_start_time, st.message_end_time)


def select_topics(info: BagInfo, topics: Iterable[str] | None, exclude: Iterable[str] | None) -> list[str]:
    """Bag topic names to play. Names match with or without the leading ``/``.

    Raises:
        BagError: a name in ``topics`` or ``exclude`` is not in the bag.
    """
    by_norm = {_norm(t): t for t in info.topics}
    names = {}
    for label, given in (("topic", topics), ("excluded topic", exclude)):
        for t in given or ():
            if _norm(t) not in by_norm:
                raise BagError(f"unknown {label} {t!r}; the bag has: {', '.join(sorted(info.topics))}")
        names[label] = {by_norm[_norm(t)] for t in given or ()}
    chosen = names["topic"] or set(info.topics)
    return sorted(chosen - names["excluded topic"])


_TOPIC_NAME = re.compile(r"^(~/|/)?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z0-9_]+)*$")


def parse_remaps(remaps: Iterable[str] | None) -> dict[str, str]:
    """``["a:=b", ...]`` -> ``{"/a": "b"}`` (keys normalised to a leading ``/``).

    Raises:
        BagError: a remap without ``:=``.
    """
    out = {}
    for r in remaps or ():
        src, sep, dst = r.partition(":=")
        if not sep or not src or not dst:
            raise BagError(f"bad remap {r!r}; expected --remap FROM:=TO")
        for name in (src, dst):
            if not _TOPIC_NAME.match(name) or "//" in name or name.endswith("/"):
                raise BagError(f"bad remap {r!r} (--remap FROM:=TO): {name!r} is not a valid ROS topic name "
                               "(letters, digits, _ and /; not starting with a digit)")
        out[_norm(src)] = dst
    return out


def qos_from_yaml(text: str):
    """The first profile of an ``offered_qos_profiles`` YAML text as an rclpy QoSProfile (default: reliable,
    volatile, keep_last 10)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    try:
        profiles = yaml.safe_load(text) if text else None
    except yaml.YAMLError:
        profiles = None
    p = profiles[0] if isinstance(profiles, list) and profiles and isinstance(profiles[0], dict) else {}
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL if p.get("history") == "keep_all" else HistoryPolicy.KEEP_LAST,
        depth=max(int(p.get("depth", 10) or 10), 1),
        reliability=(ReliabilityPolicy.BEST_EFFORT if p.get("reliability") == "best_effort"
                     else ReliabilityPolicy.RELIABLE),
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if p.get("durability") == "transient_local"
                    else DurabilityPolicy.VOLATILE))


@dataclass
class PlayStats:
    """Per-topic published counts and schedule deviations [ns] (actual - scheduled, ≥ 0 when late)."""

    counts: dict[str, int] = field(default_factory=dict)
    deviations_ns: list[int] = field(default_factory=list)
    clock_published: int = 0
    wall_s: float = 0.0

    def percentile_ms(self, q: float) -> float | None:
        if not self.deviations_ns:
            return None
        d = sorted(abs(x) for x in self.deviations_ns)
        return d[min(len(d) - 1, int(q / 100 * len(d)))] * 1e-6


class Player:
    """Publishers for a bag's topics on ``node`` and the timed play loop.

    Args:
        node: an rclpy node (the caller owns init/shutdown).
        info: from :func:`open_bag`.
        topics: bag topic names to play (from :func:`select_topics`).
        remaps: from :func:`parse_remaps`.
        clock: publish /clock from the bag's time (see the module doc).
    """

    def __init__(self, node, info: BagInfo, topics: list[str], remaps: dict[str, str] | None = None,
                 clock: bool = False):
        from rclpy.qos import QoSProfile, ReliabilityPolicy


        self.node, self.info, self.clock = node, info, clock
        remaps = remaps or {}
        if clock:
            topics = [t for t in topics if _norm(t) != CLOCK_TOPIC]
        self.topics = topics
        self.publishers = {}
        for t in topics:
            schema, qos = info.topics[t]
            try:
                cls = message_class(schema)
            except (ImportError, AttributeError, ValueError) as err:
                raise BagError(f"topic {t!r}: message type {schema!r} not installed ({err})") from None
            try:
                self.publishers[t] = node.create_publisher(cls, remaps.get(_norm(t), t), qos_from_yaml(qos))
            except Exception as err:  # rclpy's invalid-name exceptions (a name the remap check let through)
                raise BagError(f"topic {remaps.get(_norm(t), t)!r}: cannot publish: {err}".splitlines()[0]) from None
        self.clock_pub = None
        if clock:
            cls = message_class(CLOCK)
            self.clock_pub = node.create_publisher(cls, remaps.get(CLOCK_TOPIC, CLOCK_TOPIC),
                                                   QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))

    def wait_for_subscribers(self, timeout_s: float, total: int | None = None) -> bool:
        """Wait until every publisher has a matched subscription and, if ``total`` is given, the
        data topics (not /clock) have at least ``total`` subscriptions together. False on timeout."""
        deadline = time.monotonic() + timeout_s
        pubs = list(self.publishers.values())
        every = pubs + ([self.clock_pub] if self.clock_pub else [])
        while time.monotonic() < deadline:
            if all(p.get_subscription_count() > 0 for p in every) and \
                    sum(p.get_subscription_count() for p in pubs) >= (total or 0):
                return True
            time.sleep(0.02)
        return False

    def play(self, rate: float = 1.0, start_offset_s: float = 0.0, loop: bool = False,
             should_stop=lambda: False) -> PlayStats:
        """Publish the selected messages with their relative log-time spacing divided by ``rate``."""
        from kiro_hydraulic.bag.cdr import encode_clock

        if rate <= 0:
            raise BagError(f"--rate must be > 0, not {rate}")
        span_s = (self.info.end_ns - self.info.start_ns) * 1e-9
        if not 0 <= start_offset_s <= span_s:
            raise BagError(f"--start-offset {start_offset_s:g} s is outside the bag's {span_s:.3f} s")
        stats = PlayStats(counts={t: 0 for t in self.topics})
        start_ns = self.info.start_ns + int(round(start_offset_s * 1e9))
        wanted = set(self.topics)
        preload = self.info.path.stat().st_size <= PRELOAD_MAX_BYTES
        cached = list(self._messages(wanted, start_ns)) if preload else None
        t_begin = time.perf_counter()
        while True:
            t0 = time.perf_counter_ns()
            last_clock = None
            for log_time, topic, data in (cached if preload else self._messages(wanted, start_ns)):
                due = t0 + int((log_time - start_ns) / rate)
                delay = due - time.perf_counter_ns()
                if delay > 0:
                    time.sleep(delay * 1e-9)
                if should_stop():
                    stats.wall_s = time.perf_counter() - t_begin
                    return stats
                if self.clock_pub is not None and log_time != last_clock:
                    self.clock_pub.publish(encode_clock(log_time))
                    stats.clock_published += 1
                    last_clock = log_time
                self.publishers[topic].publish(data)
                stats.deviations_ns.append(time.perf_counter_ns() - due)
                stats.counts[topic] += 1
            if not loop or should_stop():
                break
        for p in self.publishers.values():
            p.wait_for_all_acked(_duration(2.0))
        stats.wall_s = time.perf_counter() - t_begin
        return stats


    def _messages(self, wanted: set[str], start_ns: int):
        """(log_time_ns, topic, data) of the selected topics from ``start_ns`` on, in log-time order."""
        with open(self.info.path, "rb") as f:
            for _schema, channel, msg in make_reader(f).iter_messages(topics=sorted(wanted), start_time=start_ns,
                                                                      log_time_order=True):
                if channel.topic in wanted:
                    yield msg.log_time, channel.topic, msg.data


def _duration(seconds: float):
    from rclpy.duration import Duration

    return Duration(nanoseconds=int(seconds * 1e9))
