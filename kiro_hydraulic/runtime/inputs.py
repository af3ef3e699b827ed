"""Input checks of the nodes: malformed, insane and implausible messages are dropped, counted and
reported, never used. ROS-free: a node's adapter is the :class:`Reporter` its :class:`InputGuard` reports to,
and the engine runs the same checks on its measurements when it injects faults (:class:`CheckedSensors`).

Every raw message a node takes goes through :meth:`InputGuard.check` before any of its values
reaches the physics or a control law; it decodes with the topic's decoder in the topic table
(``topics.Topic.decode``, the inverse of the encoder the publisher used). A message is *malformed*
when it cannot be decoded, a float is NaN or ±Inf, an array has the wrong length, a JointState's
names are not the six joints in order (``topics.JOINT_NAMES``), or the stamp is negative / has
nanosec ≥ 1e9. The decoder raises :class:`~kiro_hydraulic.bag.wire.Malformed`; :class:`InputGuard`
counts it per ``topic: reason``, logs a throttled warning
and publishes a WARN status ``<node>: inputs`` on /diagnostics (on the first drop, then at most
every ``graph.fault_report_period_s`` while the counts change, and once at the end of the run).

Two more checks run on every message that decodes (:meth:`InputGuard.check`):

* **time sanity** (stamped messages): a stamp more than ``graph.stamp_tolerance_s`` ahead of the
  node's clock (``NodeAdapter.clock_ns``: sim time), or of its newest accepted input when that is later,
  is ``stamp ahead``; a stamp before the newest one
  accepted on that topic is ``stamp behind``. Both are dropped like a malformed message, so no single
  message can move a node's notion of "the newest period" (one joint_states stamped +10 000 s once
  made the estimator wait for ten million periods);
* **sensor plausibility** (:class:`SensorBounds`, from the schema): the F/T sensor's rated range
  (``sensors.ft_force_range_n``, ``sensors.ft_torque_range_nm``), encoder angles inside the joint
  limits ± ``sensors.joint_limit_margin_deg`` and no faster than ``sensors.joint_rate_limit_rad_s``
  from the last accepted sample, chamber pressures in [``sensors.pressure_min_pa``, 1.5·P_s]. A violation raises
  :class:`Implausible`: a **sensor fault**. It is dropped and counted like a malformed message, and
  the node's guard goes into the fault state for that topic: ERROR ``<node>: sensor fault`` on
  /diagnostics at once, the nodes hold (the outer loop holds the measured pose, the controller
  centres the valves while a sensor its law reads is faulty), and the fault ends once the stream has
  been plausible for ``sensors.fault_clear_s`` (20 ms: stamps spanning that long; the unstamped
  chamber_pressures: as many samples as periods) (OK). The samples of that run are used (they are
  plausible), but the hold lasts to its end, and an implausible one starts the run again: a stream that
  alternates lie and truth keeps the safe hold, and the law restarts once, when the fault ends.
  While a topic is faulty the allowed joint jump stops growing with time, so a sustained offset is
  not taken for motion; a faulty stream that has been self-consistent for :data:`REACCEPT_S` is
  accepted as the new truth (a driver cannot tell a constant offset from a real pose without a second
  sensor: docs/decisions/0011), and its fault ends ``sensors.fault_clear_s`` later, by the same run rule.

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

import time
from typing import Protocol

import numpy as np

from kiro_hydraulic import topics as T
from kiro_hydraulic.bag.wire import Malformed

REACCEPT_S = 1.0
"""[s of stamps] A faulty joint_states stream that has moved no faster than the rate bound for this
long is accepted again, even though it does not join up with the last good sample (see the module
docstring)."""


class Implausible(Malformed):
    """A well-formed sensor message whose values no real sensor of this arm can give: a sensor fault."""


class SensorBounds:
    """Physical bounds of the sensors, from the schema (see the module docstring; units SI)."""

    def __init__(self, cfg):
        margin = np.radians(float(cfg["sensors.joint_limit_margin_deg"]))
        self.q_lo = np.radians(np.asarray(cfg["robot.joint_lower_deg"], dtype=float)) - margin
        self.q_hi = np.radians(np.asarray(cfg["robot.joint_upper_deg"], dtype=float)) + margin
        self.rate = float(cfg["sensors.joint_rate_limit_rad_s"])  # [rad/s]
        self.q_noise = 12.0 * float(cfg["sensors.encoder_noise_rad"])  # two samples, 6 sigma each [rad]
        self.force = float(cfg["sensors.ft_force_range_n"]) + 6.0 * float(cfg["sensors.force_noise_n"])
        self.torque = float(cfg["sensors.ft_torque_range_nm"])
        ps, noise = float(cfg["hydraulics.supply_pressure_pa"]), 6.0 * float(cfg["sensors.pressure_noise_pa"])
        self.p_lo, self.p_hi = float(cfg["sensors.pressure_min_pa"]) - noise, 1.5 * ps + noise  # [Pa gauge]

    def wrench(self, ns: int, w: np.ndarray) -> None:
        if np.abs(w[:3]).max() > self.force:
            raise Implausible("force beyond rated range", ns)
        if np.abs(w[3:]).max() > self.torque:
            raise Implausible("torque beyond rated range", ns)

    def pressures(self, p1: np.ndarray, p2: np.ndarray) -> None:
        if min(p1.min(), p2.min()) < self.p_lo or max(p1.max(), p2.max()) > self.p_hi:
            raise Implausible("pressure out of range")

    def angles(self, ns: int, q: np.ndarray) -> None:
        if (q < self.q_lo).any() or (q > self.q_hi).any():
            raise Implausible("angle beyond joint limit", ns)


class JointRate:
    """The encoder rate check of one joint_states stream (see the module docstring)."""

    def __init__(self, bounds: SensorBounds):
        self.b = bounds
        self.good: tuple[int, np.ndarray] | None = None  # last accepted (stamp [ns], angles [rad])
        self.fault_ns: int | None = None  # stamp of the first faulty sample of the current fault
        self.prev: tuple[int, np.ndarray] | None = None  # last rejected sample (the faulty stream)
        self.chain_ns = 0  # since when the faulty stream has been self-consistent

    def _within(self, ref: tuple[int, np.ndarray], ns: int, q: np.ndarray, until_ns: int) -> bool:
        allowed = self.b.rate * max(until_ns - ref[0], 0) * 1e-9 + self.b.q_noise + 1e-12
        return bool(np.abs(q - ref[1]).max() <= allowed)

    def check(self, ns: int, q: np.ndarray) -> None:
        if self.good is None:
            return
        until = ns if self.fault_ns is None else self.fault_ns  # a fault freezes the allowance
        if self._within(self.good, ns, q, max(until, self.good[0] + 1)):
            return
        if self.fault_ns is not None and self.prev is not None and self._within(self.prev, ns, q, ns) \
                and ns - self.chain_ns >= REACCEPT_S * 1e9:
            return
        if self.fault_ns is None:
            self.fault_ns = ns
        if self.prev is None or not self._within(self.prev, ns, q, ns):
            self.chain_ns = ns
        self.prev = (ns, q)
        raise Implausible("angle jump beyond joint rate limit", ns)

    def accept(self, ns: int, q: np.ndarray) -> None:
        # a repeated sample (a frozen stream) carries no news of where the arm is: the allowance keeps growing
        # from the last sample that moved, so the jump when the stream resumes is the arm's real motion
        if self.good is None or not np.array_equal(q, self.good[1]):
            self.good = (ns, q)
        self.fault_ns = self.prev = None


class Reporter(Protocol):
    """Whom an :class:`InputGuard` reports to: a node's adapter (nodes/adapter.py) or :class:`Reports` (the engine)."""

    name: str  # the node's name: the statuses are ``<name>: inputs`` and ``<name>: sensor fault``
    log: object  # .error / .warning / .info (str)

    def clock_ns(self) -> int:
        """The owner's clock [ns] (sim time) that stamps are checked against."""

    def publish_diag(self, statuses: list) -> None:
        """Publish ``[(level, name, message, hardware_id, [(key, value), ...]), ...]``."""


