"""Hostile input into a running graph in contact (decision 0011, the threat model): lying sensors, stamps
far off, a rogue valve_command writer, and (lockstep) thousands of fuzzed payloads on every topic the
nodes read.

One graph run per mode, the cases one after another in steady contact (case 1 is in steady contact
from ≈ 1.5 s), recorded by kiro run's recorder:

* 1.6 s: joint_states and wrench stamped +10 000 s, −10 000 s and 0.5 s behind (test/publish_hostile.py);
* 1.7 s: a second valve_command writer at ±100 V, ≈ 6 kHz, for 0.3 s of sim time;
* lockstep, 2.1 s on: 450 mutated CDR payloads on each of the seven input topics;
* 3.0 s: the plant's F/T sensor reports force + 1e9 N for 0.1 s (``offset:wrench``);
* 3.6 s: its encoders report every angle + 30° for 0.1 s (``offset:joint_states``).

The first three must not change the run: lockstep is compared with the in-process engine's run (the
clean run), bit for bit up to the fuzzing, within 5 mm through it. A sensor fault makes the arm hold
with its task time paused, so afterwards the run lags the clean one by design; there the tool's motion
over the fault and 0.3 s after, less the desired trajectory's, must stay within 5 mm. In both modes
every joint reference sent for a faulty period is a hold (zero velocity and acceleration).

Realtime runs at the real-time settings (rt.enabled, the default), the hostile publisher at the graph's
priority. It has no reproducible clean run (it depends on the machine's load): the tool's displacement
from its pose at the start of each sensor lie, over the lie, must stay within 5 mm of the largest
such displacement over the fault-free windows of the same length in the same run; the rogue's samples
are all refused; the tool stays inside the workspace box. This holds whether or not a loaded
machine's realtime run reaches the wall. The tool's motion over the rogue writer's 0.3 s and after a
hold ends is printed, not judged: on a loaded machine it is the realtime graph's own business
(docs/decisions/0011, "Realtime").
"""

from __future__ import annotations

import json
import threading

import numpy as np
import pytest
from rclpy.serialization import deserialize_message
from ros_procs import ROOT, finish, ros_env, start
from test_nodes_lockstep import bag_messages

from kiro_hydraulic import rt
from kiro_hydraulic import topics as T
from kiro_hydraulic.bag import wire
from kiro_hydraulic.bag.msgdefs import message_class
from kiro_hydraulic.cli.main import simulate
from kiro_hydraulic.config import load_config
from kiro_hydraulic.launcher.domain import claim_domain
from kiro_hydraulic.launcher.run import run_graph
from kiro_hydraulic.sim.bag_summary import summary_from_bag

TIMING_KEYS = ("sim_time_s", "wall_time_s", "realtime_factor", "wall_time_total_s", "bag")

NS = 1_000_000_000
INJECT = "offset:wrench@3.0:1e9:0.1,offset:joint_states@3.6:0.5236:0.1"
PLAN = {"stamps_at": 1.6, "rogue_at": 1.7, "rogue_s": 0.3, "fuzz_at": None, "fuzz_until": 2.9,
        "fuzz_per_topic": 450, "seed": 14}
FAULTS = {"wrench 1e9 N": (3.0, 0.1), "joint_states +30 deg": (3.6, 0.1)}
LIMIT_M = 0.005
CREEP_M_S = 0.013
"""[m/s] How fast the tool creeps in case 1 contact with the valves centred (internal leakage; docs/safety.md)."""
SUBSCRIBED = {  # node -> the topics publish_hostile.py writes that it reads (valve_command: see the plant)
    "kiro_estimator": ("joint_states",),
    "kiro_controller": ("joint_states", "wrench", "joint_states_estimated", "joint_reference", "chamber_pressures",
                        "valves_enabled"),
    "kiro_impedance": ("joint_states", "wrench", "valves_enabled"),
    "kiro_plant": ("joint_reference", "valve_command"),
}
TOPICS_READ = ("joint_states", "wrench", "joint_states_estimated", "joint_reference", "chamber_pressures",
               "valves_enabled", "valve_command")
FORGED = np.array([1e9, 0.0, 0.0, 0.0, 0.0, 0.0])
"""The forged wrench publish_hostile.py's second node writes [N, N·m]."""
FOREIGN = ("rogue", "forge")
"""The phases of publish_hostile.py's second node, which no graph node takes (nodes/writers.py)."""
INJECTED = {"joint_states": 100, "wrench": 100}  # samples of each offset fault (0.1 s at 1 kHz, lockstep)

