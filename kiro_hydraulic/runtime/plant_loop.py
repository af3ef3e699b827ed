"""The plant's period loop in each clock mode, ROS-free: when period k is published and stepped, on which command.

The host (:class:`PlantHost`: kiro_plant, or a test's fake) publishes a measurement, integrates a period, and runs
passes of its wait set (its inputs set ``host.cmd``, ``host.heard_cmd`` and ``host.ref_ns`` as they arrive); these
functions own the schedule, on the clocks they are given (``clock``: monotonic [s]; ``wall_ns``: the clock of the
commands' DDS source timestamps [ns]).

* :func:`run_lockstep`: after publishing m_k, wait for the command u_k and the reference of the period ahead (what
  ``topics.PERIOD`` says the plant reads), at most ``graph.lockstep_cmd_timeout_s`` of wall time; hold u_k over
  [t_k, t_k+1]. No u_k in time trips the lockstep watchdog (valves centred and disabled, runtime/plant.py); while
  tripped the plant steps each period as soon as the impedance node has answered it, at most
  :data:`TRIPPED_WAIT_S`, or at one period of wall time while the impedance is silent, so the live nodes and the
  recorder stay in step. A command of any period starts the resume: sim time stands still until u_k comes
  (docs/decisions/0005-lockstep-watchdog.md).
* :func:`run_realtime`: m_k at t0 + k·dt of the monotonic clock; the newest command at that instant, as the realtime
  valve watchdog lets it through (centred once stale), held over the next period. Behind the clock by whole periods
  the plant integrates the missed periods with the command in force and publishes the present one: the clock never
  stretches and no backlog is published flat out (docs/decisions/0023); every :data:`CATCH_UP_BLOCK` of them a pass
  that blocks (the real-time guard's budget is CPU without blocking) and takes a newer command.
"""

from __future__ import annotations

import time
from typing import Protocol

import numpy as np

from kiro_hydraulic.runtime.plant import ValveWatchdog

TRIPPED_WAIT_S = 0.05
"""Lockstep, valves tripped: the longest wait for the impedance node's answer to a period [s]."""
CATCH_UP_BLOCK = 20
"""Realtime catch-up: periods integrated between two blocking passes of the wait set (20 x ~40-80 us)."""


class PlantHost(Protocol):
    """What the loops need of kiro_plant (or a test's fake). The loops set ``k`` (the period) and ``wall_s``."""

    running: bool
    k: int
    dt: float
    dt_ns: int
    n_steps: int  # periods + 1: the run ends after m_{n_steps - 1}
    ref_ahead: int  # the period offset of the joint reference the plant awaits (topics.read_offset)
    cmd: tuple[np.ndarray, int] | None  # the command to apply [V] and its DDS source time [ns]; None: none
    heard_cmd: bool  # a good command (of any period) arrived since the loop last cleared the flag
    ref_ns: int  # the newest joint reference's stamp [ns]
    watchdog: object  # LockstepWatchdog | ValveWatchdog (runtime/plant.py)
    stats: object  # TimingStats: ``tick(now)``, ``missed``, ``periods.total``
    skipped: int
    ages: object  # ``append(age_s)``: the command ages [s]

    def reset(self):
        """The plant at t = 0: m_0."""

    def step(self, u: np.ndarray):
        """Integrate one period holding ``u`` [V]: m_{k+1}."""

    def publish(self, m) -> bool:
        """Publish m_k (k = ``self.k``); False when the state is not finite (the run is over)."""

    def spin_once(self, timeout_s: float) -> None:
        """One pass of the wait set, blocking at most ``timeout_s``."""

    def poll(self) -> None:
        """Take the inputs left out of the wait set (realtime: the command)."""

    def housekeeping(self) -> None:
        """Services, diagnostics: work between periods."""

    def report_watchdog(self, events: list[str], age_s: float) -> None:
        """Publish what the watchdog's ``events`` change (valves_enabled, its status)."""

    def log_error(self, message: str) -> None:
        """One ERROR line in the node's log."""


