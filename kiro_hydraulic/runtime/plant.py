"""The plant's valve watchdogs, ROS-free: which command the valves hold over the next period, and when they are
disabled. One per clock mode; the plant's period loop (runtime/plant_loop.py) asks them, they own the policy, its
counts and its /diagnostics status.

:class:`ValveWatchdog` (realtime) takes, every period, the age [s] of the newest command the controller sent
(None: none yet) and returns the command in force:

* the command itself while it is at most ``graph.cmd_timeout_s`` old;
* zero (valves centred: the cylinders lock where they are) once it is older, counted once per period
  (``trips``): the controller is dead, stalled, or its commands do not arrive;
* a trip that lasts ``graph.disable_after_s`` also disables the valves (``valves_enabled`` false: the
  outer and inner loops then hold the measured pose instead of winding up); the first fresh command ends the
  trip, and enables the valves again if they were disabled.

:class:`LockstepWatchdog` is told what the plant's wait for the command u_k of its period found: no u_k within
``graph.lockstep_cmd_timeout_s`` of wall time trips it (counted once per trip) and disables the valves at once
(the graph cannot go on without the controller, docs/decisions/0005-lockstep-watchdog.md); the u_k of a later
period, once a restarted controller has caught up, enables them again (``resumes``).

Each change of state is an event the plant node publishes (``kiro_plant: valve watchdog`` on /diagnostics,
``valves_enabled``): ``tripped``, ``fresh``, ``disabled``, ``enabled``.
"""

from __future__ import annotations

import math

import numpy as np

STATUS = "kiro_plant: valve watchdog"
"""The name of the watchdog's /diagnostics status."""


class Watchdog:
    """What both watchdogs share: the state, the counts and the status (``limit``: the parameter whose timeout
    trips it)."""

    limit = ""

    def __init__(self):
        self.trips = 0
        self.resumes = 0  # valves enabled again after a disable
        self.tripped = False  # valves centred
        self.enabled = True  # valves_enabled

    def status(self, age_s: float, step: int) -> tuple:
        """The ``kiro_plant: valve watchdog`` status (``(level, name, message, hardware_id, values)``) at period
        ``step``, the newest command ``age_s`` [s] old: ERROR while tripped, else OK."""
        counts = [("trips", str(self.trips)), ("resumes", str(self.resumes)), ("step", str(step)),
                  ("valves_enabled", str(self.enabled).lower())]
        if self.tripped:
            state = "centred and disabled" if not self.enabled else "centred"
            return (2, STATUS, f"no command newer than {self.limit} ({age_s * 1e3:.2f} ms): valves {state}", "kiro",
                    counts)
        msg = "commands resumed: valves enabled" if self.resumes else "commands fresh"
        return (0, STATUS, msg, "kiro", counts)


class ValveWatchdog(Watchdog):
    """The realtime valve watchdog of the module docstring; ``timeout_s`` = ``graph.cmd_timeout_s``,
    ``disable_after_s`` = ``graph.disable_after_s``. ``trips`` counts the periods run with the valves centred."""

    limit = "cmd_timeout"

    def __init__(self, timeout_s: float, disable_after_s: float):
        super().__init__()
        self.timeout_s = timeout_s
        self.disable_after_s = disable_after_s
        self._since = 0.0  # when the state last changed [s, the caller's clock]

    def command(self, u: np.ndarray | None, age_s: float, now_s: float) -> tuple[np.ndarray, list[str]]:
        """The command to hold over the next period, from the newest command ``u`` [V] (None: none yet) that is
        ``age_s`` [s] old at ``now_s`` [s, monotonic]; and the events of this period."""
        fresh = u is not None and age_s <= self.timeout_s
        events = []
        if not fresh:
            self.trips += 1
        if fresh == self.tripped:  # the state changes
            self.tripped = not fresh
            self._since = now_s
            if fresh and not self.enabled:
                self.enabled = True
                self.resumes += 1
                events.append("enabled")
            else:
                events.append("tripped" if self.tripped else "fresh")
        elif self.tripped and self.enabled and now_s - self._since >= self.disable_after_s:
            self.enabled = False
            events.append("disabled")
        return (u if fresh else np.zeros(6)), events

    @staticmethod
    def age(src_ns: int | None, now_ns: int) -> float:
        """The age [s] at ``now_ns`` of a command sent at ``src_ns`` [ns, same clock]; inf without one."""
        return math.inf if src_ns is None else (now_ns - src_ns) * 1e-9


class LockstepWatchdog(Watchdog):
    """The lockstep valve watchdog of the module docstring. ``trips`` counts the trips."""

    limit = "lockstep_cmd_timeout"

    def awaited(self, got_command: bool) -> list[str]:
        """The wait for the command of the plant's period ended, with it (``got_command``) or without; the events:
        ``disabled`` on a trip, ``enabled`` on a resume, none while the state stays."""
        if got_command == (not self.tripped):
            return []
        self.tripped = not got_command
        self.enabled = got_command
        if got_command:
            self.resumes += 1
            return ["enabled"]
        self.trips += 1
        return ["disabled"]