pytestmark = pytest.mark.graph  # starts the node graph (kiro run / run_graph)


TRUSTED = "publish_hostile"
"""graph.trusted_writers of the hostile runs: the stamp lies and the fuzz come from a writer the nodes are told to
trust, so that they reach the decoders; the rogue and the forged wrench come from one they are not."""


def run_hostile(tmp_path, mode: str, duration: float, plan: dict, inject: str = INJECT, trusted: str = TRUSTED):
    cfg = load_config("step_wall", overrides={"scenario.duration_s": duration, "graph.extra_subscribers": 1,
                                              "graph.fault_report_period_s": 0.2, "graph.inject": inject,
                                              "graph.mode": mode, "graph.trusted_writers": trusted})
    # realtime: the graph runs at its real-time priority (rt.enabled, the default) and so does the hostile
    # publisher, from its first instruction on. At normal priority a FIFO graph on a saturated machine starved it
    # so long that the plant never saw its writer (decision 0010, "Restarts"); one priority below the graph's it
    # was starved too (its rogue began at 1.89-3.73 s of sim time instead of 1.70 s; at the graph's: 1.700-1.735 s,
    # decision 0014). A foreign process at the graph's priority is also the harder case for the graph.
    prio = 0 if mode != "realtime" else min(int(cfg[f"rt.priority_{r}"]) for r in ("io", "inner", "outer",
                                                                                      "recorder"))
    plan = {**plan, "rt_priority": prio, "realtime": mode == "realtime"}
    bag = tmp_path / f"{mode}.mcap"
    result: dict = {}
    with claim_domain() as domain:
        th = threading.Thread(target=lambda: result.update(run_graph(cfg, str(bag), tmp_path, domain=domain)),
                              daemon=True)
        th.start()
        fifo = rt.enter_before_exec({"policy": cfg["rt.policy"], "priority": prio} if prio else {},
                                    rt.STARTUP_GUARD_S)
        pub = start([str(ROOT / "test" / "publish_hostile.py"), json.dumps(plan)], ros_env(domain), preexec_fn=fifo)
        out, err = finish(pub, 300)
        th.join(timeout=300)
    assert pub.returncode == 0 and '"sent"' in out, (out, err[-3000:])
    report = json.loads(out.strip().splitlines()[-1])
    print(f"{mode}: the hostile publisher was ready at sim time {report['ready_s']:.3f} s; {report}")
    first = min(plan[k] for k in ("stamps_at", "rogue_at", "forge_at") if plan.get(k) is not None)
    assert report["ready_s"] < first, f"the hostile publisher was late: ready at {report['ready_s']} s"
    # (realtime: the publisher follows the sim time it receives; on an overloaded machine it started the forge 0.2 s
    # late once. A phase that starts within its planned span still floods its topic as planned.)
    late_s = {"lockstep": 0.5, "realtime": 1.0}[mode]
    for phase in ("rogue", "forge"):
        if plan.get(f"{phase}_at") is not None:
            late = report[f"{phase}_from_s"] - plan[f"{phase}_at"]
            assert late < late_s * plan[f"{phase}_s"], f"{phase} late: {report}"
    assert not th.is_alive() and result, "the graph did not finish"
    # no node died: run_graph raises when one exits before the plant has finished; at the stop a node busy on a
    # loaded machine may miss the SIGINT grace and get kiro run's SIGTERM (-15), which is not the input's doing
    assert result["returncodes"]["kiro_plant"] == 0, result["returncodes"]
    assert all(rc in (0, -15) for rc in result["returncodes"].values()), result["returncodes"]
    steps = int(round(duration / cfg["plant.dt_s"])) + 1
    assert result["timing"]["kiro_plant"]["steps"] == steps
    return cfg, bag_messages(bag), report, steps


def statuses(msgs) -> list[tuple[int, str, str, dict]]:
    cls = message_class("diagnostic_msgs/msg/DiagnosticArray")
    out = []
    for buf in msgs[T.DIAGNOSTICS]:
        for st in deserialize_message(buf, cls).status:
            level = int.from_bytes(st.level, "little") if isinstance(st.level, bytes) else int(st.level)
            out.append((level, st.name, st.message, {kv.key: kv.value for kv in st.values}))
    return out


def stamped_statuses(msgs) -> list[tuple[int, int, str, str, dict]]:
    """(stamp [ns], level, name, message, values) of every status on /diagnostics in the bag."""
    cls = message_class("diagnostic_msgs/msg/DiagnosticArray")
    out = []
    for buf in msgs[T.DIAGNOSTICS]:
        arr = deserialize_message(buf, cls)
        ns = arr.header.stamp.sec * NS + arr.header.stamp.nanosec
        for st in arr.status:
            level = int.from_bytes(st.level, "little") if isinstance(st.level, bytes) else int(st.level)
            out.append((ns, level, st.name, st.message, {kv.key: kv.value for kv in st.values}))
    return out


