"""The estimator's supervision around the SOED, ROS-free: what kiro_estimator does with each measurement.

:class:`EstimatorSupervisor` takes one accepted measurement (stamp [ns], joint angles [rad]) at a time and
returns the estimate to publish (or None) and the events the node reports:

* a gap in the stamps (``gap``, and the periods it lacks: ``missing``, less the measurements the caller skipped on
  purpose); a gap longer than ``graph.input_timeout_s`` (the plant or the link was gone) restarts the
  differentiator at the new sample (``restart after gap``) instead of differentiating across the jump; a shorter
  one is stepped across once (``LevantDifferentiator.step``'s ``gap``);
* a frozen sensor: angles bit-for-bit unchanged while the stamps advance for more than ``graph.input_timeout_s``
  (``frozen``, with how long [ms]): a live hydraulic arm never repeats all six float64 angles, a stuck encoder
  driver does. With ``withhold_frozen`` (realtime) the estimates are then withheld, so the controller's stale-input
  check centres the valves; without (lockstep: the graph must advance) they go on. When the angles move again:
  ``moving again``, and the differentiator restarts at the new sample.

The in-process engine steps it too (every period, no gaps), so the engine and the node run one policy.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from kiro_hydraulic.control.soed import LevantDifferentiator


class Event(NamedTuple):
    """Something the node reports: ``kind`` (``gap``, ``missing``, ``restart after gap``, ``frozen``, ``moving
    again``) and its figure (``missing``: periods; ``frozen``: how long unchanged [ms]; else 1)."""

    kind: str
    value: float = 1

    @property
    def count(self) -> int:
        """How much it adds to the node's ``joint_states: <kind>`` count: the periods of ``missing``, 1 for the
        others, 0 for ``moving again`` (an end, not an event of the stream)."""
        return 0 if self.kind == "moving again" else int(self.value) if self.kind == "missing" else 1


class Estimate(NamedTuple):
    """The SOED's output for the measurement stamped ``ns`` [ns]: z0 [rad], z1 [rad/s], z2 [rad/s²]."""

    ns: int
    z0: np.ndarray
    z1: np.ndarray
    z2: np.ndarray


class EstimatorSupervisor:
    """The SOED on a stream of measurements, with the gap, restart and frozen-sensor policy (module docstring)."""

    def __init__(self, cfg, withhold_frozen: bool):
        dt = float(cfg["plant.dt_s"])  # [s]
        self.dt_ns = int(round(dt * 1e9))
        self.restart_ns = int(float(cfg["graph.input_timeout_s"]) * 1e9)
        self.withhold_frozen = withhold_frozen
        self.soed = LevantDifferentiator(6, np.asarray(cfg["estimator.lipschitz_rad_s3"]), dt)
        self.soed.step(np.zeros(6))  # warm-up (compiles the kernel); reset at the first measurement
        self.reset()

    def reset(self) -> None:
        """Forget the stream: the next measurement starts the differentiator."""
        self.last_ns = -1  # stamp of the last measurement stepped (or seen frozen) [ns]; -1: restart at the next
        self.last_q: np.ndarray | None = None  # its angles [rad]
        self.seen_q: np.ndarray | None = None  # the angles of the last measurement seen, stepped or observed [rad]
        self.same_since_ns = -1  # stamp since which the angles have not changed [ns]
        self.frozen = False

    def observe(self, ns: int, q: np.ndarray) -> None:
        """A measurement stamped ``ns`` [ns] that the caller does not estimate (realtime: one behind the newest of a
        pass): only the frozen check sees it, so a freeze is timed from the last change in the stream received, not
        from the last measurement estimated (a pass that skipped the last moving sample made the withholding start
        up to a pass later)."""
        if self.seen_q is None or not np.array_equal(q, self.seen_q):
            self.seen_q = q
            self.same_since_ns = ns

    def step(self, ns: int, q: np.ndarray, skipped: int = 0) -> tuple[Estimate | None, list[Event]]:
        """One measurement stamped ``ns`` [ns] with angles ``q`` [rad], newer than the last; ``skipped``: newer
        measurements than the last one stepped that the caller left out on purpose (realtime: all but the newest of
        a pass), so they are not counted missing. Returns the estimate (None: withheld) and the events."""
        events: list[Event] = []
        if self.last_ns >= 0 and ns - self.last_ns > self.dt_ns:
            missing = int(round((ns - self.last_ns) / self.dt_ns)) - 1 - skipped  # never arrived
            if missing > 0:
                events += [Event("gap"), Event("missing", missing)]
            if ns - self.last_ns > self.restart_ns:
                events.append(Event("restart after gap"))
                self.last_ns = -1
        if self._frozen(ns, q, events):
            self.last_ns = ns
            if self.withhold_frozen:
                return None, events
        self.last_q = q
        gap = None
        if self.last_ns < 0:
            self.soed.reset(q)
        elif ns - self.last_ns > self.dt_ns:
            gap = (ns - self.last_ns) * 1e-9
        self.last_ns = ns
        z0, z1, z2 = self.soed.step(q, gap)
        return Estimate(ns, z0, z1, z2), events

    def _frozen(self, ns: int, q: np.ndarray, events: list[Event]) -> bool:
        """True while the angles are frozen; a change of state goes to ``events``."""
        if self.seen_q is None or not np.array_equal(q, self.seen_q):
            self.seen_q = q
            self.same_since_ns = ns
            if self.frozen:
                self.frozen = False
                self.last_ns = -1  # restart the differentiator at this sample
                events.append(Event("moving again"))
            return False
        if not self.frozen and ns - self.same_since_ns > self.restart_ns:
            self.frozen = True
            events.append(Event("frozen", (ns - self.same_since_ns) * 1e-6))
        return self.frozen
