"""kiro_controller's input handling (runtime/controller_inputs.py) without rclpy: which samples make a lockstep
period, the last good value for a malformed one, the skip to the newest complete period, the estimate fallback;
the realtime tick's stale-input check. The host is a fake that records what the law and the reports get; the
bytes are the topic table's own encoders, as the plant, estimator and impedance node send them."""

from __future__ import annotations

import time

import numpy as np
from fake_host import FakeReporter

from kiro_hydraulic import topics as T
from kiro_hydraulic.config import load_config
from kiro_hydraulic.model.plant import Plant
from kiro_hydraulic.nodes.stats import TimingStats
from kiro_hydraulic.runtime.controller_inputs import LockstepInputs, RealtimeInputs
from kiro_hydraulic.runtime.inputs import InputGuard

CFG = load_config("step_wall")
DT = float(CFG["plant.dt_s"])
DT_NS = int(round(DT * 1e9))
M0 = Plant(CFG).reset()


class Clock:
    """A monotonic clock [s] the test moves by hand."""

    def __init__(self):
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


class Host(FakeReporter):
    """A :class:`~kiro_hydraulic.runtime.controller_inputs.ControllerHost` that keeps what it is given."""

    name = "kiro_controller"

    def __init__(self):
        super().__init__()
        self.cfg, self.dt, self.dt_ns, self.t_ns = CFG, DT, DT_NS, 0
        self.computed: list[tuple[int, tuple]] = []  # (t_ns, (q, src_ns, p, w, z1, r))
        self.sent: list[tuple[int, np.ndarray]] = []  # publish_u
        self.resets = 0
        self.polls = 0
        self.stats = TimingStats(DT)
        self.guard = InputGuard(self, float(CFG["graph.fault_report_period_s"]), CFG)
        host = self

        class Sup:
            def reset(self):
                host.resets += 1

        self.sup = Sup()

    def compute(self, q, src_ns, p, w, z1, r) -> None:
        self.computed.append((self.t_ns, (q, src_ns, p, w, z1, r)))

    def publish_u(self, u, src_ns) -> None:
        self.sent.append((self.t_ns, u))

    def housekeeping(self) -> None:
        pass

    def poll(self) -> None:
        self.polls += 1


def q_of(k: int) -> np.ndarray:
    return M0.q + 1e-5 * k


def wrench_of(k: int) -> np.ndarray:
    return np.array([50.0 + k, 0, 0, 0, 0, 0])


class Feed:
    """Sends period k's five inputs (or some of them) to ``inputs``, each with a DDS source time [ns] that grows
    in send order (the plant sends joint_states, then chamber_pressures)."""

    def __init__(self, inputs):
        self.inputs = inputs
        self.src = 1_000_000

    def _info(self) -> dict:
        self.src += 1000
        return {"source_timestamp": self.src}

    def joint_states(self, k, q=None):
        self.inputs.on_joint_states(T.ENCODE[T.JOINT_STATES](k * DT_NS, q_of(k) if q is None else q, np.zeros(6)),
                                    self._info())

    def pressures(self, k, p1=None):
        p1 = M0.p1 if p1 is None else p1
        self.inputs.on_pressures(T.ENCODE[T.CHAMBER_PRESSURES](k * DT_NS, p1, M0.p2), self._info())

    def wrench(self, k):
        self.inputs.on_wrench(T.ENCODE[T.WRENCH](k * DT_NS, wrench_of(k)), self._info())

    def estimate(self, k):
        z = np.full(6, 0.01 * k)
        self.inputs.on_estimate(T.ENCODE[T.ESTIMATED](k * DT_NS, q_of(k), z, np.zeros(6)), self._info())

    def reference(self, k):
        self.inputs.on_reference(T.ENCODE[T.JOINT_REFERENCE](k * DT_NS, q_of(k) + 0.01, np.zeros(6), np.zeros(6)),
                                 self._info())

    def period(self, k, order=("reference", "estimate", "joint_states", "pressures", "wrench"), skip=()):
        for name in order:
            if name not in skip:
                getattr(self, name)(k)


def lockstep():
    host = Host()
    clock = Clock()
    inputs = LockstepInputs(host, clock)
    return host, inputs, Feed(inputs), clock


