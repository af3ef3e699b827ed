"""Message fault injection (docs/decisions/0004-fault-injection.md): drop, delay and freeze a topic in a running graph.

Each test runs the graph as `kiro run` does (run_graph: real node processes and the recorder) with
one ``graph.inject`` spec and reads the effect back from the recorded bag: the messages themselves,
the receivers' reactions and the ``<node>: inject`` start/end statuses on /diagnostics. Bad
``--inject`` specs are refused by `kiro run` with one line and exit 2.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from mcap.reader import make_reader
from rclpy.serialization import deserialize_message
from ros_procs import ROOT, ros_env

from kiro_hydraulic import topics as T
from kiro_hydraulic.bag import wire
from kiro_hydraulic.bag.msgdefs import message_class
from kiro_hydraulic.config import load_config
from kiro_hydraulic.launcher.run import graph_overrides, run_graph

pytestmark = pytest.mark.graph
MS = 1_000_000


def run(tmp_path, spec: str, mode: str = "realtime", duration: float = 3.0):
    """Run the graph with ``spec``; (result, topic -> [(log time ns, bytes)]) from the recorder's bag, each
    topic in the order the recorder received it (log time: the sim time at reception; in realtime sim time
    runs with the wall clock). The recorder runs at the graph's real-time priority (decision 0010), so it
    sees every sample; a test subscriber at normal priority beside a real-time graph is not guaranteed to."""
    cfg = load_config("step_wall", overrides=graph_overrides({"scenario.duration_s": duration, "graph.inject": spec,
                                                              "graph.fault_report_period_s": 0.2},
                                                             "tank", mode, True))
    msgs: dict[str, list[tuple[int, bytes]]] = {}
    bag = tmp_path / "run.mcap"
    result = run_graph(cfg, str(bag), tmp_path)
    assert result["returncodes"]["kiro_plant"] == 0
    with open(bag, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(log_time_order=False):
            topic = channel.topic if channel.topic in (T.CLOCK, T.DIAGNOSTICS) else channel.topic.lstrip("/")
            msgs.setdefault(topic, []).append((message.log_time, bytes(message.data)))
    return result, msgs


def statuses(msgs, name_end: str) -> list[tuple[int, str, dict]]:
    """(level, message, values) of every /diagnostics status whose name ends with ``name_end``."""
    cls = message_class("diagnostic_msgs/msg/DiagnosticArray")
    out = []
    for _, buf in msgs.get(T.DIAGNOSTICS, []):
        for st in deserialize_message(buf, cls).status:
            if st.name.endswith(name_end):
                level = int.from_bytes(st.level, "little") if isinstance(st.level, bytes) else int(st.level)
                out.append((level, st.message, {kv.key: kv.value for kv in st.values}))
    return out


def injection(result, node: str) -> dict:
    (one,) = result["timing"][node]["injections"]
    return one


def assert_started_and_ended(msgs, node: str, spec: str) -> None:
    seen = [(lvl, m) for lvl, m, v in statuses(msgs, f"{node}: inject") if v.get("spec") == spec]
    assert any(lvl == 1 and m.endswith("started") for lvl, m in seen), seen
    assert any(lvl == 0 and "ended" in m for lvl, m in seen), seen


def published(msgs, topic: str) -> np.ndarray:
    """The periods [ns] the realtime plant published: the stamps of ``topic``, a reliable stream the test does not
    fault (not /clock: best effort, the recorder may miss some). Behind the wall clock the plant integrates the
    periods it missed and publishes only the present one (decision 0023), so on a loaded machine some periods are
    never published, by design; the tests count against the published ones."""
    return np.array(sorted({wire.stamp_ns(b) for _, b in msgs[topic]}))


def test_drop_withholds_about_the_fraction_and_the_estimator_counts_every_missing_period(tmp_path):
    spec = "drop:joint_states@1:0.3"
    result, msgs = run(tmp_path, spec)
    inj = injection(result, "kiro_plant")
    sent = published(msgs, T.WRENCH)
    window = np.sum(sent >= 1000 * MS)
    assert inj["messages"] == window  # stamps 1.000 .. 3.000 s the plant published
    assert window >= 2001 - result["timing"]["kiro_plant"]["skipped_periods"]
    dropped = inj["affected"]
    # each message is dropped with probability 0.3 (seeded, but how many the plant publishes depends on the
    # machine: behind the wall clock it publishes only the present period). Within 5 binomial sigmas: +-0.05 at the
    # 2001 messages of a run that keeps up, +-0.09 at the 645 of an overloaded fresh-clone run (156 dropped, 0.242)
    tol = 5 * np.sqrt(0.3 * 0.7 / inj["messages"])
    assert abs(dropped / inj["messages"] - 0.3) < tol, (dropped, inj["messages"], tol)
    stamps = np.array([wire.stamp_ns(b) for _, b in msgs[T.JOINT_STATES]])
    assert np.sum(stamps < 1000 * MS) == np.sum(sent < 1000 * MS)  # nothing dropped before T
    # the bag lacks exactly what was dropped (the recorder itself loses nothing)
    assert len(stamps) == len(sent) - dropped
    assert abs(np.sum(stamps >= 1000 * MS) / window - 0.7) < tol
    # the receiver: the estimator's last inputs report counts every missing period. It estimates every period
    # it received (its estimates carry the stamps), so what it missed is known from the bag: the dropped ones,
    # and on a machine where the graph needs more CPU than there is, what it lost itself by lagging more than
    # the writer's history (1 s) behind
    est = statuses(msgs, "kiro_estimator: inputs")
    assert est, "no estimator inputs status in the bag"
    got = np.array(sorted({wire.stamp_ns(b) for _, b in msgs[T.ESTIMATED]}))
    assert not set(got) - set(stamps)  # it estimated only what was sent
    missed = (got[-1] - got[0]) // MS + 1 - len(got)
    assert missed >= np.setdiff1d(np.arange(got[0], got[-1] + 1, MS), stamps).size  # every dropped one
    # what it did not estimate either never came (missing) or came in a pass behind a newer one (skipped: realtime
    # estimates the newest of a pass, decision 0023)
    # (the measurements before its first estimate were received in its first pass, behind the newest: skipped. A
    # burst at the start, e.g. 0-2 ms in one pass, made the first estimate 2 ms and the count 2 above the range's)
    first = np.sum(stamps < got[0])
    counts = est[-1][2]
    counted = int(counts["joint_states: missing"]) + int(counts.get("joint_states: skipped (estimated past)", 0))
    assert counted == missed + first, (counted, missed, first)
    assert "joint_states: frozen" not in est[-1][2]
    assert_started_and_ended(msgs, "kiro_plant", spec)


def test_delay_holds_messages_back_in_order_and_the_receiver_sees_their_age(tmp_path):
    spec = "delay:wrench@1:0.2:1"
    result, msgs = run(tmp_path, spec)  # the recorder's reception times (sim time, with the wall clock)
    inj = injection(result, "kiro_plant")
    sent = published(msgs, T.JOINT_STATES)
    assert inj["affected"] == inj["messages"] == np.sum((sent >= 1000 * MS) & (sent < 2000 * MS))
    # delayed, not lost: every wrench is in the bag, in the order sent (by log time, the reception time: the bag's
    # write order puts a sample whose writer discovery had not named yet after newer ones, nodes/writers.py)
    w = sorted(((t, wire.stamp_ns(b)) for t, b in msgs[T.WRENCH]))
    stamps = [s for _, s in w]
    assert stamps == list(sent)
    # the age the receiver sees: the wrench arrived that long after the joint_states of the same stamp
    js = {wire.stamp_ns(b): t for t, b in msgs[T.JOINT_STATES]}
    age = {s: (t - js[s]) * 1e-9 for t, s in w if s in js}
    before = min(a for s, a in age.items() if 300 * MS <= s < 1000 * MS)
    during = np.median([a for s, a in age.items() if 1100 * MS <= s < 1900 * MS])
    # before T nothing is held: the fastest wrenches arrive with their joint_states. Not the median: on a
    # loaded machine one reliable stream once stalled for 0.5 s before T (the wrenches stamped 0.45-1.0 s came
    # in together), which is the middleware's doing, not the injection's
    assert abs(before) < 0.002, before
    # the delay is wall time (a network's), the bag's clock sim time: a plant behind real time (RTF 0.16 at
    # load 12, 0.39 in this window) steps fewer periods while a wrench is held, so the age it shows is the
    # delay times the window's RTF, never more than the delay. Bounded below by half the run's mean RTF.
    rtf = min(1.0, float(result["timing"]["kiro_plant"]["realtime_factor"]))
    assert 0.5 * 0.2 * rtf < during < 0.21, (before, during, rtf)
    # (the controller's reaction, zero valve command while the wrench is more than graph.input_timeout_s
    # behind joint_states, is not asserted: on this shared 2-core machine the realtime controller is already
    # stale most of the time without any injection.)
    assert_started_and_ended(msgs, "kiro_plant", spec)


def test_freeze_repeats_the_last_angles_with_fresh_stamps_and_the_estimator_withholds_its_estimates(tmp_path):
    spec = "freeze:joint_states@1:0.5"
    result, msgs = run(tmp_path, spec)
    sent = published(msgs, T.WRENCH)
    assert injection(result, "kiro_plant")["affected"] == np.sum((sent >= 1000 * MS) & (sent < 1500 * MS))
    # by stamp: the bag is in the order written, and the recorder writes a sample of a writer its discovery had not
    # named yet when it is named (nodes/writers.py), after newer ones (its log time is still its reception time:
    # a fresh clone's bag began 6, 7, 0, 1, 2, 4, 5 ms, log times alike)
    rows = sorted((wire.joint_state(b) for _, b in msgs[T.JOINT_STATES]), key=lambda r: r[0])
    stamps = np.array([r[0] for r in rows])
    assert list(stamps) == list(sent)  # stamps advance with every published period, each once
    q = np.array([r[1] for r in rows])

    def between(a_ms, b_ms):
        return q[(stamps >= a_ms * MS) & (stamps < b_ms * MS)]

    before = between(0, 1000)[-1]  # the last angles before T
    assert np.all(between(1000, 1500) == before)  # all the frozen ones
    assert not np.all(between(1500, 1600) == before, axis=1).any()  # moving again after the freeze
    assert not np.all(np.diff(between(500, 1000), axis=0) == 0, axis=1).any()  # a live arm never repeats
    # the estimator detects it (after graph.input_timeout_s = 50 ms) and withholds its estimates
    est = statuses(msgs, "kiro_estimator: frozen sensor")
    assert [lvl for lvl, _, _ in est] == [1, 0], est
    z_stamps = np.array([wire.stamp_ns(b) for _, b in msgs[T.ESTIMATED]])
    assert not np.any((z_stamps > 1060 * MS) & (z_stamps < 1500 * MS))
    assert np.any(z_stamps >= 1500 * MS) and np.any((z_stamps > 500 * MS) & (z_stamps < 1000 * MS))
    assert_started_and_ended(msgs, "kiro_plant", spec)


def test_freeze_in_lockstep_repeats_the_angles_and_the_graph_still_steps_every_period(tmp_path):
    spec = "freeze:joint_states@0.2:0.2"
    result, msgs = run(tmp_path, spec, mode="lockstep", duration=0.6)
    assert result["timing"]["kiro_plant"]["steps"] == 601
    rows = sorted((wire.joint_state(b) for _, b in msgs[T.JOINT_STATES]), key=lambda r: r[0])  # (see above)
    assert [r[0] for r in rows] == [k * MS for k in range(601)]
    q = np.array([r[1] for r in rows])
    assert not np.all(np.diff(q[100:200], axis=0) == 0, axis=1).any()  # moving before the freeze
    assert np.all(q[199:400] == q[199])  # the angles of 0.199 s repeated over [0.2, 0.4)
    assert not np.all(q[400] == q[199])
    assert injection(result, "kiro_plant")["affected"] == 200
    # lockstep: the estimator reports the frozen sensor but goes on (every period estimated)
    assert [lvl for lvl, _, _ in statuses(msgs, "kiro_estimator: frozen sensor")] == [1, 0]
    assert [wire.stamp_ns(b) for _, b in msgs[T.ESTIMATED]] == [k * MS for k in range(601)]
    assert_started_and_ended(msgs, "kiro_plant", spec)


@pytest.mark.parametrize("spec,mode", [
    ("drop:no_such_topic@1", "realtime"),
    ("drop:wrench@1:1.5", "realtime"),
    ("delay:wrench@1", "realtime"),
    ("freeze:wrench", "realtime"),
    ("freeze:wrench@1:0.5:2", "realtime"),
    ("drop:wrench@-1", "realtime"),
    ("smash:wrench@1", "realtime"),
    ("drop:wrench@1:0.2", "lockstep"),
    ("delay:wrench@1:0.05", "lockstep"),
])
def test_a_bad_inject_spec_is_refused_with_one_line_and_exit_2(spec, mode, tmp_path):
    p = subprocess.run([sys.executable, "-m", "kiro_hydraulic.cli.main", "run", "--mode", mode, "--duration", "0.1",
                        "--inject", spec, "--log-dir", str(tmp_path)], capture_output=True, text=True, timeout=60,
                       env=ros_env(), cwd=ROOT)
    assert p.returncode == 2, (p.stdout, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and spec in lines[0] and "Traceback" not in p.stderr, p.stderr
    assert not list(tmp_path.glob("*.log"))  # refused before any node started