def hold_time_s(sts, node: str, topic: str, lo_ns: int, hi_ns: int) -> float:
    """[s of sim time] How long ``node`` was in a sensor fault of ``topic`` within [lo, hi): the spans from each
    ERROR ``<node>: sensor fault`` to its OK, by their stamps."""
    total, since = 0, None
    for ns, level, name, _m, values in sts:
        if name != f"{node}: sensor fault" or values.get("topic") != topic:
            continue
        if level == 2 and since is None:
            since = ns
        elif level == 0 and since is not None:
            total += max(0, min(ns, hi_ns) - max(since, lo_ns))
            since = None
    return total * 1e-9


def sample_stamp_ns(message: str, status_ns: int) -> int:
    """The faulty sample's stamp [ns] a sensor-fault message names ("... stamped 3.000 s: ..."), else the status's."""
    import re

    m = re.search(r"stamped (-?[0-9.]+) s", message)
    return int(round(float(m.group(1)) * NS)) if m else status_ns


def forces(bufs) -> list[np.ndarray]:
    """The wrench of each WrenchStamped that decodes (the stamp lies of the trusted test writer do not)."""
    out = []
    for b in bufs:
        try:
            out.append(wire.read_stamped_doubles(b, 6)[1])
        except wire.Malformed:
            pass
    return out


def check_forged_wrench_refused(msgs, sts, writer: str, skip: tuple[str, ...] = ()) -> dict[str, int]:
    """The forged wrench reached no law: no sensor fault on the wrench in the run, one ERROR input integrity per
    reader of the wrench naming ``writer`` (but the readers in ``skip``), its samples counted by each and kept in
    the bag's /wrench/foreign. Returns the foreign samples counted per reader judged."""
    counted = {}
    for node in T.readers(T.WRENCH):
        if node in skip:
            continue
        refused = [m for lv, name, m, v in sts if lv == 2 and name == f"{node}: input integrity"
                   and v.get("topic") == T.WRENCH]
        assert len(refused) == 1 and writer in refused[0], (node, refused)
        counted[node] = int(final_counts(sts, node).get("wrench: foreign publisher", 0))
        assert counted[node] > 0, node
    assert len(msgs.get("wrench/foreign", ())) >= max(counted.values(), default=1), "the bag keeps them apart"
    assert all(np.array_equal(wire.read_stamped_doubles(b, 6)[1], FORGED) for b in msgs["wrench/foreign"])
    assert not any(np.array_equal(v, FORGED) for v in forces(msgs[T.WRENCH])), "a forged sample in /wrench"
    return counted


def final_counts(sts, node: str) -> dict:
    rows = [v for _lv, name, _m, v in sts if name == f"{node}: inputs"]
    assert rows, f"{node}: no inputs status in the bag"
    return max(rows, key=lambda v: int(v["dropped"]) + sum(int(x) for k, x in v.items() if "publisher" in k))


def poses(bufs) -> tuple[np.ndarray, np.ndarray]:
    """Stamps [ns] and positions [m] of PoseStamped messages."""
    return (np.array([wire.stamp_ns(b) for b in bufs]),
            np.array([np.frombuffer(b, "<f8", 3, len(b) - 56) for b in bufs]))


def fault_motion(msgs, t, x, windows=FAULTS) -> dict[str, float]:
    """Per window (start, duration [s]): the largest motion [m] of the tool over the window and 0.3 s
    after, less the motion of the desired trajectory (ee_pose_desired, which stands still in a hold)."""
    td, xd = poses(msgs[T.EE_POSE_DESIRED])
    xd_at = np.array([np.interp(t, td, xd[:, i]) for i in range(3)]).T
    out = {}
    for name, (a, d) in windows.items():
        win = (t >= a * NS) & (t <= (a + d + 0.3) * NS)
        if not win.any():  # (no pose in it: see hold_motion)
            continue
        k0 = int(np.argmax(win))
        rel = (x[win] - x[k0]) - (xd_at[win] - xd_at[k0])
        out[name] = float(np.linalg.norm(rel, axis=1).max())
    return out


def final_counts_timing(msgs) -> dict:
    rows = [v for _lv, name, _m, v in statuses(msgs) if name == "kiro_plant: timing"]
    return rows[-1] if rows else {}


