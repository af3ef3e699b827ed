"""Publish-side faults, ROS-free: when each ``graph.inject`` fault is on, and what ``freeze`` and ``offset`` make of a
message's values.

The node that publishes a faulted topic applies these to its messages (nodes/faults.py, on bytes); the engine
applies them to its plant's measurements (:class:`MeasurementFaults`), so ``kiro sim --inject`` and a lockstep
``kiro run --inject`` falsify the same periods by the same amounts. A fault is on from the period T falls in (T
rounded to a period) for DURATION (to the end of the run without one), judged on the stamp of the period being
published.
"""

from __future__ import annotations

import numpy as np

from kiro_hydraulic import topics as T
from kiro_hydraulic.config import Fault

ENGINE_KINDS = ("freeze", "offset")
"""The faults the engine can inject: deterministic on the values (drop and delay act on a network's timing)."""
ENGINE_TOPICS = (T.JOINT_STATES, T.CHAMBER_PRESSURES, T.WRENCH)
"""The topics the engine can falsify: the plant's measurements, which the laws read."""


class ScheduledFault:
    """One fault and its state: ``pending`` -> ``active`` -> ``ended``; ``seen``: messages published while active,
    ``hit``: those dropped, delayed or replaced."""

    def __init__(self, fault: Fault, dt_ns: int):
        self.f = fault
        self.start_ns = int(round(fault.start_s * 1e9 / dt_ns)) * dt_ns
        self.end_ns = None if fault.duration_s is None else self.start_ns + int(round(fault.duration_s * 1e9))
        self.state = "pending"
        self.seen = 0
        self.hit = 0
        self.started_s: float | None = None
        self.ended_s: float | None = None

    def starts(self, now_ns: int) -> bool:
        """Pending and due at ``now_ns`` [ns]: it is active from now on (True once)."""
        if self.state != "pending" or now_ns < self.start_ns:
            return False
        self.state, self.started_s = "active", round(now_ns * 1e-9, 6)
        return True

    def ends(self, now_ns: int) -> bool:
        """Active and over at ``now_ns`` [ns]: it has ended (True once)."""
        if self.state != "active" or self.end_ns is None or now_ns < self.end_ns:
            return False
        self.state, self.ended_s = "ended", round(now_ns * 1e-9, 6)
        return True

    def stop(self, now_ns: int) -> bool:
        """The run ends at ``now_ns`` [ns]: an active fault ends with it (True)."""
        if self.state != "active":
            return False
        self.state, self.ended_s = "ended", round(now_ns * 1e-9, 6)
        return True

    def describe(self) -> str:
        f = self.f
        if f.kind == "drop":
            what = f"{f.value:.0%} of messages dropped"
        elif f.kind == "delay":
            what = f"messages delayed {f.value:g} s"
        elif f.kind == "offset":
            what = f"{f.value:g} added to every value"
        else:
            what = "last value repeated, fresh stamps"
        until = f"{f.duration_s:g} s" if f.duration_s is not None else "the end of the run"
        return f"{f.kind} {f.topic} from {f.start_s:g} s for {until}: {what}"

    def summary(self, node: str) -> dict:
        return {"kind": self.f.kind, "topic": self.f.topic, "node": node, "spec": self.f.text(),
                "at_s": self.f.start_s, "started_s": self.started_s, "ended_s": self.ended_s,
                "messages": self.seen, "affected": self.hit}


def offset_values(topic: str, values: list, value: float) -> list:
    """A message's decoded ``values`` (``topics.DECODE`` without the stamp) with ``value`` added to its angles
    (joint_states [rad]), forces (wrench [N]) or pressures (both chambers [Pa])."""
    values = list(values)
    if topic == T.JOINT_STATES:
        values[0] = values[0] + value
    elif topic == T.WRENCH:
        values[0] = np.concatenate([values[0][:3] + value, values[0][3:]])
    else:
        values = [p + value for p in values]
    return values


class MeasurementFaults:
    """The engine's plant publishing through ``faults`` (freeze and offset on :data:`ENGINE_TOPICS`): what each
    period's measurement looks like to the laws and in the bag, as the lockstep plant node publishes it."""

    def __init__(self, faults: tuple[Fault, ...], dt_ns: int):
        bad = [f.text() for f in faults if f.kind not in ENGINE_KINDS or f.topic not in ENGINE_TOPICS]
        if bad:
            raise ValueError(f"{', '.join(bad)}: the engine injects only {' and '.join(ENGINE_KINDS)} on "
                             f"{', '.join(ENGINE_TOPICS)}")
        self.by_topic = {t: [ScheduledFault(f, dt_ns) for f in faults if f.topic == t] for t in ENGINE_TOPICS}
        self.by_topic = {t: fs for t, fs in self.by_topic.items() if fs}
        self.last: dict[str, list] = {}  # topic -> the values last published outside a freeze
        self.frozen: dict[str, list | None] = {}

    def publish(self, ns: int, topic: str, values: list) -> list:
        """The values published for period ``ns`` [ns] on ``topic`` in place of the measured ``values``."""
        faults = self.by_topic.get(topic)
        if not faults:
            return values
        for a in faults:
            if a.starts(ns) and a.f.kind == "freeze":
                self.frozen[topic] = None
            a.ends(ns)
        freezing = False
        for a in faults:
            if a.state != "active":
                continue
            a.seen += 1
            a.hit += 1
            if a.f.kind == "freeze":
                freezing = True
                if self.frozen.get(topic) is None:
                    self.frozen[topic] = self.last.get(topic, values)
                values = self.frozen[topic]
            else:
                values = offset_values(topic, values, a.f.value)
        if not freezing:
            self.last[topic] = values
        return values

    def finish(self, ns: int) -> None:
        """The run's last period was ``ns`` [ns]: the faults still on end with it."""
        for fs in self.by_topic.values():
            for a in fs:
                a.stop(ns)

    def summaries(self) -> list[dict]:
        """Each fault's figures, as ``kiro run`` lists the plant's (``injections``)."""
        return [a.summary(T.PLANT) for fs in self.by_topic.values() for a in fs]
