"""Writer trust: a node takes an input sample only from the DDS writer the topic table names for it.

Every graph input (joint_states, chamber_pressures, wrench, joint_states_estimated, valve_command,
joint_reference, valves_enabled) has one publisher node in the topic table (topics.py). A node reads it
with the sender's GID (nodes/rcl_take.py) and asks :class:`WriterTrust` what the writer is:

* **trusted**: a writer of the table's publisher node, in this node's namespace, of the *instance* of that
  node this node adopted. The instance is the node's DDS participant (the first 12 bytes of the GID, its
  GUID prefix): the first one seen is adopted. A writer of a node of the same name in another participant
  (a second ``ros2 run kiro_plant`` on the domain) is **foreign** while the adopted instance is alive;
  when the adopted one has sent nothing on any input for :data:`SILENT_S` (it died: a restart), the new one
  is adopted and that is reported (WARN). Trust by name alone would take both plants' samples.
  Nodes named in ``graph.trusted_writers`` (NODE or TOPIC:NODE, closed by default) are trusted too, any
  instance: a user's own sensor driver, a bag replayed into the graph.
* **foreign**: any other writer. Its samples are never used: counted (``<topic>: foreign publisher``
  on ``<node>: inputs``) and reported once per topic and writer, naming the writer's node: ERROR
  ``<node>: input integrity`` (valve_command: ``kiro_plant: command integrity``). The recorder keeps them
  apart (nodes/recorder_node.py), so a bag's summary reads the trusted samples only.
* **unknown**: discovery has not named the writer's node yet (rmw's graph cache learns node names from
  the participant's announcements, which can come after the first data). The sample is parked, not
  dropped: a lockstep period must not stall on the order in which discovery arrives. The parked
  samples are looked at again every :data:`REFRESH_S`, in order, and delivered once their writer is
  trusted; after :data:`PARK_S` unnamed they are dropped, counted ``<topic>: unverified publisher``. A
  reader that keeps what it does not use (the recorder) passes ``refuse``: a parked sample whose writer turns
  out foreign, or that expires unnamed, goes there rather than nowhere.

Out of scope, and why: ``/clock`` is read by rclpy's own time source (deserialised, no GID; a second
clock writer is a misconfiguration the stamp checks of runtime/inputs.py bound: a stamp more than
``graph.stamp_tolerance_s`` ahead of both the clock and the newest input is dropped); ``/diagnostics``
has many writers by design (every node, kiro run, a user's tools) and carries reports, not inputs of a
law; the plant reads it only before period 0, for the start-up handshake.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable

from kiro_hydraulic import topics as T

REFRESH_S = 0.005
"""[s, wall] Shortest interval between two discovery look-ups of one topic for a writer not yet named."""
PARK_S = 1.0
"""[s, wall] The longest a sample of a writer discovery has not named waits for its name."""
PARK_MAX = 4000
"""Samples parked at most (a flood of an unnamed writer must not grow without bound): the oldest go first."""
LOCKSTEP_HOLD_S = 0.2
"""[s, wall] Lockstep: the longest a sample of a writer discovery has not named holds the trusted ones behind it."""
SILENT_S = 0.5
"""[s, wall] An adopted publisher instance silent this long on every input may be replaced by a new one."""
UNKNOWN_NODE = "_NODE_NAME_UNKNOWN_"
"""rmw's node name for an endpoint whose participant has not announced its nodes yet."""

Lookup = Callable[[str], list[tuple[bytes, str]]]
"""topic -> [(writer GID, fully qualified node name)] of every writer discovery lists on it."""


def discovered_writers(node, topic: str) -> list[tuple[bytes, str]]:
    """:data:`Lookup` on an rclpy ``node``: every writer discovery lists on ``topic`` (resolved in the node's
    namespace), as (GID, fully qualified node name)."""
    infos = node.get_publishers_info_by_topic(node.resolve_topic_name(topic))
    return [(bytes(i.endpoint_gid), f"{i.node_namespace.rstrip('/')}/{i.node_name}") for i in infos]


def full_name(namespace: str, name: str) -> str:
    """``("/", "kiro_plant")`` -> "/kiro_plant"; an absolute ``name`` stays as it is."""
    return name if name.startswith("/") else f"{namespace.rstrip('/')}/{name}"


