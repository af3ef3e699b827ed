"""``kiro sim --inject``: the engine falsifies its plant's measurements as the plant node publishes them and runs
the nodes' supervision on them (runtime/), so the faults act: the laws see the frozen or lying samples, the
lying ones are held and make the controller centre the valves and the outer loop hold with its task time paused.
The reference for each run is the same engine's clean run (the equality with the lockstep graph is in
test_nodes_lockstep.py)."""

from __future__ import annotations

import numpy as np
import pytest

from kiro_hydraulic.config import load_config
from kiro_hydraulic.sim.engine import Engine

DURATION = 1.9  # case 1 is in steady contact from ~1.5 s: the faults below come at 1.6 s
CFG = load_config("step_wall", overrides={"scenario.duration_s": DURATION})
DT = float(CFG["plant.dt_s"])
CLEAR = int(round(float(CFG["sensors.fault_clear_s"]) / DT))


def run(spec: str = ""):
    eng = Engine(CFG.with_overrides({"graph.inject": spec}))
    tr, info = eng.run()
    return eng, tr, info


@pytest.fixture(scope="module")
def clean():
    return run()[1]


def test_a_clean_engine_reports_no_injection(clean):
    eng, tr, info = run()
    assert "injections" not in info and np.array_equal(tr.valve, clean.valve)


def test_a_frozen_wrench_repeats_the_last_sample_and_the_laws_act_on_it(clean):
    _eng, tr, info = run("freeze:wrench@1.6:0.1")
    k0, k1 = 1600, 1700
    assert np.array_equal(tr.wrench[k0:k1], np.repeat(clean.wrench[k0 - 1:k0], k1 - k0, axis=0))
    assert np.array_equal(tr.valve[:k0], clean.valve[:k0])  # nothing before T
    assert not np.array_equal(tr.valve[k0 + 1:k1], clean.valve[k0 + 1:k1])  # the laws saw the frozen wrench
    (inj,) = info["injections"]
    assert (inj["kind"], inj["started_s"], inj["ended_s"], inj["affected"]) == ("freeze", 1.6, 1.7, k1 - k0)
    assert info["input_events"] == {} and info["statuses"] == []  # a frozen wrench is plausible: no fault


def test_a_lying_force_sensor_centres_the_valves_and_holds_the_outer_loop_until_it_has_been_plausible_20_ms(clean):
    eng, tr, info = run("offset:wrench@1.6:1e9:0.05")
    k0, k1 = 1600, 1650 + CLEAR  # the lie, then the plausible run that ends the fault
    assert tr.wrench[k0:1650, 0].min() > 1e9  # the bag has what was published
    assert np.array_equal(tr.valve[:k0], clean.valve[:k0])
    assert not tr.valve[k0:k1].any()  # centred, every period of the fault
    assert np.abs(tr.valve[k1]).max() > 0  # the law runs again
    assert np.ptp(tr.x_desired[k0 - 1:k1], axis=0).max() < 1e-12  # the task time stood still (z moves 20 um/ms)
    assert eng.impedance.paused_ns == (k1 - k0) * eng.dt_ns
    assert info["input_events"] == {"wrench: force beyond rated range": 50, "wrench: held": 50}
    assert [(st[0], st[1]) for st in info["statuses"]] == [(1.6, 2), (round(k1 * DT, 6), 0)]


def test_a_frozen_encoder_longer_than_the_input_timeout_is_reported_and_the_estimates_go_on():
    _eng, tr, info = run("freeze:joint_states@1.6:0.1")
    assert info["input_events"] == {"joint_states: frozen": 1}
    assert np.ptp(tr.q[1600:1700], axis=0).max() == 0 and np.isfinite(tr.qd_est).all()
