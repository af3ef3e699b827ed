"""The controller's supervision around the inner law, ROS-free: what kiro_controller commands for a period.

:class:`ControllerSupervisor` turns one period's inputs into the valve command u [V]:

* while a sensor the law reads (:data:`SENSORS`: encoders, F/T sensor, chamber pressures) is in a sensor fault
  (runtime/inputs.py), the command is zero (valves centred: the cylinders lock where they are) and the law
  restarts, so it starts afresh when the fault ends: once per fault. Holding the law on a last good value instead
  let the arm wander with the law's tracking error (in realtime on this machine tens of mm per 0.1 s); with the
  valves centred the tool moved 2-7 mm over a 0.1 s lie;
* a non-finite command is never sent: zero, the law restarted, and the event ``non-finite output``;
* valves disabled (the plant's watchdog): the law restarts every period, so its adaptive estimates and
  integrators cannot wind up while the valves do not act, and goes on from there on enable.

Which samples a period gets (lockstep pairing by stamp, the realtime tick, the last good value standing in for a
faulty sample) is the caller's: kiro_controller (runtime/controller_inputs.py) or the engine.
"""

from __future__ import annotations

import numpy as np

from kiro_hydraulic import topics as T

SENSORS = (T.JOINT_STATES, T.WRENCH, T.CHAMBER_PRESSURES)
"""The sensor streams the law reads: a fault on any of them centres the valves (the safe hold's inner half)."""


class ControllerSupervisor:
    """The inner law ``inner`` (``control.inner.InnerLaw``) with the policy of the module docstring."""

    def __init__(self, inner):
        self.inner = inner

    def reset(self) -> None:
        self.inner.reset()

    def command(self, q, z1, p, w, r, faults, valves_enabled: bool = True) -> tuple[np.ndarray, list[str]]:
        """u [V] for one period from angles ``q`` [rad], velocity ``z1`` [rad/s], pressures ``p`` = (P1, P2) [Pa],
        wrench ``w`` [N, N·m] and reference ``r`` = (q_d, q̇_d, q̈_d); ``faults``: the topics in a sensor fault now.
        Returns u and the events (``non-finite output``)."""
        if not valves_enabled:
            self.inner.reset()
        if any(t in faults for t in SENSORS):
            self.inner.reset()
            return np.zeros(6), []
        u = self.inner.step(q, z1, *p, w, *r)
        if not np.isfinite(u).all():
            self.inner.reset()
            return np.zeros(6), ["non-finite output"]
        return u, []
