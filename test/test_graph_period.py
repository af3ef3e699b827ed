"""The graph's one description of a period (topics.PERIOD): consistent in itself, with the topic table, and with
what the engine and the nodes do with it."""

from __future__ import annotations

import numpy as np
import pytest

from kiro_hydraulic import topics as T
from kiro_hydraulic.config import load_config
from kiro_hydraulic.sim import engine


def writer_of(topic: str) -> tuple[int, int]:
    """(index of the step that writes ``topic`` in PERIOD, its stamp offset)."""
    found = [(i, o) for i, s in enumerate(T.PERIOD) for t, o in s.writes if t == topic]
    assert len(found) == 1, f"{topic} has {len(found)} writers in PERIOD"
    return found[0]


def available(step: int, topic: str, offset: int) -> bool:
    """The sample of ``topic`` stamped t_{k+offset} is written before step ``step`` of period k: in an earlier
    period, or in period k by an earlier step."""
    j, w = writer_of(topic)
    written_in = offset - w  # the period (relative to k) whose step j writes that sample
    return written_in < 0 or (written_in == 0 and j < step)


def test_every_read_of_a_period_is_of_a_sample_written_before_it():
    for i, s in enumerate(T.PERIOD):
        for topic, offset in s.reads:
            assert available(i, topic, offset), f"{s.system} reads {topic} at t_k{offset:+d} before it is written"


def test_the_check_catches_a_read_of_the_future():
    # the inner loop on the reference the outer loop writes in this same period, after it: not available
    i = next(i for i, s in enumerate(T.PERIOD) if s.system == T.CONTROLLER)
    assert not available(i, T.JOINT_REFERENCE, 1)
    assert not available(0, T.VALVE_COMMAND, 0)  # the plant's first step cannot read this period's command


def test_the_period_writes_each_topic_once_with_its_publisher_and_reads_what_the_table_says():
    for s in T.PERIOD:
        for topic, _ in s.writes:
            assert T.BY_NAME[topic].publisher == s.system
    per_period = {t.name for t in T.TOPICS if t.rate == "1 kHz"}
    written = {t for s in T.PERIOD for t, _ in s.writes}
    assert written == per_period
    for topic in per_period:
        readers = {s.system for s in T.PERIOD for t, _ in s.reads if t == topic}
        assert readers == set(T.readers(topic)), topic


def test_the_engine_steps_the_systems_in_the_period_order_with_the_reference_one_period_late():
    """The engine's loop, watched: the order its systems run in within a period is PERIOD's, and the reference its
    inner loop gets in period k is the one its outer loop computed in period k − (write offset − read offset)."""
    eng = engine.Engine(load_config("step_wall", overrides={"scenario.duration_s": 0.02}), "tank")
    calls: list[str] = []
    computed, used = [], []
    command, reference, estimate, step = (eng.controller.command, eng.impedance.reference, eng.estimator.step,
                                          eng.plant.step)

    def spy_command(q, z1, p, w, ref, *a, **kw):
        calls.append(T.CONTROLLER)
        used.append(np.array(ref[0]))
        return command(q, z1, p, w, ref, *a, **kw)

    def spy_reference(*a, **kw):
        calls.append(T.IMPEDANCE)
        out = reference(*a, **kw)
        computed.append(np.array(out[0][0]))
        return out

    eng.controller.command, eng.impedance.reference = spy_command, spy_reference
    eng.estimator.step = lambda *a, **kw: (calls.append(T.ESTIMATOR), estimate(*a, **kw))[1]
    eng.plant.step = lambda *a, **kw: (calls.append(T.PLANT), step(*a, **kw))[1]
    eng.run()
    period = [s.system for s in T.PERIOD][1:]  # the plant's publication of m_k is not a call here
    assert calls[:len(period)] == period and calls[len(period):2 * len(period)] == period
    delay = T.write_offset(T.IMPEDANCE, T.JOINT_REFERENCE) - T.read_offset(T.CONTROLLER, T.JOINT_REFERENCE)
    assert delay == 1 and len(used) > 10
    assert all(np.array_equal(used[k], computed[k - delay]) for k in range(delay, len(used)))
    assert not all(np.array_equal(used[k], computed[k]) for k in range(len(used))), "the check can see the delay"


def test_the_lockstep_plant_steps_on_the_reference_the_outer_loop_writes_in_its_period():
    assert T.read_offset(T.PLANT, T.JOINT_REFERENCE) == T.write_offset(T.IMPEDANCE, T.JOINT_REFERENCE)
    assert T.read_offset(T.PLANT, T.VALVE_COMMAND) == T.write_offset(T.CONTROLLER, T.VALVE_COMMAND) == 0


def test_an_unknown_read_is_an_error():
    with pytest.raises(StopIteration):
        T.read_offset(T.ESTIMATOR, T.WRENCH)