class _Quiet:
    def error(self, _msg: str) -> None:
        pass

    warning = info = error


class Reports:
    """A :class:`Reporter` that keeps what it is told, for a run without ROS (the engine): ``statuses`` =
    ``[(stamp [ns], level, name, message), ...]``; the clock is ``t_ns``, which the owner sets every period."""

    def __init__(self, name: str):
        self.name = name
        self.log = _Quiet()
        self.t_ns = 0
        self.statuses: list[tuple[int, int, str, str]] = []

    def clock_ns(self) -> int:
        return self.t_ns

    def publish_diag(self, statuses: list) -> None:
        self.statuses += [(self.t_ns, st[0], st[1], st[2]) for st in statuses]


class InputGuard:
    """Counts dropped inputs (and other input events: gaps, holds) of one node; reports them throttled to its
    :class:`Reporter` ``gnode``.

    With ``cfg`` it also runs the time-sanity and sensor-plausibility checks (module docstring) and keeps
    the sensor-fault state per topic (``faults``: topic -> reason)."""

    SENSOR_TOPICS = ("joint_states", "wrench", "chamber_pressures")

    def __init__(self, gnode: Reporter, period_s: float, cfg=None):
        self.g = gnode
        self.period = period_s
        self.counts: dict[str, int] = {}
        self.dropped = 0
        self._drop_keys: set[str] = set()
        self._reported: dict[str, int] = {}
        self._next = 0.0
        self.bounds = SensorBounds(cfg) if cfg is not None else None
        self.tolerance_ns = int(float(cfg["graph.stamp_tolerance_s"]) * 1e9) if cfg is not None else None
        self.newest: dict[str, int] = {}  # newest accepted stamp per topic [ns]
        self.newest_any = -1  # newest accepted stamp of any topic [ns]
        self.rates: dict[str, JointRate] = {}
        self.faults: dict[str, str] = {}  # topics in a sensor fault -> what
        self.fault_samples: dict[str, int] = {}
        clear_s = float(cfg["sensors.fault_clear_s"]) if cfg is not None else 0.0
        self.clear_ns = int(round(clear_s * 1e9))  # a fault ends after plausible stamps spanning this long [ns]
        self.clear_n = int(round(clear_s / float(cfg["plant.dt_s"]))) + 1 if cfg is not None else 1  # unstamped
        self.clearing: dict[str, tuple[int | None, int]] = {}  # faulty topic -> (first plausible stamp, samples)

    def check(self, topic: str, buf: bytes):
        """``topic``'s decoder (``topics.DECODE``: ``(stamp_ns or None, *values)``) + time sanity + plausibility,
        or None (counted) when the message must not be used; ``self.bad`` = the error."""
        try:
            got = T.DECODE[topic](buf)
        except Malformed as err:
            return self._drop(topic, err)
        return self.check_values(topic, got)

    def check_values(self, topic: str, got: tuple):
        """:meth:`check` on a message already decoded, ``got`` = ``(stamp_ns or None, *values)`` (the engine's
        measurements, which are never bytes): time sanity + plausibility; ``got``, or None (counted)."""
        ns = got[0]
        try:
            if ns is not None and self.tolerance_ns is not None:
                self._check_time(topic, ns)
            if self.bounds is not None and topic in self.SENSOR_TOPICS:
                self._check_sensor(topic, got)
        except Malformed as err:
            return self._drop(topic, err)
        if ns is not None and self.tolerance_ns is not None:
            self.newest[topic] = ns
            self.newest_any = max(self.newest_any, ns)
        if topic in self.rates:
            self.rates[topic].accept(ns, got[1])
        if topic in self.faults:
            self._clear(topic, ns)
        return got

    def _drop(self, topic: str, err: Malformed) -> None:
        """``err``'s message is not used: counted (and a sensor fault, if implausible); None."""
        self.bad = err
        self.dropped += 1
        self._drop_keys.add(f"{topic}: {err.reason}")
        if isinstance(err, Implausible):
            self._fault(topic, err)
        self.note(topic, err.reason)
        return None

    def _check_time(self, topic: str, ns: int) -> None:
        # the reference is the node's clock, or its newest accepted input if that is later: /clock is best effort
        # and on a loaded machine a node's clock fell > 20 ms behind its reliable inputs (lockstep, load 24)
        # (the clock is read only when the newest input does not already vouch for the stamp: it costs ~5 us)
        if ns > self.newest_any + self.tolerance_ns and ns > self.g.clock_ns() + self.tolerance_ns:
            raise Malformed("stamp ahead", ns)
        if ns < self.newest.get(topic, -1):
            raise Malformed("stamp behind", ns)

    def _check_sensor(self, topic: str, got) -> None:
        b = self.bounds
        if topic == "wrench":
            b.wrench(*got)
        elif topic == "chamber_pressures":
            b.pressures(*got[1:])
        else:
            b.angles(got[0], got[1])
            self.rates.setdefault(topic, JointRate(b)).check(got[0], got[1])

    def _clear(self, topic: str, ns: int | None) -> None:
        """A plausible sample of a faulty topic: the fault ends when the run of them is long enough."""
        first, n = self.clearing.get(topic, (ns, 0))
        n += 1
        if (ns - first >= self.clear_ns) if ns is not None and first is not None else n >= self.clear_n:
            self._fault_over(topic)
        else:
            self.clearing[topic] = (first, n)

    def _fault(self, topic: str, err: Implausible) -> None:
        self.fault_samples[topic] = self.fault_samples.get(topic, 0) + 1
        self.clearing.pop(topic, None)  # the run of plausible samples starts again
        if topic in self.faults:
            return
        self.faults[topic] = err.reason
        at = f" stamped {err.stamp_ns * 1e-9:.3f} s" if err.stamp_ns is not None else ""
        msg = f"{topic}: {err.reason}{at}: samples dropped, safe hold until plausible data returns"
        self.g.log.error(msg)
        self.g.publish_diag([(2, f"{self.g.name}: sensor fault", msg, "kiro", [("topic", topic),
                                                                               ("reason", err.reason)])])

    def _fault_over(self, topic: str) -> None:
        reason = self.faults.pop(topic)
        self.clearing.pop(topic, None)
        n = self.fault_samples.pop(topic, 0)
        msg = f"{topic}: plausible again after {n} faulty samples ({reason}): hold released"
        self.g.log.info(msg)
        self.g.publish_diag([(0, f"{self.g.name}: sensor fault", msg, "kiro", [("topic", topic),
                                                                               ("faulty_samples", str(n))])])

    def note(self, topic: str, what: str, n: int = 1) -> None:
        key = f"{topic}: {what}"
        self.counts[key] = self.counts.get(key, 0) + n
        self.report()

    def status(self):
        level = 1 if self.counts else 0
        msg = f"{self.dropped} malformed messages dropped" if self.dropped else "inputs well-formed"
        other = sum(v for k, v in self.counts.items() if k not in self._drop_keys)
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
        self.g.log.warning(f"{st[2]}: " + ", ".join(f"{k} {v}" for k, v in st[4][1:]))
        self.g.publish_diag([st])


