"""The plant's period loop (runtime/plant_loop.py) without rclpy, on a fake clock: lockstep steps each period on
its own command, trips when none comes within the timeout, paces the tripped periods by the impedance node (or one
period of wall time while it is silent), and resumes on the command of the current period; realtime publishes on
the clock's deadlines, integrates the periods a stall missed without publishing them, and centres a stale command.
The host is a fake whose "controller" and "impedance node" answer each published period after a latency."""

from __future__ import annotations

import numpy as np
import pytest

from kiro_hydraulic.nodes.stats import TimingStats
from kiro_hydraulic.runtime import plant_loop
from kiro_hydraulic.runtime.plant import LockstepWatchdog, ValveWatchdog

DT = 0.001
DT_NS = 1_000_000
LATENCY = 2e-4  # [s] from the publication of m_k to u_k and r_{k+1}
WAIT_S = 2.0  # graph.lockstep_cmd_timeout_s


class Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def u_of(k: int) -> np.ndarray:
    return np.full(6, 0.001 * (k + 1))


class Host:
    """A :class:`~kiro_hydraulic.runtime.plant_loop.PlantHost` with scripted peers. ``controller(k)``: whether
    the controller answers period k (lockstep: with u_k; a returning one first sends a command of an older period);
    ``impedance(k)``: whether the impedance node answers it; ``stall``: period -> seconds the step of that period
    takes (realtime: a descheduled process)."""

    def __init__(self, mode: str, n_steps: int, controller=lambda k: True, impedance=lambda k: True, stall=None):
        self.clock = Clock()
        self.mode, self.running, self.k, self.dt, self.dt_ns, self.n_steps = mode, True, -1, DT, DT_NS, n_steps
        self.ref_ahead, self.cmd, self.heard_cmd, self.ref_ns, self.skipped = 1, None, False, -1, 0
        self.watchdog = LockstepWatchdog() if mode == "lockstep" else ValveWatchdog(0.005, 0.1)
        self.stats = TimingStats(DT)
        self.ages: list[float] = []
        self.controller, self.impedance, self.stall = controller, impedance, stall or {}
        self.published: list[tuple[int, float]] = []  # (k, clock)
        self.applied: list[np.ndarray] = []  # the command of each integrated period
        self.events: list[tuple[int, str]] = []  # (k, watchdog event)
        self.errors: list[str] = []
        self.pending: list[tuple[float, str, int]] = []  # (arrival time, "old" | "u" | "r", period)
        self.silent_before = False

    # the plant
    def reset(self):
        return 0

    def step(self, u):
        self.applied.append(np.array(u))
        self.clock.now += self.stall.get(self.k, 0.0)
        return self.k + 1

    def publish(self, m) -> bool:
        assert m == self.k, "the measurement published is the period's"
        now = self.clock.now
        self.published.append((self.k, now))
        k = self.k
        if self.controller(k):
            back = self.silent_before and self.mode == "lockstep"  # a restarted controller: its backlog first,
            if back:  # so u_k comes after the impedance's answer
                self.pending.append((now + LATENCY / 2, "old", k - 3))
            self.pending.append((now + (3 * LATENCY if back else LATENCY), "u", k))
        self.silent_before = not self.controller(k)
        if self.impedance(k):
            self.pending.append((now + LATENCY, "r", k + 1))
        if self.mode == "realtime":  # realtime: the inputs arrive within the period, taken at the next poll
            self.deliver(now + DT)
        return True

    # the wait set
    def deliver(self, until: float) -> None:
        for item in sorted(p for p in self.pending if p[0] <= until):
            self.pending.remove(item)
            t, kind, k = item
            if kind == "r":
                self.ref_ns = max(self.ref_ns, k * DT_NS)
            else:
                self.heard_cmd = True
                if self.mode == "realtime" or (kind == "u" and k == self.k):
                    self.cmd = (u_of(k), int(t * 1e9))

    def spin_once(self, timeout_s: float) -> None:
        due = [p[0] for p in self.pending if p[0] <= self.clock.now + timeout_s]
        self.clock.now = min(due) if due else self.clock.now + timeout_s
        self.deliver(self.clock.now)

    def poll(self) -> None:
        pass

    def housekeeping(self) -> None:
        pass

    def report_watchdog(self, events, age_s) -> None:
        self.events += [(self.k, e) for e in events]

    def log_error(self, message) -> None:
        self.errors.append(message)