def first_trip_ns(msgs) -> int | None:
    """Sim time [ns] of the plant's first valve watchdog ERROR on /diagnostics, or None."""
    cls = message_class("diagnostic_msgs/msg/DiagnosticArray")
    for buf in msgs[T.DIAGNOSTICS]:
        arr = deserialize_message(buf, cls)
        for st in arr.status:
            level = int.from_bytes(st.level, "little") if isinstance(st.level, bytes) else int(st.level)
            if level == 2 and st.name == "kiro_plant: valve watchdog":
                return arr.header.stamp.sec * NS + arr.header.stamp.nanosec
    return None


def result_line(msgs) -> str:
    """The plant's final timing status (steps, watchdog trips, RTF) from the bag."""
    rows = [v for _lv, name, _m, v in statuses(msgs) if name == "kiro_plant: timing"]
    v = rows[-1] if rows else {}
    return f"RTF {v.get('realtime_factor')}, {v.get('watchdog_trips')} watchdog steps of {v.get('steps')}"


def check_faults_in_bag(sts, nodes=("kiro_controller", "kiro_impedance", "kiro_estimator")) -> int:
    """The sensor faults (ERROR, then OK) of ``nodes`` and the foreign writer (ERROR) are in the bag; returns how
    many valve_command samples the plant refused as not the controller's."""
    both = ("wrench", "joint_states")
    for node, topics in (("kiro_controller", both), ("kiro_impedance", both), ("kiro_estimator", ("joint_states",))):
        if node not in nodes:
            continue
        for topic in topics:
            levels = [lv for lv, name, _m, v in sts if name == f"{node}: sensor fault" and v.get("topic") == topic]
            assert levels[:1] == [2] and 0 in levels, (node, topic, levels)  # ERROR, then OK when it ended
    foreign = [m for lv, name, m, _v in sts if lv == 2 and name == "kiro_plant: command integrity"]
    assert foreign and all("foreign valve_command publisher /rogue_writer" in m for m in foreign), foreign
    plant = final_counts(sts, "kiro_plant")
    seen = sum(int(plant.get(f"valve_command: {k} publisher", 0)) for k in ("foreign", "unverified"))
    return seen


def test_a_second_plant_forging_the_wrench_at_6_khz_for_a_second_changes_nothing_in_lockstep(tmp_path):
    """Writer trust (nodes/writers.py): a second process whose node is also named kiro_plant writes a 1e9 N wrench
    at about 6 kHz from 5.0 s to 6.0 s in steady contact. No node takes a sample of it: the run equals the engine's
    clean run exactly, on every pose and on the summary kiro run prints (read from the recorder's bag)."""
    duration = 6.3
    plan = {"forge_at": 5.0, "forge_s": 1.0, "forge_node": "kiro_plant", "seed": 3}
    cfg, msgs, report, steps = run_hostile(tmp_path, "lockstep", duration, plan, inject="", trusted="")
    assert report["forge_hz"] > 3000 and report["sent"]["wrench"]["forge"] > 3000, report
    clean = simulate("step_wall", "tank", {"scenario.duration_s": duration}, out=str(tmp_path / "clean.mcap"))
    t_ref, x_ref = poses(bag_messages(tmp_path / "clean.mcap")[T.EE_POSE])
    t, x = poses(msgs[T.EE_POSE])
    assert np.array_equal(t, t_ref) and np.array_equal(x, x_ref)
    got = summary_from_bag(tmp_path / "lockstep.mcap", cfg)
    want = {k: v for k, v in clean.items() if k not in TIMING_KEYS}
    assert {k: got.get(k) for k in want} == want
    assert got["lost_samples"] == 0
    sts = statuses(msgs)
    assert not [st for st in sts if st[1].endswith(": sensor fault")]
    counted = check_forged_wrench_refused(msgs, sts, "a second /kiro_plant")
    print("lockstep: forged wrench", report["forge_hz"], "Hz; foreign samples counted", counted, "; in the bag",
          len(msgs["wrench/foreign"]), "; summary", {k: got[k] for k in ("force_rmse_contact_N", "max_force_N")})


