"""kiro_impedance's input handling, ROS-free: which samples make a period, and when a period is a hold.

:class:`ImpedanceInputs` takes the checked joint_states and wrench samples (``InputGuard.check``: the value, or
None for a dropped one) and the ``valves_enabled`` flag, and hands every period it completes to its host
(:class:`ImpedanceHost`: the node, or a test's fake) as ``run_period(ns, q, wrench, hold, skipped)``:

* **pairing**: a period runs once both its joint_states and its wrench (same stamp t_k) are in. Lockstep: at the
  arrival that completes it. Realtime: once per pass of the wait set (:meth:`after_pass`), on the newest period
  both are in for; older halves are dropped, and the periods between it and the last one run are ``skipped``
  (the host steps over them, ``ImpedanceSupervisor.step_over``);
* **the last good value**: a dropped sample of the awaited period (lockstep: t_{k+1}; either mode: the period of an
  implausible one, a sensor fault) is replaced by the input's last good value, counted ``held``;
* **hold** (the host's outer loop re-initialises from the measured pose, task time paused) while the valves are
  disabled, while a node started mid-run has not yet heard that they are enabled, while a sensor fault on either
  input lasts, and for every period whose sample was implausible even when a later plausible one already ended
  the fault (realtime: one period's two samples can arrive after the next joint_states);
* **stale** (realtime): a sample of one input more than ``graph.input_timeout_s`` (sim time) after the other's
  newest gets the held reference (``send_held``), one WARN ``<name>: stale input`` and a count; when a period is
  complete again the gap pauses the task time and an OK status says how much in all. A faulty stream is alive,
  not stale.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from kiro_hydraulic import topics as T
from kiro_hydraulic.runtime import inputs


class ImpedanceHost(Protocol):
    """What :class:`ImpedanceInputs` needs of kiro_impedance (or a test's fake)."""

    name: str
    mode: str  # "lockstep" | "realtime"
    dt_ns: int
    guard: inputs.InputGuard
    sup: object  # ImpedanceSupervisor: ``last_ns``, ``paused_ns``, ``pause(gap_ns)``

    def run_period(self, ns: int, q: np.ndarray, wrench: np.ndarray, hold: bool, skipped: int) -> None:
        """Step (or hold) the outer loop for period ``ns`` [ns] and publish; ``skipped`` periods before it were
        not run (realtime)."""

    def send_held(self, ns: int) -> None:
        """Publish the held reference for the period after ``ns`` (stale input)."""

    def report_status(self, level: int, name: str, message: str, values: list) -> None:
        """One status on /diagnostics (0 OK, 1 WARN, 2 ERROR)."""


class ImpedanceInputs:
    """The input handling of the module docstring for ``host``; ``input_timeout_ns``: ``graph.input_timeout_s``."""

    def __init__(self, host: ImpedanceHost, input_timeout_ns: int):
        self.host = host
        self.input_timeout_ns = input_timeout_ns
        self.q: dict[int, np.ndarray] = {}  # joint_states angles [rad] by stamp [ns], waiting for their wrench
        self.w: dict[int, np.ndarray] = {}  # wrench [N, N·m] by stamp [ns], waiting for their angles
        self.good: dict[str, np.ndarray] = {}  # the last good value per input
        self.fault_periods: set[int] = set()  # periods [ns] whose joint_states or wrench was a sensor fault (held)
        self.newest: dict[str, int] = {}  # newest stamp per input [ns]
        self.pass_newest: dict[str, int] = {}  # realtime: the newest stamp per input taken in this pass
        self.stale: str | None = None  # realtime: what is stale, while the reference is held
        self.valves_enabled: bool | None = None  # None: not heard yet (the latched value comes on discovery)
        self.mid_run = False  # started after t = 0 (a restart): hold until the valves are known to be enabled

    # --- samples ---------------------------------------------------------------------------------------------
    def take(self, topic: str, got) -> None:
        """A joint_states or wrench sample as ``guard.check`` returned it: ``(stamp_ns, value)``, or None (dropped:
        ``guard.bad`` says why and for which stamp)."""
        store = self.q if topic == T.JOINT_STATES else self.w
        guard, sup = self.host.guard, self.host.sup
        if got is None:
            ns = guard.bad.stamp_ns
            implausible = isinstance(guard.bad, inputs.Implausible)
            fault = implausible and ns is not None and ns > sup.last_ns
            awaited = ns == sup.last_ns + self.host.dt_ns if self.host.mode == "lockstep" else fault
            if not awaited or topic not in self.good or ns in store:
                return
            guard.note(topic, "held")
            store[ns] = self.good[topic]
            if implausible:  # the stream is alive (not stale): its period holds
                self.fault_periods.add(ns)
                self.newest[topic] = max(ns, self.newest.get(topic, ns))
        else:
            ns = got[0]
            store[ns] = self.good[topic] = got[1]
            self.newest[topic] = max(ns, self.newest.get(topic, ns))
        if self.host.mode == "realtime":  # the newest pair of the pass runs after it (after_pass)
            self.pass_newest[topic] = max(ns, self.pass_newest.get(topic, ns))
            return
        self.try_step(ns)

    def valves(self, enabled: bool) -> None:
        """``valves_enabled`` arrived (a change is reported, except the normal start's first true)."""
        if enabled == self.valves_enabled:
            return
        before, self.valves_enabled = self.valves_enabled, enabled
        if before is None and enabled and not self.mid_run:
            return
        name = f"{self.host.name}: valves"
        if enabled:
            self.host.report_status(0, name, "valves enabled: the outer loop goes on from the measured pose; "
                                    f"task time paused {self.host.sup.paused_ns * 1e-9:.3f} s in all", [])
        else:
            self.host.report_status(1, name, "valves disabled: the outer loop holds the measured pose, "
                                    "task time paused", [])

    def after_pass(self) -> None:
        """Realtime: one period per pass, the newest both inputs are in for (a backlog after a stall is not worked
        off: the host steps over the gap); then the stale-input check on the pass's newest samples."""
        if not self.pass_newest:
            return
        both = self.q.keys() & self.w.keys()
        if both:
            self.try_step(max(both))
        for topic, ns in sorted(self.pass_newest.items(), key=lambda kv: kv[1]):
            if ns > self.host.sup.last_ns:
                self.hold_if_stale(topic, ns)
        self.pass_newest.clear()

    # --- periods ---------------------------------------------------------------------------------------------
    def hold_if_stale(self, topic: str, ns: int) -> None:
        """Realtime: the other input is too far behind ``ns``: the held reference for the period after ns."""
        other = T.WRENCH if topic == T.JOINT_STATES else T.JOINT_STATES
        behind = ns - self.newest.get(other, -1 << 62)
        if self.host.sup.last_ns < 0 or behind <= self.input_timeout_ns:
            return
        for store in (self.q, self.w):  # samples that will never be paired
            for old in [s for s in store if s < ns]:
                del store[old]
        if self.stale is None:
            self.stale = f"{other} {behind * 1e-6:.1f} ms behind {topic}" if other in self.newest else f"no {other}"
            self.host.guard.note(other, "stale")
            self.host.report_status(1, f"{self.host.name}: stale input", f"{self.stale}: reference held", [])
        self.host.send_held(ns)

    def try_step(self, ns: int) -> None:
        """Run period ``ns`` if both its samples are in and it is newer than the last one run."""
        if ns not in self.q or ns not in self.w:
            return
        q, w = self.q.pop(ns), self.w.pop(ns)
        faulty = ns in self.fault_periods
        self.fault_periods = {s for s in self.fault_periods if s > ns}
        sup, dt_ns = self.host.sup, self.host.dt_ns
        last_ns = sup.last_ns
        if ns <= last_ns:
            return
        for old in [s for s in self.q if s < ns] + [s for s in self.w if s < ns]:  # realtime: drop stale halves
            self.q.pop(old, None)
            self.w.pop(old, None)
        skipped = (ns - last_ns) // dt_ns - 1 if last_ns >= 0 and self.stale is None else 0
        if self.stale is not None:  # realtime: both inputs are back; the task time skips the held gap
            sup.pause(ns - last_ns - dt_ns)
            self.host.report_status(0, f"{self.host.name}: stale input",
                                    f"inputs fresh; task time paused {sup.paused_ns * 1e-9:.3f} s in all", [])
            self.stale = None
        if last_ns < 0 and round(ns / dt_ns) > 0:
            self.mid_run = True
        self.host.run_period(ns, q, w, self.holds(faulty, first=last_ns < 0), skipped)

    def holds(self, faulty: bool, first: bool) -> bool:
        """Is this period a hold (module docstring)? ``faulty``: one of its samples was implausible; ``first``: no
        period has run yet."""
        if self.valves_enabled is False or faulty:
            return True
        if self.mid_run and (self.valves_enabled is None or first):
            return True
        return bool(self.host.guard.faults.keys() & {T.JOINT_STATES, T.WRENCH})  # a sensor fault lasts
