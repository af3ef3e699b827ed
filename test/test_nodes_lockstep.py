"""Lockstep node graph (real processes) against the in-process engine: same numbers, same summary.

The graph runs as `kiro run` starts it (run_graph), in each process layout (one process per node, the
split robot I/O | controller PC, the whole graph in one kiro_container), observed by an external rclpy
probe. When the recorder node is installed, its bag is checked the same way and its summary compared too.
"""

from __future__ import annotations

import numpy as np
import pytest
from mcap.reader import make_reader
from probe import Probe
from rclpy.serialization import deserialize_message

from kiro_hydraulic import topics as T
from kiro_hydraulic.bag import BagWriter, qos_yaml, wire
from kiro_hydraulic.bag.msgdefs import message_class
from kiro_hydraulic.cli.main import simulate
from kiro_hydraulic.config import BY_NAME, load_config
from kiro_hydraulic.launcher.domain import claim_domain
from kiro_hydraulic.launcher.processes import LAYOUTS, recorder_available
from kiro_hydraulic.launcher.run import run_graph
from kiro_hydraulic.nodes.join import GRAPH_NODES
from kiro_hydraulic.nodes.params import ROS_OWN
from kiro_hydraulic.sim.recording import load_signals, run_metadata
from kiro_hydraulic.sim.summary import summarize

pytestmark = pytest.mark.graph  # starts ROS node processes

DURATION = 0.6
RTOL, ATOL = 1e-9, 1e-12
CONTACT_LOSS = "kiro_impedance: contact loss"
SCHEMAS = {t.name: t.schema for t in T.TOPICS}
TIMING_KEYS = ("sim_time_s", "wall_time_s", "realtime_factor", "wall_time_total_s", "bag")
FAULT_KEYS = ("injections", "input_events", "sensor_faults")  # kiro sim --inject's, beside the bag's summary


def flat(v) -> list:
    if hasattr(v, "get_fields_and_field_types"):
        return [x for f in v.get_fields_and_field_types() for x in flat(getattr(v, f))]
    if isinstance(v, list | tuple) or hasattr(v, "tolist") or type(v).__name__ == "array":
        return [x for e in v for x in flat(e)]
    return [v]


def decode(topic: str, buf: bytes):
    return deserialize_message(buf, message_class(SCHEMAS[topic]))


def bag_messages(path) -> dict[str, list[bytes]]:
    out: dict[str, list[bytes]] = {}
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(log_time_order=True):
            topic = channel.topic if channel.topic in (T.CLOCK, T.DIAGNOSTICS) else channel.topic.lstrip("/")
            out.setdefault(topic, []).append(bytes(message.data))
    return out


def contact_loss(bufs: list[bytes]) -> list[list]:
    rows = []
    for buf in bufs:
        msg = decode(T.DIAGNOSTICS, buf)
        for st in msg.status:
            if st.name == CONTACT_LOSS:
                rows.append([msg.header.stamp.sec, msg.header.stamp.nanosec] + flat(st))
    return rows


def assert_same(expected: dict[str, list[bytes]], got: dict[str, list[bytes]], where: str) -> float:
    """Every documented topic: same count, every field equal (floats within RTOL); returns the max rel. error."""
    worst = 0.0
    for topic in SCHEMAS:
        if topic == T.CLOCK:
            exp = {wire.stamp_ns(b) for b in expected[topic]}
            seen = [wire.stamp_ns(b) for b in got.get(topic, [])]
            assert seen and set(seen) <= exp, f"{where}: /clock stamps not those of the engine"
            continue
        if topic == T.PARAMETER_EVENTS:  # the nodes' start-up declarations; no schema parameter changed
            assert not [p for b in got.get(topic, []) for p in decode(topic, b).changed_parameters
                        if p.name in BY_NAME], where
            continue
        if topic == T.DIAGNOSTICS:
            assert contact_loss(got.get(topic, [])) == contact_loss(expected[topic]), f"{where}: contact-loss status"
            continue
        e, g = expected[topic], got.get(topic, [])
        assert len(g) == len(e), f"{where}: {topic}: {len(g)} messages, engine {len(e)}"
        for i, (be, bg) in enumerate(zip(e, g, strict=True)):
            fe, fg = flat(decode(topic, be)), flat(decode(topic, bg))
            assert len(fe) == len(fg), f"{where}: {topic}[{i}] shape"
            for a, b in zip(fe, fg, strict=True):
                if isinstance(a, float):
                    assert np.isclose(b, a, rtol=RTOL, atol=ATOL) or (np.isnan(a) and np.isnan(b)), \
                        f"{where}: {topic}[{i}]: {b!r} != engine {a!r}"
                    if a != b and np.isfinite(a):
                        worst = max(worst, abs(a - b) / max(abs(a), 1e-300))
                else:
                    assert a == b, f"{where}: {topic}[{i}]: {b!r} != engine {a!r}"
    return worst


