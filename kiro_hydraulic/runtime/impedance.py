"""The impedance node's supervision around the outer loop, ROS-free: the task time and the safe hold.

:class:`ImpedanceSupervisor` steps :class:`~kiro_hydraulic.control.outer.OuterLoop` once per period:

* **task time**: the trajectory x_d(t) runs on the task time t = k dt − paused, not on the period k: every period
  the outer loop holds (below), and every gap a caller pauses (:meth:`pause`: a stale-input hold, a stall not
  stepped over), stops it, so after a hold the trajectory goes on from where it stood instead of jumping ahead;
* **safe hold** (``hold``: the valves disabled, a sensor fault on joint_states or wrench, a node restarted
  mid-run): the outer loop re-initialises from the measured pose (:meth:`OuterLoop.hold`: reference = measured
  tool position, force integral zero, tank disarmed, or the fade restarted after a detection) and the task time
  stands still;
* **non-finite output**: never sent; the reference is held (the last good q_d, zero velocity and acceleration) and
  the event ``non-finite output (reference held)`` says so.

Which samples a period gets and when a period is a hold is the caller's: kiro_impedance (its stale-input and
valve rules, nodes/impedance_node.py) or the engine (the sensor faults of runtime/inputs.py).
"""

from __future__ import annotations

import numpy as np


class ImpedanceSupervisor:
    """The outer loop ``outer`` with the task time and hold of the module docstring; ``q0``: the initial angles
    [rad], ``dt``: the period [s] (``plant.dt_s``)."""

    def __init__(self, outer, q0: np.ndarray, dt: float):
        self.outer = outer
        self.q0 = q0
        self.dt = dt
        self.dt_ns = int(round(dt * 1e9))
        self.reset()

    def reset(self) -> None:
        """Forget the run: the next period is the first."""
        self.last_ns = -1  # the last period stepped [ns]; -1: none yet
        self.paused_ns = 0  # task time lost to holds and pauses [ns]
        self.task_t = 0.0  # task time of the last period [s]
        self.q_d_good = np.asarray(self.q0, dtype=float).copy()  # the last finite q_d [rad]

    def period(self, ns: int, hold: bool) -> float:
        """Period ``ns`` [ns] begins (a hold if ``hold``): its task time [s]. A hold pauses the task time for the
        time since the last period."""
        if hold and self.last_ns >= 0:
            self.paused_ns += ns - self.last_ns
        self.last_ns = ns
        self.task_t = int(round(ns / self.dt_ns)) * self.dt - self.paused_ns * 1e-9
        return self.task_t

    def pause(self, gap_ns: int) -> None:
        """The task time stands still for ``gap_ns`` [ns] more (a gap the outer loop did not step)."""
        self.paused_ns += gap_ns
        self.task_t -= gap_ns * 1e-9

    def reference(self, t: float, wrench, q, hold: bool) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray], list]:
        """The joint reference (q_d [rad], q̇_d [rad/s], q̈_d [rad/s²]) at task time ``t`` [s] from the wrench [N, N·m]
        and angles [rad] of the period (a hold: from the angles only), and the events."""
        q_d, qd_d, qdd_d = self.outer.hold(t, q) if hold else self.outer.step(t, wrench, q)
        events = []
        if not (np.isfinite(q_d).all() and np.isfinite(qd_d).all() and np.isfinite(qdd_d).all()):
            events.append("non-finite output (reference held)")
            q_d, qd_d, qdd_d = self.q_d_good, np.zeros(6), np.zeros(6)
        self.q_d_good = np.asarray(q_d, dtype=float).copy()
        return (q_d, qd_d, qdd_d), events
