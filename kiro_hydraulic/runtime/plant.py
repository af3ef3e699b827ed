"""The plant's valve watchdog in realtime, ROS-free: which command the valves hold over the next period.

:class:`ValveWatchdog` takes, every period, the age [s] of the newest command the controller sent (None: none
yet) and returns the command in force:

* the command itself while it is at most ``graph.cmd_timeout_s`` old;
* zero (valves centred: the cylinders lock where they are) once it is older, counted once per period
  (``trips``): the controller is dead, stalled, or its commands do not arrive;
* a trip that lasts ``graph.disable_after_s`` also disables the valves (``valves_enabled`` false: the
  outer and inner loops then hold the measured pose instead of winding up); the first fresh command ends the
  trip, and enables the valves again if they were disabled.

Each change of state is an event the plant node publishes (``kiro_plant: valve watchdog`` on /diagnostics,
``valves_enabled``): ``tripped``, ``fresh``, ``disabled``, ``enabled``. The lockstep watchdog, which waits
for the command of each period on the wall clock, is the plant node's own (nodes/plant_node.py).
"""

from __future__ import annotations

import math

import numpy as np


class ValveWatchdog:
    """The realtime valve watchdog of the module docstring; ``timeout_s`` = ``graph.cmd_timeout_s``,
    ``disable_after_s`` = ``graph.disable_after_s``."""

    def __init__(self, timeout_s: float, disable_after_s: float):
        self.timeout_s = timeout_s
        self.disable_after_s = disable_after_s
        self.trips = 0  # periods run with the valves centred
        self.resumes = 0  # valves enabled again after a disable
        self.tripped = False
        self.enabled = True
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