def test_a_lockstep_period_is_computed_once_all_five_inputs_are_in_whatever_their_order():
    host, _inputs, feed, _ = lockstep()
    feed.period(0, order=("wrench", "reference", "joint_states"))
    assert host.computed == []
    feed.pressures(0)
    assert host.computed == []  # the estimate is still out
    feed.estimate(0)
    (t_ns, (q, _src, p, w, z1, r)), = host.computed
    assert t_ns == 0 and np.array_equal(q, q_of(0)) and np.array_equal(w, wrench_of(0))
    assert np.array_equal(p[0], M0.p1) and np.array_equal(z1, np.zeros(6)) and np.array_equal(r[0], q_of(0) + 0.01)
    for k in (1, 2):
        feed.period(k)
    assert [t for t, _ in host.computed] == [0, DT_NS, 2 * DT_NS]
    assert np.array_equal(host.computed[2][1][4], np.full(6, 0.02))  # period 2's own estimate


def test_the_pressures_of_a_period_are_the_first_sent_after_its_joint_states():
    host, _inputs, feed, _ = lockstep()
    feed.pressures(0, M0.p1 + 1000.0)  # sent before period 0's joint_states: an earlier period's
    feed.period(0, order=("reference", "estimate", "joint_states", "wrench"))
    assert host.computed == []
    feed.pressures(0)
    (_t, (_q, _src, p, *_)), = host.computed
    assert np.array_equal(p[0], M0.p1)


def test_a_malformed_input_of_the_awaited_period_stands_in_with_the_last_good_value():
    host, inputs, feed, _ = lockstep()
    feed.period(0)
    feed.period(1, skip=("wrench",))
    bad = T.ENCODE[T.WRENCH](1 * DT_NS, wrench_of(1))[:-8]  # truncated
    inputs.on_wrench(bad, feed._info())
    assert [t for t, _ in host.computed] == [0, DT_NS]
    assert np.array_equal(host.computed[1][1][3], wrench_of(0))  # period 0's wrench held
    assert host.guard.counts["wrench: held"] == 1


def test_a_period_that_can_no_longer_complete_is_skipped_to_the_newest_complete_one():
    host, inputs, feed, _ = lockstep()
    feed.period(0)
    feed.period(1, skip=("estimate",))  # period 1 never gets its estimate
    feed.period(2, skip=("estimate",))
    feed.period(3)
    assert [t for t, _ in host.computed] == [0, 3 * DT_NS]
    assert host.guard.counts["joint_states: periods skipped"] == 2 and inputs.k == 4


def test_without_estimates_for_the_fallback_time_the_law_runs_on_backward_differences_until_they_are_back():
    host, inputs, feed, clock = lockstep()
    fallback = float(CFG["graph.estimate_fallback_s"])
    feed.period(0)
    feed.period(1, skip=("estimate",))
    inputs.after_pass()
    clock.now += fallback * 0.9
    inputs.after_pass()
    assert len(host.computed) == 1  # still waiting
    clock.now += fallback * 0.2
    inputs.after_pass()
    assert len(host.computed) == 2 and host.statuses[-1][:2] == (1, "kiro_controller: estimate")
    z1 = host.computed[1][1][4]
    assert np.allclose(z1, (q_of(1) - q_of(0)) / DT)  # (q_k - q_{k-1}) / dt
    feed.period(2, skip=("estimate",))  # no wait any more
    assert len(host.computed) == 3 and host.guard.counts[f"{T.ESTIMATED}: missing"] == 1
    feed.estimate(2)  # the estimate of the previous period: back
    assert host.statuses[-1] == (0, "kiro_controller: estimate", "estimates back at step 2")
    feed.period(3, skip=("estimate",))
    assert len(host.computed) == 3  # waits for the estimate again
    feed.estimate(3)
    assert len(host.computed) == 4


def test_a_realtime_tick_with_a_stale_estimate_sends_zero_and_the_law_restarts_when_inputs_are_fresh():
    host, clock = Host(), Clock()
    inputs = RealtimeInputs(host, clock)
    feed = Feed(inputs)
    timeout = float(CFG["graph.input_timeout_s"])
    lag = int(round(timeout / DT)) + 5

    def tick(k, skip=()):
        feed.period(k, skip=skip)
        clock.now += DT
        inputs.after_pass()

    feed.src = time.time_ns()  # the tick idles on a joint_states older than STALE_S of the system clock
    tick(0)
    assert len(host.computed) == 1 and host.polls >= 1
    for k in range(1, lag + 1):
        tick(k, skip=("estimate",))
    assert host.sent and not np.any(host.sent[-1][1])  # zero command
    assert (1, "kiro_controller: stale input") == host.statuses[-1][:2]
    assert host.statuses[-1][2].startswith(f"{T.ESTIMATED} ")
    resets = host.resets
    tick(lag + 1)
    assert host.statuses[-1] == (0, "kiro_controller: stale input", "inputs fresh") and host.resets == resets + 1
    assert host.computed[-1][0] == (lag + 1) * DT_NS