def probe_bag(path, cfg, variant, msgs: dict[str, list[bytes]]) -> None:
    """The probe's messages as a kiro bag (log time = header stamp, or k·dt for unstamped topics)."""
    dt_ns = int(round(float(cfg["plant.dt_s"]) * 1e9))
    with BagWriter(path) as w:
        w.add_metadata("kiro_run", run_metadata(cfg, variant))
        for t in T.TOPICS:
            ch = w.add_topic(t.name, t.schema, qos_yaml())
            for k, buf in enumerate(msgs.get(t.name, [])):
                stamped = t.schema not in ("std_msgs/msg/Float64MultiArray", "std_msgs/msg/Float64",
                                           "std_msgs/msg/Bool")
                w.write(ch, wire.stamp_ns(buf) if stamped else k * dt_ns, buf)


def run_lockstep(tmp, layout: str, overrides: dict) -> dict:
    """One lockstep graph run of case 1 seen by a probe (and the recorder, when installed), and the engine's bag."""
    variant = "tank"
    recorder = recorder_available()
    overrides = {**overrides, "controller.variant": variant, "graph.extra_subscribers": 1 + int(recorder)}
    cfg = load_config("step_wall", overrides=overrides)
    sim_bag = tmp / "sim.mcap"
    sim_summary = simulate("step_wall", variant, overrides, out=str(sim_bag))
    run_bag = tmp / "run.mcap"
    with claim_domain() as domain, Probe(domain) as probe:
        result = run_graph(cfg, str(run_bag) if recorder else None, tmp, domain=domain, layout=layout)
    got = {t: [b for b, _ in v] for t, v in probe.messages.items()}
    return dict(tmp=tmp, cfg=cfg, variant=variant, recorder=recorder, result=result, got=got,
                expected=bag_messages(sim_bag), sim_summary=sim_summary, run_bag=run_bag)


@pytest.fixture(scope="module", params=tuple(LAYOUTS))
def lockstep_run(request, tmp_path_factory):
    """One lockstep graph run (case 1, DURATION s) per layout, seen by a probe, and the engine's bag of the same."""
    layout = request.param
    return run_lockstep(tmp_path_factory.mktemp(f"lockstep_{layout}"), layout, {"scenario.duration_s": DURATION})


def assert_reproduces_the_engine(r, duration: float) -> None:
    """The graph's messages (probe, recorder bag) equal the engine's on every topic, and so do the summaries."""
    assert r["result"]["returncodes"][r["result"]["plant_process"]] == 0
    assert r["result"]["processes"] == {p: list(n) for p, n in LAYOUTS[r["result"]["layout"]].items()}
    worst = assert_same(r["expected"], r["got"], "probe")
    print(f"lockstep vs engine ({duration} s, dt {r['cfg']['plant.dt_s']} s): max relative difference {worst:g}")
    probe_bag(r["tmp"] / "probe.mcap", r["cfg"], r["variant"], r["got"])
    want = {k: v for k, v in r["sim_summary"].items() if k not in TIMING_KEYS + FAULT_KEYS}
    assert summarize(*load_signals(r["tmp"] / "probe.mcap")) == want
    if r["recorder"]:  # the recorder's bag: same messages, same summary (log time = its sim-time clock)
        assert_same(r["expected"], bag_messages(r["run_bag"]), "recorder bag")
        assert summarize(*load_signals(r["run_bag"])) == want


def test_lockstep_graph_reproduces_the_engine(lockstep_run):
    assert_reproduces_the_engine(lockstep_run, DURATION)


