"""Input checks of the nodes: malformed messages are dropped, counted and reported, never used.

Every raw message a node takes goes through one of the checkers below before any of its values
reaches the physics or a control law. A message is *malformed* when it cannot be decoded, a float
is NaN or ±Inf, an array has the wrong length, a JointState's names are not the six joints in
order (``model.arm.JOINT_NAMES``), or the stamp is negative / has nanosec ≥ 1e9. The checker raises
:class:`Malformed`; :class:`InputGuard` counts it per ``topic: reason``, logs a throttled warning
and publishes a WARN status ``<node>: inputs`` on /diagnostics (on the first drop, then at most
every ``graph.fault_report_period_s`` while the counts change, and once at the end of the run).

What a node does *instead* of the dropped message (docs/architecture.md, "Faults"):

* realtime: nothing: every loop acts on the newest *good* sample, and the staleness checks
  (controller: zero command; plant: valve watchdog) take over when good samples stop coming;
* lockstep, valve_command (plant): dropped; the plant goes on waiting for a good command stamped with
  the awaited period (the controller never sends a malformed one), until its watchdog trips;
* lockstep, other stamped inputs: when the bad message carries the stamp of the period the node is
  waiting for, the node uses its last good value of that input for that period (counted as
  ``held``), so one bad sample from inside the graph cannot stall sim time; a message with any
  other stamp is only dropped (a foreign publisher cannot push the schedule around);
* lockstep, unstamped input (chamber_pressures): only dropped. Its publisher, the plant, never sends
  a malformed one (it stops with an ERROR on a non-finite state), so the controller's newest
  pressures stay the current period's.
"""

from __future__ import annotations

import struct
import time

import numpy as np

from kiro_hydraulic.model.arm import JOINT_NAMES
from kiro_hydraulic.nodes import wire

_NAMES = tuple(n.encode() for n in JOINT_NAMES)
_FIELDS = ("position", "velocity", "effort")


class Malformed(ValueError):
    """A message that must not be used; ``stamp_ns`` is its stamp when that much could be read."""

    def __init__(self, reason: str, stamp_ns: int | None = None):
        super().__init__(reason)
        self.reason = reason
        self.stamp_ns = stamp_ns


def _stamp(buf: bytes) -> int:
    try:
        sec, nanosec = struct.unpack_from("<iI", buf, 4)
    except struct.error:
        raise Malformed("undecodable") from None
    if sec < 0 or nanosec >= 1_000_000_000:
        raise Malformed("bad stamp")
    return sec * 1_000_000_000 + nanosec


def _finite(a: np.ndarray, ns: int | None) -> None:
    if not np.isfinite(a).all():
        raise Malformed("non-finite", ns)


def joint_state(buf: bytes, need: tuple[str, ...] = ("position",)):
    """A JointState of the six joints -> (stamp [ns], position, velocity, effort).

    Fields in ``need`` must hold 6 values, the others 0 or 6; all values finite.
    """
    ns = _stamp(buf)
    try:
        _, names, *arrays = wire.joint_state_named(buf)
    except (struct.error, IndexError, ValueError, MemoryError, OverflowError):
        raise Malformed("undecodable", ns) from None
    if names != _NAMES:
        raise Malformed("wrong joint names", ns)
    for field, a in zip(_FIELDS, arrays, strict=True):
        if len(a) != 6 and (field in need or len(a)):
            raise Malformed("wrong length", ns)
        _finite(a, ns)
    return (ns, *arrays)


def wrench_stamped(buf: bytes):
    """A WrenchStamped -> (stamp [ns], [Fx, Fy, Fz, Mx, My, Mz]), all finite."""
    ns = _stamp(buf)
    try:
        _, w = wire.wrench_stamped(buf)
    except (struct.error, IndexError, ValueError):
        raise Malformed("undecodable", ns) from None
    _finite(w, ns)
    return ns, w


def float64_multi_array(buf: bytes, n: int) -> np.ndarray:
    """A Float64MultiArray of exactly ``n`` finite values (no stamp)."""
    try:
        data = wire.float64_multi_array(buf)
    except (struct.error, IndexError, ValueError, MemoryError, OverflowError):
        raise Malformed("undecodable") from None
    if len(data) != n:
        raise Malformed("wrong length")
    _finite(data, None)
    return data


def bool_(buf: bytes) -> bool:
    """A std_msgs/Bool -> its value (the byte must be 0 or 1)."""
    if len(buf) < 5 or buf[4] > 1:
        raise Malformed("undecodable")
    return bool(buf[4])


class InputGuard:
    """Counts dropped inputs (and other input events: gaps, holds) of one node; reports them throttled."""

    def __init__(self, gnode, period_s: float):
        self.g = gnode
        self.period = period_s
        self.counts: dict[str, int] = {}
        self.dropped = 0
        self._reported: dict[str, int] = {}
        self._next = 0.0

    def check(self, topic: str, checker, buf: bytes, *args):
        """``checker(buf, *args)``, or None (counted) when the message is malformed; ``self.bad`` = the error."""
        try:
            return checker(buf, *args)
        except Malformed as err:
            self.bad = err
            self.dropped += 1
            self.note(topic, err.reason)
            return None

    def note(self, topic: str, what: str, n: int = 1) -> None:
        key = f"{topic}: {what}"
        self.counts[key] = self.counts.get(key, 0) + n
        self.report()

    def status(self):
        level = 1 if self.counts else 0
        msg = f"{self.dropped} malformed messages dropped" if self.dropped else "inputs well-formed"
        other = sum(v for k, v in self.counts.items() if not _is_drop(k))
        if other:
            msg += f", {other} other input events"
        values = [("dropped", str(self.dropped))] + [(k, str(v)) for k, v in sorted(self.counts.items())]
        return level, f"{self.g.name}: inputs", msg, "kiro", values

    def report(self, force: bool = False) -> None:
        """Publish the status (and log) when the counts changed and the throttle period has passed."""
        now = time.monotonic()
        if self.counts == self._reported or (now < self._next and not force):
            return
        self._next = now + self.period
        self._reported = dict(self.counts)
        st = self.status()
        self.g.node.get_logger().warning(f"{st[2]}: " + ", ".join(f"{k} {v}" for k, v in st[4][1:]))
        self.g.publish_diag([st])


def _is_drop(key: str) -> bool:
    return key.rsplit(": ", 1)[-1] in ("undecodable", "bad stamp", "non-finite", "wrong length",
                                        "wrong joint names")