class CheckedSensors:
    """The lockstep nodes' checks of each period's sensor samples, without ROS (the engine's, with injected faults).

    One :class:`InputGuard` stands for the estimator's, the controller's and the impedance node's: each of them
    checks the same samples of a topic in the same order, and a topic's verdicts and fault state depend on that
    topic's samples only, so theirs agree. A rejected sample is replaced by the last good value of its topic and
    counted ``held``, as each lockstep node does for the period it awaits."""

    STAMPED = {T.JOINT_STATES: True, T.CHAMBER_PRESSURES: False, T.WRENCH: True}

    def __init__(self, cfg, name: str = "engine"):
        self.reports = Reports(name)
        self.guard = InputGuard(self.reports, float(cfg["graph.fault_report_period_s"]), cfg)
        self.good: dict[str, tuple] = {}

    def period(self, ns: int, m) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray], np.ndarray, bool]:
        """The measurement ``m`` (``model.plant.Measurement``, as published) of period ``ns`` [ns] as the laws get
        it: angles [rad], pressures (P1, P2) [Pa], wrench [N, N·m], and whether the outer loop holds this period
        (a faulty joint_states or wrench sample, or a fault on either not yet cleared)."""
        self.reports.t_ns = ns
        (q, _force), bad_q = self._take(ns, T.JOINT_STATES, (m.q, m.actuator_force))
        p, _ = self._take(ns, T.CHAMBER_PRESSURES, (m.p1, m.p2))
        (w,), bad_w = self._take(ns, T.WRENCH, (m.wrench,))
        hold = bad_q or bad_w or T.JOINT_STATES in self.guard.faults or T.WRENCH in self.guard.faults
        return q, p, w, hold

    def _take(self, ns: int, topic: str, values: tuple) -> tuple[tuple, bool]:
        """(the values the laws use, whether the sample was a sensor fault)."""
        got = self.guard.check_values(topic, (ns if self.STAMPED[topic] else None, *values))
        if got is not None:
            self.good[topic] = got[1:]
            return got[1:], False
        if topic not in self.good:
            raise ValueError(f"{topic} rejected at {ns * 1e-9:.3f} s ({self.guard.bad.reason}) before any good sample: "
                             "no node can stand in for it (the lockstep graph would wait for it for ever)")
        self.guard.note(topic, "held")
        return self.good[topic], isinstance(self.guard.bad, Implausible)