def lockstep(host: Host) -> Host:
    plant_loop.run_lockstep(host, WAIT_S, host.clock)
    return host


def realtime(host: Host) -> Host:
    plant_loop.run_realtime(host, host.clock, wall_ns=lambda: int(host.clock.now * 1e9))
    return host


def test_lockstep_steps_every_period_on_its_own_command_as_soon_as_it_is_in():
    h = lockstep(Host("lockstep", 50))
    assert [k for k, _ in h.published] == list(range(50))
    assert all(np.array_equal(u, u_of(k)) for k, u in enumerate(h.applied)) and len(h.applied) == 49
    assert h.events == [] and h.watchdog.trips == 0
    gaps = np.diff([t for _, t in h.published])
    assert gaps == pytest.approx(np.full(49, LATENCY)), "no wait beyond the answer"


def test_lockstep_trips_without_a_command_paces_by_the_impedance_and_resumes_on_the_current_periods_command():
    h = lockstep(Host("lockstep", 60, controller=lambda k: not 10 <= k < 30))
    assert h.events == [(10, "disabled"), (30, "enabled")] and h.watchdog.trips == 1 and h.watchdog.resumes == 1
    assert len(h.errors) == 1 and "step 10" in h.errors[0]
    t = dict(h.published)
    assert t[11] - t[10] == pytest.approx(WAIT_S), "the trip waited the timeout for u_10"
    assert all(t[k + 1] - t[k] == pytest.approx(LATENCY) for k in range(11, 29)), "tripped: in step with the impedance"
    assert all(not h.applied[k].any() for k in range(10, 30)), "valves centred while tripped"
    assert np.array_equal(h.applied[30], u_of(30)), "the resume waits for the command of its own period"
    assert t[31] - t[30] == pytest.approx(3 * LATENCY)
    assert [k for k, _ in h.published] == list(range(60))


def test_lockstep_tripped_with_the_impedance_silent_steps_at_one_period_of_wall_time():
    h = lockstep(Host("lockstep", 40, controller=lambda k: k < 10, impedance=lambda k: k < 12))
    t = dict(h.published)
    assert h.events == [(10, "disabled")]
    assert all(t[k + 1] - t[k] == pytest.approx(DT) for k in range(14, 39)), [t[k + 1] - t[k] for k in range(12, 20)]


def test_realtime_publishes_on_the_clocks_deadlines_and_integrates_a_stall_unpublished():
    h = realtime(Host("realtime", 100, stall={40: 4.5 * DT}))  # period 40's step ends at t0 + 44.5 dt
    t0 = h.published[0][1]
    ks = [k for k, _ in h.published]
    assert ks == list(range(41)) + list(range(44, 100)), "periods 41-43 were past when the stall ended"
    assert all(t == pytest.approx(t0 + k * DT) for k, t in h.published if k <= 40 or k > 44)
    assert h.published[41][1] == pytest.approx(t0 + 44.5 * DT), "m_44 at once, not at its deadline's next pass"
    assert h.skipped == 3 and h.stats.missed == 3
    assert len(h.applied) == 99, "every period integrated, the skipped ones too"
    assert all(np.array_equal(h.applied[k], u_of(40)) for k in range(41, 44)), "the command in force, held"
    assert h.events == [], "u_40 is younger than the command timeout throughout"


def test_realtime_centres_the_valves_once_the_newest_command_is_older_than_the_timeout():
    h = realtime(Host("realtime", 200, controller=lambda k: k < 50))
    centred = [k for k, u in enumerate(h.applied) if not u.any()]
    assert centred[0] in (55, 56) and centred == list(range(centred[0], 199)), centred[:3]
    assert (centred[0], "tripped") in h.events and any(e == "disabled" for _, e in h.events)