class WriterTrust:
    """Who may write each input of one node (see the module docstring).

    Args:
        owner: the node's name (its statuses are ``<owner>: input integrity``).
        namespace: the node's namespace (the table's publishers and relative trusted names are in it).
        lookup: discovery, :data:`Lookup`.
        allowed: topic -> extra trusted node names (``config.trusted_writers``).
        note: ``note(topic, what)`` counts an input event (``InputGuard.note``).
        report: ``report(level, name, message, values)`` publishes one status (and logs it).
        hold_s: how long a parked sample keeps the trusted samples that arrive after it waiting behind it [s]:
            lockstep :data:`LOCKSTEP_HOLD_S`, so parking never reorders one period's inputs across topics (an
            estimate taken before the joint_states it was made from read as "stamp ahead" in a restarted
            controller, and the period waited for it); realtime 0 (the newest trusted sample never waits).
    """

    def __init__(self, owner: str, namespace: str, lookup: Lookup, allowed: dict[str, tuple[str, ...]],
                 note: Callable[[str, str], None], report: Callable[[int, str, str, list], None],
                 hold_s: float = 0.0):
        self.owner = owner
        self.lookup = lookup
        self.note = note
        self.report = report
        self.hold_s = hold_s  # how long an unnamed writer's sample holds the trusted ones behind it [s]
        self.publisher = {t: full_name(namespace, T.BY_NAME[t].publisher) for t in allowed}
        self.allowed = {t: frozenset(full_name(namespace, n) for n in names) for t, names in allowed.items()}
        self.known: dict[bytes, str | None] = {}  # GID -> the instance key it belongs to (None: foreign)
        self.instance: dict[str, bytes] = {}  # publisher node name -> the adopted participant (GUID prefix)
        self.heard: dict[str, float] = {}  # instance key -> when it last sent a sample [monotonic s]
        self.names: dict[bytes, str] = {}  # GID -> its node's name, as discovery listed it
        self.second: dict[bytes, float] = {}  # writers of another instance of a publisher -> when last asked
        self.reported: set[bytes] = set()  # foreign GIDs whose first sample was reported
        self.parked: deque = deque()  # (deadline, topic, got, deliver, arrival time, refuse), in arrival order
        self._next_lookup: dict[str, float] = {}

    # --- the verdict ---------------------------------------------------------------------------------
    def admit(self, topic: str, got, deliver: Callable, refuse: Callable | None = None) -> bool | None:
        """True: use ``got`` = (bytes, info with ``publisher_gid``) now. False: its writer is foreign (counted).
        None: parked (``deliver(got)`` runs when its writer is named trusted, :meth:`retry`; ``refuse(got)``, if
        given, when it is named foreign or expires unnamed)."""
        now = time.monotonic()
        held = bool(self.parked) and now < self.parked[0][4] + self.hold_s  # a trusted one waits behind it too
        verdict = self._verdict(topic, got[1]["publisher_gid"], now, count=not held)
        if verdict is False or (verdict and not held):
            return verdict
        if len(self.parked) >= PARK_MAX:
            self._expire(self.parked.popleft())
        self.parked.append((now + PARK_S, topic, got, deliver, now, refuse))
        return None

    def _verdict(self, topic: str, gid: bytes, now: float, count: bool = True) -> bool | None:
        """True: a trusted writer (its instance heard now, if ``count``); False: a foreign one (its sample counted);
        None: not named yet."""
        key = self.known.get(gid, False)
        if key is False:
            key = self._classify(topic, gid, now)
        if key is None and gid in self.second and self._readopt(topic, gid, now):
            key = self.known[gid]
        if key:
            if count:
                self.heard[key] = now
            return True
        if key is None:
            self._refused(topic, gid)
            return False
        return None

    def _classify(self, topic: str, gid: bytes, now: float):
        """The writer's instance key (trusted), None (foreign), or "" (not named yet); remembered once decided.

        One look-up decides every writer it lists whose verdict needs no sample of its own (all but a publisher
        instance not adopted yet: the first to send is adopted, whatever the order of discovery's list)."""
        if now < self._next_lookup.get(topic, 0.0):
            return ""
        self._next_lookup[topic] = now + REFRESH_S
        listed = {g: n for g, n in self.lookup(topic) if not n.rsplit("/", 1)[-1].startswith(UNKNOWN_NODE)}
        for g, name in listed.items():
            if g == gid or g in self.known:
                continue
            if name in self.allowed.get(topic, ()):
                self.known[g] = f"{name}@{g[:12].hex()}"
            elif name != self.publisher.get(topic):
                self.known[g] = None
                self.names[g] = name
            elif self.instance.get(name) == g[:12]:
                self.known[g] = f"{name}@{g[:12].hex()}"
        name = listed.get(gid)
        if name is None:
            return ""
        if name in self.allowed.get(topic, ()):
            key = f"{name}@{gid[:12].hex()}"
        elif name == self.publisher.get(topic):
            key = self._instance(topic, name, gid[:12], now)
            if key is None:  # another instance of the publisher: asked again once the adopted one falls silent
                self.second[gid] = now
        else:
            key = None
        self.known[gid] = key
        self.names[gid] = name
        return key

    def _readopt(self, topic: str, gid: bytes, now: float) -> bool:
        """A second instance's writer, at most every ``SILENT_S / 5``: adopted if the adopted instance is silent."""
        if now - self.second[gid] < SILENT_S / 5:
            return False
        self.second[gid] = now
        key = self._instance(topic, self.names[gid], gid[:12], now)
        if key is None:
            return False
        del self.second[gid]
        self.known[gid] = key
        self.reported.discard(gid)
        return True

    def _instance(self, topic: str, name: str, prefix: bytes, now: float) -> str | None:
        """The adopted instance of publisher ``name`` if ``prefix`` is it, or replaces a silent one; else None."""
        adopted = self.instance.get(name)
        key = f"{name}@{prefix.hex()}"
        if adopted is None or adopted == prefix:
            self.instance[name] = prefix
            return key
        old = f"{name}@{adopted.hex()}"
        silent = now - self.heard.get(old, -float("inf"))
        if silent < SILENT_S:
            return None
        self.instance[name] = prefix
        for g, k in self.known.items():  # the old instance's writers: a second instance now (it was taken for dead)
            if k == old:
                self.known[g] = None
                self.second[g] = now
        self.report(1, self.status_name(topic), f"{name} restarted: its new instance is trusted (the old one sent "
                    f"nothing for {silent:.2f} s)", [("node", name), ("participant", prefix.hex())])
        return key

    def _refused(self, topic: str, gid: bytes) -> None:
        """A sample of a foreign writer: counted; its first one is reported (a writer that never sends is not)."""
        self.note(topic, "foreign publisher")
        if gid in self.reported:
            return
        self.reported.add(gid)
        name = self.names.get(gid, "?")
        what = f"a second {name} (another process)" if name == self.publisher.get(topic) else name
        also = " and graph.trusted_writers'" if self.allowed.get(topic) else ""
        msg = (f"foreign {topic} publisher {what} (gid {gid.hex()}): its samples are never used; "
               f"only {self.publisher.get(topic)}'s{also}")
        self.report(2, self.status_name(topic), msg, [("topic", topic), ("node", name), ("gid", gid.hex())])

    def status_name(self, topic: str) -> str:
        return f"{self.owner}: {'command' if topic == T.VALVE_COMMAND else 'input'} integrity"

    # --- parked samples ------------------------------------------------------------------------------
    def retry_in(self) -> float:
        """How soon [s] :meth:`retry` has work (inf: nothing parked)."""
        return REFRESH_S if self.parked else float("inf")

    def retry(self) -> None:
        """Look at the parked samples again, in order: deliver, refuse or (after ``PARK_S``) drop each. Within
        ``hold_s`` of its arrival a sample still unnamed holds every sample behind it (the order of arrival
        across topics is kept); past it, the others go on."""
        if not self.parked:
            return
        now = time.monotonic()
        keep: deque = deque()
        while self.parked:
            item = self.parked.popleft()
            deadline, topic, got, deliver, _arrived, refuse = item
            if keep and now < keep[0][4] + self.hold_s:  # an unnamed one ahead, within its hold
                keep.append(item)
                continue
            verdict = self._verdict(topic, got[1]["publisher_gid"], now)
            if verdict:
                deliver(got)
            elif verdict is False:
                if refuse is not None:
                    refuse(got)
            elif now >= deadline:
                self._expire(item)
            else:
                keep.append(item)
        self.parked = keep

    def _expire(self, item) -> None:
        """A parked sample dropped unnamed (its deadline passed, or the park is full): counted, and refused."""
        _deadline, topic, got, _deliver, _arrived, refuse = item
        self.note(topic, "unverified publisher")
        if refuse is not None:
            refuse(got)
