"""The estimator's supervision (runtime/estimator.py), without rclpy: gaps, restarts and the frozen-sensor policy
against a bare LevantDifferentiator stepped by hand (the reference), and the engine stepping the same policy."""

from __future__ import annotations

import numpy as np
import pytest

from kiro_hydraulic.config import load_config
from kiro_hydraulic.control.soed import LevantDifferentiator
from kiro_hydraulic.runtime.estimator import EstimatorSupervisor

CFG = load_config("step_wall")
DT_NS = int(round(float(CFG["plant.dt_s"]) * 1e9))
TIMEOUT_NS = int(float(CFG["graph.input_timeout_s"]) * 1e9)


def angles(k: int) -> np.ndarray:
    """A moving arm: six joints on slow sines [rad] (never two equal samples)."""
    t = k * DT_NS * 1e-9
    return 0.3 * np.sin(2.0 * t + np.arange(6)) + 0.01 * t


def reference() -> LevantDifferentiator:
    return LevantDifferentiator(6, np.asarray(CFG["estimator.lipschitz_rad_s3"]), float(CFG["plant.dt_s"]))


def test_a_clean_stream_is_the_bare_differentiator_bit_for_bit_with_no_events():
    sup, ref = EstimatorSupervisor(CFG, withhold_frozen=True), reference()
    ref.reset(angles(0))
    for k in range(200):
        out, events = sup.step(k * DT_NS, angles(k))
        want = ref.step(angles(k))
        assert not events and out.ns == k * DT_NS
        assert all(np.array_equal(a, b) for a, b in zip((out.z0, out.z1, out.z2), want, strict=True))


def test_a_short_gap_is_counted_and_stepped_across_once():
    sup, ref = EstimatorSupervisor(CFG, withhold_frozen=True), reference()
    ref.reset(angles(0))
    for k in range(50):
        sup.step(k * DT_NS, angles(k))
        ref.step(angles(k))
    out, events = sup.step(54 * DT_NS, angles(54))  # 50..53 never arrived
    assert [(e.kind, e.value) for e in events] == [("gap", 1), ("missing", 4)]
    want = ref.step(angles(54), 5 * DT_NS * 1e-9)
    assert np.array_equal(out.z1, want[1])


def test_measurements_the_caller_skipped_are_not_counted_missing():
    sup = EstimatorSupervisor(CFG, withhold_frozen=True)
    for k in range(10):
        sup.step(k * DT_NS, angles(k))
    _out, events = sup.step(13 * DT_NS, angles(13), skipped=3)  # 10..12 arrived, left out: not a gap
    assert not [e for e in events if e.kind in ("gap", "missing")]


def test_a_gap_longer_than_the_input_timeout_restarts_the_differentiator_at_the_new_sample():
    sup = EstimatorSupervisor(CFG, withhold_frozen=True)
    for k in range(50):
        sup.step(k * DT_NS, angles(k))
    k = 50 + TIMEOUT_NS // DT_NS + 5
    out, events = sup.step(k * DT_NS, angles(k))
    assert "restart after gap" in [e.kind for e in events]
    fresh = reference()
    fresh.reset(angles(k))
    want = fresh.step(angles(k))
    assert all(np.array_equal(a, b) for a, b in zip((out.z0, out.z1, out.z2), want, strict=True))


@pytest.mark.parametrize("withhold", [True, False], ids=["realtime", "lockstep"])
def test_a_frozen_encoder_is_reported_once_withheld_in_realtime_and_restarts_when_it_moves(withhold):
    sup = EstimatorSupervisor(CFG, withhold_frozen=withhold)
    for k in range(100):
        sup.step(k * DT_NS, angles(k))
    stuck, seen, outs = angles(99), [], []
    n_frozen = TIMEOUT_NS // DT_NS + 20
    for k in range(100, 100 + n_frozen):
        out, events = sup.step(k * DT_NS, stuck)
        seen += [(k, e.kind, e.value) for e in events]
        outs.append(out)
    frozen = [s for s in seen if s[1] == "frozen"]
    assert len(frozen) == 1, seen  # once, not every period
    k_frozen = frozen[0][0]
    assert (k_frozen - 99) * DT_NS > TIMEOUT_NS >= (k_frozen - 100) * DT_NS  # just past the timeout
    assert frozen[0][2] == pytest.approx((k_frozen - 99) * DT_NS * 1e-6)  # how long [ms]
    after = outs[k_frozen - 100:]
    assert all(o is None for o in after) if withhold else all(o is not None for o in after)
    k = 100 + n_frozen
    out, events = sup.step(k * DT_NS, angles(k))
    assert [e.kind for e in events] == ["moving again"]
    fresh = reference()
    fresh.reset(angles(k))
    assert np.array_equal(out.z1, fresh.step(angles(k))[1]) and not out.z1.any()  # restarted: no velocity yet


def test_the_engine_steps_the_same_supervisor_the_node_does():
    """The engine's estimate is the supervisor's (a frozen or gapped stream would act in it as in the node)."""
    from kiro_hydraulic.sim.engine import Engine

    eng = Engine(load_config("step_wall", overrides={"scenario.duration_s": 0.05}), "tank")
    assert isinstance(eng.estimator, EstimatorSupervisor) and not eng.estimator.withhold_frozen
    tr, _timing = eng.run()
    sup = EstimatorSupervisor(CFG, withhold_frozen=False)
    for k in range(eng.n_steps):
        out, _ = sup.step(k * eng.dt_ns, tr.q[k])
        assert np.array_equal(out.z1, tr.qd_est[k]), k


def test_a_freeze_is_timed_from_the_last_change_received_even_when_that_sample_was_not_estimated():
    """Realtime estimates the newest sample of a pass; the ones behind it are observed only. A freeze whose last
    moving sample was skipped is still detected graph.input_timeout_s after that sample, not a pass later."""
    sup = EstimatorSupervisor(CFG, withhold_frozen=True)
    for k in range(10):
        sup.step(k * DT_NS, angles(k))
    sup.observe(10 * DT_NS, angles(10))  # the last moving sample, behind the newest of its pass
    first = None
    for k in range(11, 120):  # the stream repeats it from here on
        out, events = sup.step(k * DT_NS, angles(10), skipped=1 if k == 11 else 0)
        if any(e.kind == "frozen" for e in events):
            first = k
            break
        assert out is not None
    assert first == 10 + TIMEOUT_NS // DT_NS + 1
