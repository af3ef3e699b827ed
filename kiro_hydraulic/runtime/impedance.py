"""The impedance node's supervision around the outer loop, ROS-free: the task time and the safe hold.

:class:`ImpedanceSupervisor` steps :class:`~kiro_hydraulic.control.outer.OuterLoop` once per period:

* **task time**: the trajectory x_d(t) runs on the task time t = k dt − paused, not on the period k: every period
  the outer loop holds (below), and every gap a caller pauses (:meth:`pause`: a stale-input hold, a stall not
  stepped over), stops it, so after a hold the trajectory goes on from where it stood instead of jumping ahead;
* **safe hold** (``hold``: the valves disabled, a sensor fault on joint_states or wrench, a node restarted
  mid-run): the outer loop re-initialises from the measured pose (:meth:`OuterLoop.hold`: reference = measured
  tool position, force integral zero, tank disarmed, or the fade restarted after a detection) and the task time
  stands still;
* **a gap** (realtime: periods the node or the plant did not step, a stall): :meth:`step_over` steps the outer
  loop over them with this period's inputs held, at dt each (its filters and the IK are discretised at dt), up to
  :data:`MAX_STEP_OVER` and as long as that costs at most :data:`STEP_OVER_CPU` of the gap in CPU; the rest of
  the gap pauses the task time;
* **non-finite output**: never sent; the reference is held (the last good q_d, zero velocity and acceleration) and
  the event ``non-finite output (reference held)`` says so.

Which samples a period gets and when a period is a hold is the caller's: kiro_impedance (its stale-input and
valve rules, runtime/impedance_inputs.py) or the engine (the sensor faults of runtime/inputs.py).
"""

from __future__ import annotations

import time

import numpy as np

MAX_STEP_OVER = 50
"""The most periods a gap is stepped over (50 x ~0.2 ms); a longer gap pauses the task time beyond it."""
STEP_OVER_CPU = 0.25
"""Stepping over a gap may cost at most this fraction of the gap's length in CPU; the periods beyond pause the task
time. Without the bound a node that fell behind spent more per pass the further behind it was (each missed period
one more outer step), and an overloaded machine never caught up: the real-time guard demoted it."""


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

    def step_over(self, skipped: int, t: float, wrench, q, cpu=time.thread_time) -> tuple[float, int]:
        """``skipped`` periods before the one at task time ``t`` [s] were not stepped: step the outer loop over them
        with this period's wrench [N, N·m] and angles [rad] held, within the bounds of the module docstring (CPU
        time from ``cpu`` [s]: the calling thread's). Returns this period's task time (less the paused rest of the
        gap) and how many periods were stepped over."""
        n = min(skipped, MAX_STEP_OVER)
        budget = STEP_OVER_CPU * skipped * self.dt  # [s of CPU]
        cpu0 = cpu()
        done = 0
        while done < n and cpu() - cpu0 <= budget:
            self.outer.step(t - (n - done) * self.dt, wrench, q)
            done += 1
        if skipped > done:  # the rest of the gap: the task time pauses (its steps would cost the time it lacks)
            self.pause((skipped - done) * self.dt_ns)
            t = self.task_t
        return t, done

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