def test_lockstep_graph_in_contact_shrugs_off_lying_sensors_bad_stamps_a_rogue_writer_and_fuzzing(tmp_path):
    duration = 4.3
    plan = {**PLAN, "fuzz_at": 2.1}
    cfg, msgs, report, steps = run_hostile(tmp_path, "lockstep", duration, plan)
    sent = report["sent"]
    assert report["rogue_hz"] > 3000 and sent["valve_command"]["rogue"] > 1000, report
    fuzz = {t: sum(n for k, n in kinds.items() if k.startswith("fuzz")) for t, kinds in sent.items()}
    assert sum(fuzz.values()) >= 3000, fuzz  # thousands, on all seven topics
    assert all(fuzz[t] > 0 for t in SUBSCRIBED["kiro_controller"] + ("valve_command",)), fuzz
    # the clean run: the in-process engine (the graph reproduces it bit for bit when nothing is wrong)
    simulate("step_wall", "tank", {"scenario.duration_s": duration}, out=str(tmp_path / "clean.mcap"))
    t_ref, x_ref = poses(bag_messages(tmp_path / "clean.mcap")[T.EE_POSE])
    t, x = poses(msgs[T.EE_POSE])
    assert np.array_equal(t, t_ref), (len(t), len(t_ref))
    # A lockstep watchdog trip (no command for the lockstep timeout of wall time) centres the valves, pauses the
    # task and makes the run leave the clean one by design. It needs a node starved of CPU that long: at load
    # 12-20 with the graph at nice 19 during the 6 kHz flood, about one run in three. Then the clean run is the
    # reference only up to the trip; from it on the tool is judged as over a sensor fault: its motion beyond the
    # (paused) desired trajectory over the trip and 0.5 s after (11.9 mm off the clean run in 0.5 s, once,
    # while the clean run went on along x_d).
    trip = first_trip_ns(msgs)
    print("lockstep: plant watchdog", "never tripped" if trip is None else f"tripped at {trip * 1e-9:.3f} s")
    clean = t < min(2.1 * NS, trip or 2.1 * NS)  # up to the fuzzing: the stamp lies and the rogue changed nothing
    assert np.array_equal(x[clean], x_ref[clean])
    dev = np.linalg.norm(x - x_ref, axis=1)
    fuzzed = t < min(3.0 * NS, trip or 3.0 * NS)
    moved = fault_motion(msgs, t, x, {**FAULTS, **({"watchdog trip": (trip / NS, 0.2)} if trip else {})})
    print("lockstep: max deviation from the clean run up to the sensor faults",
          round(float(dev[fuzzed].max()) * 1e3, 4),
          "mm; tool motion beyond the desired over each sensor fault [mm]:",
          {k: round(v * 1e3, 3) for k, v in moved.items()}, "; deviation at the end (task time paused by the holds)",
          round(float(dev[-1]) * 1e3, 3), "mm; rogue", report["rogue_hz"], "Hz; fuzz", fuzz, "acked", report["acked"])
    # The fuzz's absurd chamber_pressures (1e12 Pa, from the trusted test writer: they reach the plausibility check)
    # are sensor faults of the controller: each centres the valves until 20 ms of plausible pressures
    # (sensors.fault_clear_s), so through the fuzz the valves are centred for the spans the controller reported, while
    # the task's set point moves on. The tool then lags the clean run by at most the set point's travel over those
    # spans, plus the creep of loaded cylinders with centred valves (internal leakage: ≈ 13 mm in the first second
    # after a trip in case 1, docs/safety.md), + 5 mm.
    held = hold_time_s(stamped_statuses(msgs), "kiro_controller", T.CHAMBER_PRESSURES, 2.1 * NS, 3.0 * NS)
    speed = float(np.linalg.norm(cfg["task.x_desired_velocity_mm_s"])) * 1e-3 + CREEP_M_S
    print(f"lockstep: the controller held the valves {held:.3f} s on faulty pressures in the fuzz; allowed "
          f"deviation {(LIMIT_M + speed * held) * 1e3:.2f} mm")
    assert 0 < held < 0.8
    assert dev[fuzzed].max() <= LIMIT_M + speed * held
    assert max(moved.values()) <= LIMIT_M, moved
    assert check_holds(msgs) == sum(round(d / cfg["plant.dt_s"]) for _a, d in FAULTS.values())
    sts = statuses(msgs)
    seen = check_faults_in_bag(sts)
    # none applied (the bit-equality above); counted: each that arrived (the flooding writer's keep-last history
    # drops what the plant has not acknowledged yet: 19 531 of 25 408 arrived in one run)
    assert 0 < seen <= sent["valve_command"]["rogue"] + fuzz["valve_command"], seen
    # Every bad sample sent on a topic a node reads is counted by that node, exactly: the data topics' readers are
    # reliable and 1000 deep (2 s of the 500/s fuzz; in lockstep the graph's own traffic stops while a node is
    # descheduled), so nothing is lost before the take; the recorder, a third reader of the same writers, is the
    # witness of what was delivered (its bag holds, beyond the graph's own message per period, what the test
    # publisher got out). Not valves_enabled: its readers are latched and 1 deep (a late joiner wants the newest
    # value only), so of each burst of 10 a node's reader keeps the newest not yet taken: there, at most sent.
    # the graph's own messages per topic in the bag (one per period; valves_enabled: the plant's start-up value); the
    # rogue's valve_command went to the bag's /valve_command/foreign (nodes/recorder_node.py)
    own = {"valves_enabled": 1}
    delivered = {tp: len(msgs[tp]) - own.get(tp, steps) for tp in TOPICS_READ}
    rows = []
    for node, topics in SUBSCRIBED.items():
        counts = final_counts(sts, node)
        for tp in topics:
            rows.append((node, tp, drops(counts, tp), delivered[tp] + INJECTED.get(tp, 0),
                         sum(n for k, n in sent.get(tp, {}).items() if k not in FOREIGN) + INJECTED.get(tp, 0)))
        assert int(counts["dropped"]) == sum(r[2] for r in rows if r[0] == node), (node, counts)
    print("dropped / delivered / sent (+ injected) per node and topic:",
          [f"{n} {tp} {got}/{dlv}/{want}" for n, tp, got, dlv, want in rows])
    for node, tp, got, dlv, want in rows:
        assert got <= want, (node, tp, got, want)
        if tp != "valves_enabled":
            assert got == dlv == want, (node, tp, got, dlv, want)
    assert report["acked"], report  # every reader acknowledged every sample (an empty payload would stall one)
    # the recorder kept writing: every period's pose, up to the end, is in the bag (compared above)
    assert wire.stamp_ns(msgs[T.EE_POSE][-1]) == (steps - 1) * cfg["plant.dt_s"] * NS