def test_lockstep_graph_reproduces_the_engine_at_a_2_ms_period(tmp_path):
    """plant.dt_s = 2 ms (RK4 sub-step as at 1 ms), over a sim-time second: the same messages, the contact-loss
    status at t = 0 and t = 1 s in both (its cadence is by sim time, not by a count of periods)."""
    dt, duration = 0.002, 1.1
    r = run_lockstep(tmp_path, "per-node", {"scenario.duration_s": duration, "plant.dt_s": dt, "plant.substeps": 4})
    assert_reproduces_the_engine(r, duration)
    assert [row[:2] for row in contact_loss(r["expected"][T.DIAGNOSTICS])] == [[0, 0], [1, 0]]
    assert len(r["got"][T.JOINT_STATES]) == int(round(duration / dt)) + 1


def test_every_documented_topic_is_seen_with_its_type_and_rate(lockstep_run):
    """The probe subscribed with the documented types: a message only arrives if the types match."""
    got, n = lockstep_run["got"], int(round(DURATION / 0.001)) + 1
    for topic, schema in T.topic_schemas().items():
        if topic == T.PARAMETER_EVENTS and not got.get(topic):
            # volatile, on change: the nodes declare their parameters as they start, possibly before the probe's
            # reader has matched them (seen with the split layout's container, and as a race in any layout)
            continue
        assert got.get(topic), f"no message on {topic}"
        for buf in got[topic][:3]:
            deserialize_message(buf, message_class(schema))  # decodes as the documented type
        if topic == T.ROBOT_DESCRIPTION:
            assert "<robot" in deserialize_message(got[topic][0], message_class(schema)).data
        elif topic == T.DIAGNOSTICS:
            assert len(got[topic]) >= DURATION  # at least 1 Hz (sim time)
        elif topic == T.PARAMETER_EVENTS:  # on change: the nodes' declarations at start-up (the probe is up first)
            events = [deserialize_message(b, message_class(schema)) for b in got[topic]]
            declared = {p.name for e in events if e.node.lstrip("/") in GRAPH_NODES for p in e.new_parameters}
            assert declared <= set(BY_NAME) | set(ROS_OWN), declared - set(BY_NAME)  # a graph node declares the schema
        elif topic == T.VALVES_ENABLED:  # on change: once at start-up (latched), no trip in this run
            assert [deserialize_message(b, message_class(schema)).data for b in got[topic]] == [True]
        elif topic == T.CLOCK:
            assert len(got[topic]) >= 0.5 * n  # best effort, keep_last 1: may drop when the reader lags
        else:
            assert len(got[topic]) == n, f"{topic}: {len(got[topic])} messages in {DURATION} s, want 1 kHz"
    timing = lockstep_run["result"]["timing"]
    for node, figures in timing.items():
        assert figures["cycles"] == n and figures["period_p50_ms"] > 0, node
    assert timing["kiro_controller"]["latency_p99_ms"] > 0


FAULTED = {  # spec -> run length [s] (to the fault's end and 0.2 s after)
    "freeze:wrench@5:0.3": 5.5,
    "freeze:joint_states@5:0.05": 5.25,
    "offset:wrench@3:1e9:0.1,offset:joint_states@3.6:0.5236:0.1": 3.9,
}


@pytest.mark.parametrize("spec", FAULTED)
def test_a_lockstep_graph_with_injected_faults_reproduces_kiro_sim_inject(tmp_path, spec):
    """``graph.inject`` in both: the plant node falsifies its messages and the nodes' checks and holds act on them;
    the engine falsifies its measurements and runs the same supervision (runtime/). Every message and the summary
    are the same, and the faults acted (the engine's commands are not its clean run's)."""
    duration = FAULTED[spec]
    r = run_lockstep(tmp_path, "per-node", {"scenario.duration_s": duration, "graph.inject": spec})
    assert_reproduces_the_engine(r, duration)
    injected = sorted(r["sim_summary"]["injections"], key=lambda i: i["spec"])
    assert injected == sorted(r["result"]["timing"]["kiro_plant"]["injections"], key=lambda i: i["spec"])
    assert all(i["affected"] for i in injected)
    clean = tmp_path / "clean.mcap"
    simulate("step_wall", r["variant"], {"scenario.duration_s": duration}, out=str(clean))
    assert bag_messages(clean)[T.VALVE_COMMAND] != r["expected"][T.VALVE_COMMAND]
    if spec.startswith("offset"):  # each lie: a sensor fault that set and cleared
        assert [st[1] for st in r["sim_summary"]["sensor_faults"]] == [2, 0, 2, 0]