def run_lockstep(h: PlantHost, wait_s: float, clock=time.perf_counter) -> None:
    """The lockstep loop of the module docstring; ``wait_s``: ``graph.lockstep_cmd_timeout_s``."""
    h.k = 0
    m = h.reset()
    w = h.watchdog
    while h.running:
        h.cmd = None
        start = clock()
        h.stats.tick(start)
        if not h.publish(m):
            break
        if w.tripped:  # valves centred; a command of any period means the controller is back
            h.heard_cmd = False
            pace_tripped(h, start, clock)
            h.housekeeping()
            if h.heard_cmd and h.cmd is None:  # resume: sim time stands still until u_k comes
                await_command(h, clock() + wait_s, clock)
        else:
            await_command(h, start + wait_s, clock)
        if h.running or h.cmd is not None:  # a stop ends the wait: no trip
            events = w.awaited(h.cmd is not None)
            h.report_watchdog(events, clock() - start)
            if "disabled" in events:
                h.log_error(f"valve watchdog: no command for step {h.k} within {wait_s} s: "
                            "valves centred until commands resume")
        if not h.running or h.k + 1 >= h.n_steps:
            break
        m = h.step(h.cmd[0] if h.cmd is not None else np.zeros(6))
        h.k += 1
    h.wall_s = h.stats.periods.total


def pace_tripped(h: PlantHost, start: float, clock=time.perf_counter) -> None:
    """Tripped: return when the impedance node has answered m_k, at most :data:`TRIPPED_WAIT_S` after ``start``;
    without an answer to the previous period (impedance dead) one period after it. A u_k ends the wait."""
    with_impedance = h.ref_ns >= h.k * h.dt_ns
    want_ref = (h.k + h.ref_ahead) * h.dt_ns
    deadline = start + (TRIPPED_WAIT_S if with_impedance else h.dt)
    while h.running and h.cmd is None and (left := deadline - clock()) > 0:
        if with_impedance and h.ref_ns >= want_ref:
            break
        h.spin_once(left)


def await_command(h: PlantHost, deadline: float, clock=time.perf_counter) -> None:
    """Lockstep: spin until u_k and the reference of the period ahead are in, or ``deadline``. After a trip the
    restarted pipeline works through its backlog while sim time stands still here; its commands for earlier periods
    are not taken (the host's input keeps only u_k), so the loop closes on u_k without delay."""
    want_ref = (h.k + h.ref_ahead) * h.dt_ns if h.k + 1 < h.n_steps else -1
    while h.running and (h.cmd is None or h.ref_ns < want_ref) and clock() < deadline:
        h.spin_once(min(0.1, max(0.0, deadline - clock())))
        h.housekeeping()


def run_realtime(h: PlantHost, clock=time.perf_counter, wall_ns=time.time_ns) -> None:
    """The realtime loop of the module docstring."""
    h.k = 0
    m = h.reset()
    t0 = clock()
    while h.running:
        deadline = t0 + h.k * h.dt
        while h.running and (now := clock()) < deadline:
            h.spin_once(deadline - now)
        now = clock()
        behind = min(int((now - deadline) / h.dt), h.n_steps - 1 - h.k)
        if behind > 0:  # m_k .. m_{k+behind-1} are past: integrated, not published
            m = catch_up(h, m, behind, now, wall_ns)
        h.stats.tick(now)
        if not h.publish(m) or h.k + 1 >= h.n_steps:
            break
        h.poll()  # the newest command, then ZOH over [t_k, t_k+1]
        m = h.step(command_in_force(h, now, wall_ns))
        h.k += 1
        h.housekeeping()
    h.wall_s = clock() - t0


def catch_up(h: PlantHost, m, periods: int, now: float, wall_ns=time.time_ns):
    """Integrate ``periods`` missed periods from m_k with the command in force, counted as missed deadlines and
    ``skipped``; every :data:`CATCH_UP_BLOCK` of them a blocking pass that takes a newer command. Returns the
    measurement after them."""
    h.spin_once(0.0)
    h.poll()
    for j in range(periods):
        if j and j % CATCH_UP_BLOCK == 0:
            h.spin_once(1e-6)
            h.poll()
        m = h.step(command_in_force(h, now, wall_ns))
        h.k += 1
    h.stats.missed += periods
    h.skipped += periods
    return m


def command_in_force(h: PlantHost, now: float, wall_ns=time.time_ns) -> np.ndarray:
    """The command the valves hold over the next period: the realtime valve watchdog on the newest command's age (its
    DDS source time against ``wall_ns``); its changes reported."""
    u, src = h.cmd if h.cmd is not None else (None, None)
    age = ValveWatchdog.age(src, wall_ns())
    h.ages.append(age)
    u, events = h.watchdog.command(u, age, now)
    h.report_watchdog(events, age)
    return u