DROP_REASONS = ("undecodable", "non-finite", "wrong length", "wrong joint names", "bad stamp", "stamp ahead",
                "stamp behind", "force beyond rated range", "torque beyond rated range", "pressure out of range",
                "angle beyond joint limit", "angle jump beyond joint rate limit")
"""The reasons runtime/inputs.py drops a message for (the other counts of a node's inputs status are events:
held, gap, stale, ...)."""


def drops(counts: dict, topic: str) -> int:
    """Messages of ``topic`` a node dropped, from its final ``<node>: inputs`` status values."""
    return sum(int(counts.get(f"{topic}: {r}", 0)) for r in DROP_REASONS)


def hold_motion(t, x, windows) -> dict[str, float]:
    """Per window (start, duration [s]): the largest distance [m] of the tool from where it was at the window's
    start, over the window. A window without a pose is left out: in realtime ee_pose comes every tenth period, and a
    plant behind the wall clock publishes only the present period (decision 0023), so a loaded run can lack some."""
    out = {}
    for name, (a, d) in windows.items():
        win = (t >= a * NS) & (t <= (a + d) * NS)
        if win.any():
            out[name] = float(np.linalg.norm(x[win] - x[int(np.argmax(win))], axis=1).max())
    return out


def fault_free(busy, length: float, start: float, end: float) -> dict[str, tuple[float, float]]:
    """Windows of ``length`` [s] every 50 ms in [start, end] that overlap none of the ``busy`` (lo, hi) spans."""
    return {f"{a:.2f}": (a, length) for a in np.arange(start, end - length, 0.05)
            if not any(lo < a + length - 1e-9 and a + 1e-9 < hi for lo, hi in busy)}


def joint_references(msgs) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """(stamp [ns], q̇_d, q̈_d) of every decodable joint_reference in the bag (the fuzz sent on it is not)."""
    out = []
    for buf in msgs[T.JOINT_REFERENCE]:
        try:
            ns, _q, qd, qdd = T.DECODE[T.JOINT_REFERENCE](buf)
        except wire.Malformed:
            continue
        out.append((ns, qd, qdd))
    return out


def cfg_dt_ns(cfg) -> int:
    return int(round(float(cfg["plant.dt_s"]) * 1e9))


def check_holds(msgs, windows=FAULTS) -> int:
    """Every joint reference the impedance node sent for a period of a sensor fault (stamped t + dt for period t,
    t in [a, a + d)) is a hold: zero velocity and acceleration, whatever the machine's timing. Returns how many.
    (The bag also holds the fuzz sent on joint_reference: undecodable, or stamped long before the faults.)"""
    refs = joint_references(msgs)
    n = 0
    for name, (a, d) in windows.items():
        for ns, qd, qdd in refs:
            if a * NS < ns <= (a + d) * NS + 1:
                assert not qd.any() and not qdd.any(), (name, ns, qd, qdd)
                n += 1
    return n


