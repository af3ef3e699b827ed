"""Real-time process settings (kiro_hydraulic/rt.py): who asks for what, what a process gets, the runaway guard.

The settings are applied in child processes (a scheduling change must not leak into the test runner).
The machine runs these tests as root, so SCHED_FIFO is granted; the refusal is checked in a child that
has given up root (uid nobody: no RLIMIT_RTPRIO, no CAP_IPC_LOCK). The last test runs the graph.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

import pytest

from kiro_hydraulic import rt
from kiro_hydraulic.bag.reader import read_messages
from kiro_hydraulic.config import load_config
from kiro_hydraulic.launcher.processes import launcher_priority, start
from kiro_hydraulic.launcher.run import graph_overrides, run_graph, run_report

CHILD = r'''
import json, os, signal, sys, time
from kiro_hydraulic import rt
want = json.loads(sys.argv[1])
if sys.argv[4] == "blocked":  # as a node process does before rclpy.init
    rt.block_guard_signal()
else:  # whatever the test runner's mask, which a child inherits
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGXCPU})
if sys.argv[2] == "nobody":
    os.setgid(65534); os.setuid(65534)
if sys.argv[3] == "starved":  # before the guard: an import at real-time priority would be its runaway
    import threading
    import numpy as np
    a = np.random.default_rng(0).random((1000, 1000))
g = rt.apply(want)
out = {"granted": g.summary(), "status": list(rt.status("n", g)[:3]),
       "policies": sorted({os.sched_getscheduler(int(t)) for t in os.listdir("/proc/self/task")})}
if sys.argv[3] == "runaway":  # never blocks: the guard must demote it, and the loop goes on
    time.sleep(0.01)  # blocks: the guard counts from here
    t0 = time.perf_counter()
    while os.sched_getscheduler(0) != os.SCHED_OTHER and time.perf_counter() - t0 < 3.0:
        pass
    out["demoted_after_ms"] = (time.perf_counter() - t0) * 1e3
    out["after"] = list(rt.status("n", g)[:3])
    out["policies_after"] = sorted({os.sched_getscheduler(int(t)) for t in os.listdir("/proc/self/task")})
if sys.argv[3] == "starved":  # a GIL-free thread that never blocks, on the main thread's CPU at its priority
    time.sleep(0.01)  # blocks: the guard counts from here
    t0 = time.perf_counter()
    def spin():
        while os.sched_getscheduler(0) != os.SCHED_OTHER and time.perf_counter() - t0 < 3.0:
            a @ a
    busy = threading.Thread(target=spin)
    busy.start()
    while os.sched_getscheduler(0) != os.SCHED_OTHER and time.perf_counter() - t0 < 3.0:
        time.sleep(0.001)  # the main thread blocks each millisecond, a loop between its periods
    out["demoted_after_ms"] = (time.perf_counter() - t0) * 1e3
    busy.join()
    out["after"] = list(rt.status("n", g)[:3])
print(json.dumps(out))
'''


def child(want: dict, user: str = "root", load: str = "none", sigxcpu: str = "blocked") -> dict:
    proc = subprocess.run([sys.executable, "-c", CHILD, json.dumps(want), user, load, sigxcpu], capture_output=True,
                          text=True, timeout=60, env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def cfg(mode: str = "realtime", **rt_values):
    overrides = {"graph.mode": mode, "rt.enabled": True, **{f"rt.{k}": v for k, v in rt_values.items()}}
    return load_config("step_wall", overrides=overrides)


def test_each_role_asks_for_its_priority_and_a_container_for_the_highest_of_its_nodes():
    c = cfg(priority_io=60, priority_inner=55, priority_outer=40)
    assert rt.wanted(c, ["kiro_plant"])["priority"] == 60
    assert rt.wanted(c, ["kiro_controller"])["priority"] == 55
    # the estimator has the inner loop's role: the inner law waits on its estimate (no priority inversion)
    assert rt.wanted(c, ["kiro_estimator"])["priority"] == 55
    assert rt.wanted(c, ["kiro_impedance"])["priority"] == 40
    assert rt.wanted(c, ["kiro_estimator", "kiro_impedance"])["priority"] == 55
    assert rt.wanted(c, ["kiro_recorder"]) == {}  # tools: normal scheduling


def test_realtime_asks_for_real_time_priority_by_default():
    want = rt.wanted(load_config("step_wall", overrides={"graph.mode": "realtime"}), ["kiro_plant"])
    assert want["policy"] == "fifo" and want["priority"] > 0


def test_lockstep_disabled_or_priority_zero_change_nothing():
    assert rt.wanted(cfg("lockstep"), ["kiro_plant"]) == {}
    assert rt.wanted(load_config("step_wall", overrides={"graph.mode": "realtime", "rt.enabled": False}),
                     ["kiro_plant"]) == {}
    assert rt.wanted(cfg(priority_io=0), ["kiro_plant"]) == {}


def test_cpu_pinning_only_when_every_hosted_role_is_pinned():
    assert rt.wanted(cfg(cpu_io=1, cpu_inner=0), ["kiro_plant"])["cpus"] == [1]
    assert rt.wanted(cfg(cpu_io=1, cpu_inner=0), ["kiro_plant", "kiro_controller"])["cpus"] == [0, 1]
    assert rt.wanted(cfg(cpu_io=1), ["kiro_plant", "kiro_controller"])["cpus"] is None  # inner unpinned


def test_every_thread_gets_the_policy_memory_locked_and_the_guard_armed():
    out = child(rt.wanted(cfg(cpu_io=0), ["kiro_plant"]))
    g = out["granted"]
    assert (g["policy"], g["priority"], g["cpus"], g["memory_locked"], g["guard_ms"]) == ("fifo", 40, [0], True, 100)
    assert g["guard_by"] == "thread"
    assert out["policies"] == [os.SCHED_FIFO]
    assert out["status"][0] == 0 and "SCHED_FIFO priority 40" in out["status"][2]


def test_a_refused_setting_is_reported_once_and_the_process_runs_on_at_normal_priority():
    out = child(rt.wanted(cfg(), ["kiro_plant"]), user="nobody")
    g = out["granted"]
    assert g["policy"] == "other" and g["memory_locked"] is False
    assert any(r.startswith("SCHED_FIFO") for r in g["refused"]) and any(r.startswith("mlockall") for r in g["refused"])
    assert out["policies"] == [os.SCHED_OTHER]
    level, name, message = out["status"]
    assert level == 1 and name == "n: realtime" and message.startswith("refused by the OS")


def test_a_loop_that_stops_blocking_is_demoted_before_the_hard_limit_and_goes_on():
    out = child(rt.wanted(cfg(guard_ms=20.0), ["kiro_controller"]), load="runaway")
    print(f"runaway loop at SCHED_FIFO demoted after {out['demoted_after_ms']:.1f} ms (guard 20 ms)")
    assert out["policies"] == [os.SCHED_FIFO]
    assert out["policies_after"] == [os.SCHED_OTHER]  # every thread, not only the runaway one
    assert 20.0 <= out["demoted_after_ms"] < 1000.0  # not before the guard; before the hard limit kills it
    assert out["after"][0] == 2 and "demoted" in out["after"][2]


def test_a_starved_main_thread_does_not_stop_the_guard_from_demoting_the_process_before_the_hard_limit():
    """A thread that never blocks and holds no GIL (a middleware thread under a flood) at the loops'
    priority and CPU keeps a SCHED_FIFO main thread off the CPU: a signal handler, which runs only in the
    main thread, would not run before the hard limit kills the process. The guard thread, one priority
    above, takes SIGXCPU and demotes every thread."""
    want = {**rt.wanted(cfg(cpu_inner=1), ["kiro_controller"]), "lock_memory": False}
    out = child(want, load="starved")
    print(f"starved main thread: the process demoted after {out['demoted_after_ms']:.0f} ms (guard 100 ms)")
    assert out["granted"]["guard_by"] == "thread"
    assert 100.0 <= out["demoted_after_ms"] < 1100.0  # not before the guard; before the hard limit
    assert out["after"][0] == 2 and "demoted" in out["after"][2]


def test_a_process_that_did_not_block_sigxcpu_first_is_guarded_by_the_handler_and_says_so():
    out = child(rt.wanted(cfg(guard_ms=20.0), ["kiro_controller"]), load="runaway", sigxcpu="unblocked")
    assert out["granted"]["guard_by"] == "handler"
    assert out["policies_after"] == [os.SCHED_OTHER] and 20.0 <= out["demoted_after_ms"] < 1000.0


STARTUP_CHILD = r'''
import json, os, resource, sys, time
first = {"policy": os.sched_getscheduler(0), "rttime_soft_us": resource.getrlimit(resource.RLIMIT_RTTIME)[0]}
t0 = time.process_time()
while time.process_time() - t0 < 0.3:  # a start-up that runs 300 ms without blocking (imports, model build)
    pass
from kiro_hydraulic import rt
g = rt.apply(json.loads(sys.argv[1]))
t0 = time.perf_counter()
while time.perf_counter() - t0 < 0.01:  # the loop guard counts from apply's block on
    pass
soft_us = resource.getrlimit(resource.RLIMIT_RTTIME)[0]
print(json.dumps({"first": first, "granted": g.summary(), "rttime_soft_us": soft_us,
                  "policy": os.sched_getscheduler(0)}))
'''


@pytest.mark.graph  # started the way kiro run starts a node (with --ros-args), though the probe is no node
def test_a_process_started_at_its_priority_runs_its_start_up_under_the_start_up_guard_then_the_loop_guard(tmp_path):
    """A process started at real-time priority before exec (rt.enter_before_exec: the hostile-input test's
    publisher) may run longer than rt.guard_ms without blocking during its start-up (it is under the start-up
    guard), and apply() then arms the loop guard without demoting the process."""
    c = cfg(guard_ms=100.0)
    (tmp_path / "startup_probe.py").write_text(STARTUP_CHILD)
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}
    want = rt.wanted(c, ["kiro_controller"])
    proc = start("startup_probe", [], env, tmp_path / "probe.log", args=(json.dumps(want),),
                 rt_start=rt.enter_before_exec(want, 7.0))
    assert proc.wait(60) == 0, (tmp_path / "probe.log").read_text()
    out = json.loads((tmp_path / "probe.log").read_text().splitlines()[-1])
    assert out["first"] == {"policy": os.SCHED_FIFO, "rttime_soft_us": 7_000_000}
    assert out["granted"]["policy"] == "fifo" and not out["granted"].get("demoted"), out
    assert out["rttime_soft_us"] == 100_000 and out["policy"] == os.SCHED_FIFO


def test_kiro_run_itself_asks_for_the_recorders_priority_only_in_realtime_with_children_reset_to_normal():
    assert launcher_priority(cfg(mode="lockstep")) == {} and launcher_priority(cfg(enabled=False)) == {}
    want = launcher_priority(cfg(priority_recorder=35))
    assert want["priority"] == 35 and want["reset_on_fork"] and not want["lock_memory"]


@pytest.mark.graph
def test_a_realtime_run_gets_the_settings_in_every_process_and_reports_any_demotion(tmp_path):
    """kiro run --mode realtime (rt on by default) in the split layout: each process (the recorder too)
    runs at SCHED_FIFO with its memory locked and every node says so once on /diagnostics (in the bag). A
    process the guard demoted (a pass that ran rt.guard_ms without blocking, e.g. the split container's
    start-up on a loaded machine) says so: ERROR on /diagnostics, ``demoted`` in the summary; a node's
    first status may already be the ERROR when the demotion came before it."""
    over = {"scenario.duration_s": 2.0, "rt.enabled": True}
    cfg = load_config("step_wall", overrides=graph_overrides(over, "tank", "realtime", True))
    bag = tmp_path / "rt.mcap"
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, [])
    result = run_graph(cfg, str(bag), tmp_path, layout="split")
    assert signal.pthread_sigmask(signal.SIG_BLOCK, []) == mask  # the caller's signal mask as it was
    assert result["returncodes"][result["plant_process"]] == 0
    granted = run_report(result)["rt"]
    assert set(granted) == {"kiro_plant", "kiro_control", "kiro_recorder"}
    for proc, g in granted.items():
        assert (g["policy"], g["priority"], g["memory_locked"], g["guard_ms"]) == ("fifo", 40, True, 100.0), proc
        assert g["guard_by"] == "thread", proc  # each process blocked SIGXCPU before its first thread
        assert not g.get("refused"), proc
    statuses = {}
    for _topic, _schema, _log_ns, _pub_ns, msg in read_messages(bag, topics=["/diagnostics"]):
        for st in msg.status:
            if st.name.endswith(": realtime"):
                level = st.level[0] if isinstance(st.level, bytes) else int(st.level)
                statuses.setdefault(st.name, []).append((level, st.message))
    demoted = {n for p, g in granted.items() if g.get("demoted") for n in result["processes"].get(p, [p])}
    for node in ("kiro_plant", "kiro_estimator", "kiro_controller", "kiro_impedance"):
        got = statuses.get(f"{node}: realtime", [])
        granted_status = (0, "SCHED_FIFO priority 40, memory locked")
        if node in demoted:  # the status says what holds when it is sent: a start-up pass on a loaded machine
            demotions = [(level, m) for level, m in got if level == 2 and "demoted" in m]  # may come first
            assert demotions and got in ([granted_status, *demotions], demotions), statuses
        else:
            assert got == [granted_status], statuses