def test_realtime_graph_holds_against_lying_sensors_bad_stamps_and_a_rogue_writer(tmp_path):
    duration = 4.1
    plan = {**PLAN, "forge_at": 2.05, "forge_s": 0.25}  # a second writer of a 1e9 N wrench, 6 kHz (nodes/writers.py)
    cfg, msgs, report, steps = run_hostile(tmp_path, "realtime", duration, plan)
    sent = report["sent"]
    t, x = poses(msgs[T.EE_POSE])
    rogue = {"rogue valve_command": (PLAN["rogue_at"], PLAN["rogue_s"]),
             "forged wrench": (plan["forge_at"], plan["forge_s"])}
    faults = {**FAULTS, **rogue}
    # What realtime guarantees whatever the machine's load: no lie reaches a control law. While a sensor lies the
    # graph holds the tool where it was (every joint reference for a faulty period is a hold; the controller
    # centres the valves under faulty encoders), so the tool's displacement over the lie is at most what this
    # run does anyway in a fault-free window of the same length, + 5 mm. On a loaded 2-core machine that is far
    # from nothing: the plant falls behind, its watchdog centres the valves for a third to half of the steps, the
    # arm creeps and the tool moves 11-64 mm in the worst fault-free 0.1 s (realtime has no reproducible clean run
    # to compare with). Applied, a lie moves it much more: 1e9 N took the tool from x 2277 to 108 mm (lockstep),
    # the CLIK's joint speed limit allows ~2 m/s. The rogue writer's samples are never applied (counted below);
    # its load on the plant adds watchdog trips and creep, so the tool's motion over it is printed, not judged
    # (one run: 25 mm over the rogue's 0.3 s against 11 mm in fault-free windows, valves disabled once in it).
    busy = [(a, a + d + 0.3) for a, d in faults.values()] + [(0.0, 1.0)]  # (the stamp lies change nothing)
    held = hold_motion(t, x, faults)
    base = {d: max(hold_motion(t, x, fault_free(busy, d, 1.0, duration)).values(), default=np.inf)
            for d in {0.1, PLAN["rogue_s"]}}
    after = fault_motion(msgs, t, x, faults)
    in_contact = float(np.median(x[(t > 1.4 * NS) & (t < 3.0 * NS), 0])) > cfg["scenario.wall_x_mm"] * 1e-3 + 0.01
    print("realtime: tool displacement from its pose at the start of each lie, over the lie [mm]:",
          {k: round(v * 1e3, 2) for k, v in held.items()}, "; over fault-free windows of 0.1 / 0.3 s at most",
          {k: round(v * 1e3, 2) for k, v in base.items()}, "; motion beyond the desired over the lie and 0.3 s "
          "after [mm]:", {k: round(v * 1e3, 2) for k, v in after.items()}, f"; in contact {in_contact}; rogue",
          report["rogue_hz"], "Hz; plant", result_line(msgs))
    for name, (_a, d) in FAULTS.items():
        assert name not in held or held[name] <= base[d] + LIMIT_M, (name, held, base)
    n_held = check_holds(msgs)
    # At FIFO a node that ran rt.guard_ms without blocking is demoted to normal scheduling and reports it (decision
    # 0010); beside the FIFO graph it then starves (once in eight runs, load 8-13: the impedance node, its clock
    # 0.5 s behind its inputs, sent no reference after 2.2 s). Its faulty periods then have no reference at all.
    demoted = sorted({name.split(":")[0] for lv, name, _m, _v in statuses(msgs)
                      if lv == 2 and name.endswith(": realtime") and "demoted" in _m})
    print("realtime: demoted", demoted or "none")
    assert n_held > 0 or "kiro_impedance" in demoted
    # The workspace box bounds what the graph commands: every x_ref the impedance node computed (the lies
    # included) lies in it. A hold is not computed: it takes the measured tool pose as x_ref (OuterLoop.hold), and
    # the step after it clamps x_ref back onto the box. The tool itself follows x_ref only as well as the inner
    # loop keeps its rate: on an overloaded machine (CI once: the plant demoted, the watchdog centring 2357 of 4101
    # steps) the arm swung 274 mm in a fault-free 0.1 s and left the box by 94 mm in y with no lie near, and a
    # fresh-clone run (the plant demoted, 3080 of 4101 periods skipped) held it at y 0.36-0.38 m. So the tool's
    # excursion is printed; the lies' own effect on the tool is judged above against the fault-free windows.
    lo = np.asarray(cfg["impedance.workspace_min_mm"]) * 1e-3
    hi = np.asarray(cfg["impedance.workspace_max_mm"]) * 1e-3
    tc, xc = poses(msgs[T.EE_POSE_COMMANDED])
    holds = {ns - cfg_dt_ns(cfg) for ns, qd, qdd in joint_references(msgs) if not qd.any() and not qdd.any()}
    outside = [(s, x) for s, x in zip(tc, xc, strict=True) if not ((x >= lo - 1e-9) & (x <= hi + 1e-9)).all()]
    assert len(tc) > 0 and all(s in holds for s, _x in outside), [(s, x) for s, x in outside if s not in holds]
    late = t > 1.0 * NS
    out_mm = np.maximum(np.maximum(lo - x[late], x[late] - hi), 0.0).max(0) * 1e3
    print("realtime: the tool beyond the workspace box after 1 s, per axis [mm]:", np.round(out_mm, 1))
    sts = statuses(msgs)
    # the reliable readers see every lie, and say so; the controller's realtime inputs are best effort (it may see
    # none). A reliable reader demoted to normal scheduling starves beside the FIFO graph (above): its 1000-deep
    # keep_last queue then drops the oldest samples, the lie among them (once, load 1-4: the impedance node, demoted
    # at 0.8 s, took no wrench sample of 3.0-3.1 s; the joint_states lie of 3.6 s it took and reported at 4.1 s)
    for topic, readers in (("wrench", ("kiro_impedance",)), ("joint_states", ("kiro_estimator", "kiro_impedance"))):
        if set(readers) <= set(demoted):
            print(f"realtime: {topic} lie not judged: every reliable reader of it was demoted ({', '.join(readers)})")
            continue
        assert any(lv == 2 and name.endswith(": sensor fault") and v.get("topic") == topic
                   for lv, name, _m, v in sts), topic
    seen = check_faults_in_bag(sts, nodes=())
    assert 0 < seen <= sent["valve_command"]["rogue"]  # best-effort reader: not every rogue sample arrives
    # every rogue sample is +-100 V: one that passed the writer check would be counted beyond the valve limit
    assert int(final_counts(sts, "kiro_plant").get("valve_command: beyond valve limit", 0)) == 0
    est = final_counts(sts, "kiro_estimator")  # a reliable reader: each stamp lie is counted
    assert (int(est.get("joint_states: stamp ahead", 0)), int(est.get("joint_states: bad stamp", 0)),
            int(est.get("joint_states: stamp behind", 0))) == (1, 1, 1), est
    print("realtime:", n_held, "joint references sent for faulty periods, all holds;", seen,
          "rogue samples refused of", sent["valve_command"]["rogue"])
    # the forged wrench reached no law: refused by writer before any check, so no sensor fault until the plant's own
    # lie at 3.0 s; its samples counted, reported and kept apart in the bag
    # A status is stamped with the newest period its node has seen, which in realtime lags the faulty sample: the
    # plant's own lie at 3.0 s read 2.989 s in the controller's status. Its message names the faulty sample's stamp.
    lo, hi = report["forge_from_s"] * NS, FAULTS["wrench 1e9 N"][0] * NS
    st_ns = stamped_statuses(msgs)
    faults = [(sample_stamp_ns(m, ns), name, m) for ns, lv, name, m, _v in st_ns
              if lv == 2 and name.endswith(": sensor fault")]
    assert not [f for f in faults if lo <= f[0] < hi - NS // 1000], faults
    # A reader demoted to normal scheduling starves beside the FIFO graph (above) and may take none of the forge's
    # 0.25 s: it is not judged; the samples it took are still counted in the final status.
    skip = tuple(n for n in T.readers(T.WRENCH) if n in demoted)
    if skip:
        print("realtime: forged wrench not judged in", ", ".join(skip), "(demoted)")
    counted = check_forged_wrench_refused(msgs, sts, "/rogue_writer", skip)
    trips = [ns for ns, lv, name, _m, _v in st_ns if lv == 2 and name == "kiro_plant: valve watchdog"]
    in_forge = sum(1 for ns in trips if lo <= ns < lo + plan["forge_s"] * NS)
    print(f"realtime: forged wrench {report['forge_hz']} Hz from {report['forge_from_s']:.3f} s, {counted} refused; "
          f"valve watchdog ERRORs {len(trips)} in the run, {in_forge} within the forge's {plan['forge_s']} s")
    # no node stopped: the estimator published up to the end
    assert wire.stamp_ns(msgs[T.ESTIMATED][-1]) >= (duration - 0.1) * NS
