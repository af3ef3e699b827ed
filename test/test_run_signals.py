"""`kiro run`'s exit code names the signal that stopped it (Ctrl-C 130, SIGTERM 143), also when the signal
lands inside an rclpy callback: called from C++, pybind11 turns the KeyboardInterrupt or Terminated raised
there into a RuntimeError ("Unable to convert call argument ..."), which must not read as a failed run
(exit 1). The graph itself is replaced by a stand-in here; test_nodes_shutdown.py signals a real one.

The stop of a graph (launcher/processes.py ``stop``): each process's SIGINT grace, the signal that ended it,
and which exits fail a run (cli/run.py ``exit_verdict``): a node process that took kiro run's SIGTERM only
after its final report fails nothing (docs/decisions/0022); a crash, or a kill before the report, does."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import pytest

from kiro_hydraulic.cli import main as cli
from kiro_hydraulic.cli import run
from kiro_hydraulic.launcher import processes

PYBIND11 = "Unable to convert call argument '0' to Python object"


def _graph_stopped_by(sig: int, inside_callback: bool):
    """A run_graph stand-in: ``sig`` arrives while it runs, inside a C++-called callback or not."""

    def fake_run_graph(*_a, **_kw):
        if not inside_callback:
            signal.raise_signal(sig)
        try:
            signal.raise_signal(sig)
        except BaseException:  # what pybind11 does to an exception leaving a Python callback
            raise RuntimeError(PYBIND11) from None
        raise AssertionError("the signal raised nothing")

    return fake_run_graph


@pytest.mark.parametrize("inside_callback", [False, True], ids=["in-python", "in-rclpy-callback"])
@pytest.mark.parametrize(("sig", "code", "says"), [(signal.SIGINT, 130, "interrupted"),
                                                    (signal.SIGTERM, 143, "terminated")], ids=["ctrl-c", "sigterm"])
def test_a_stop_signal_exits_with_its_code_wherever_it_lands(monkeypatch, capsys, sig, code, says, inside_callback):
    monkeypatch.setattr(run, "run_graph", _graph_stopped_by(sig, inside_callback))
    # Ctrl-C as in a foreground run: pytest may have inherited SIGINT ignored (started as a background job)
    outer = signal.signal(sig, signal.default_int_handler) if sig == signal.SIGINT else None
    try:
        before = signal.getsignal(sig)
        assert cli.main(["run", "--duration", "0.2"]) == code
        err = capsys.readouterr().err
        assert err.strip().splitlines()[-1] == f"kiro run: {says}" and PYBIND11 not in err, err
        assert signal.getsignal(sig) == before  # kiro run's handlers are gone with it
    finally:
        if outer is not None:
            signal.signal(sig, outer)


def test_a_runtime_error_without_a_signal_is_a_failed_run(monkeypatch, capsys):
    def broken(*_a, **_kw):
        raise RuntimeError("the plant process died")

    monkeypatch.setattr(run, "run_graph", broken)
    assert cli.main(["run", "--duration", "0.2"]) == 1
    assert capsys.readouterr().err.strip().splitlines()[-1] == "kiro run: the plant process died"


class _Seen(Exception):
    """The stand-in graph's way out, with the SIGINT handler it ran under."""


def test_an_ignored_ctrl_c_stays_ignored(monkeypatch):
    """Started as a background job of a shell without job control, kiro run inherits SIGINT ignored: it must
    not take it back (the run then ends on SIGTERM or its duration only)."""

    def record(*_a, **_kw):
        raise _Seen(signal.getsignal(signal.SIGINT))

    monkeypatch.setattr(run, "run_graph", record)
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with pytest.raises(_Seen) as seen:
            cli.main(["run", "--duration", "0.2"])
    finally:
        signal.signal(signal.SIGINT, old)
    assert seen.value.args == (signal.SIG_IGN,)


# --- the stop of a graph: graces, escalation, what a late SIGTERM means -------------------------------------------

CHILD = {  # plain Python processes (no ROS): each prints "ready" once its handlers are in place, then waits
    "clean": "import signal, sys\nsignal.signal(signal.SIGINT, lambda *a: sys.exit(0))",
    "deaf": "import signal\nsignal.signal(signal.SIGINT, signal.SIG_IGN)",
    "stubborn": "import signal\nfor s in (signal.SIGINT, signal.SIGTERM): signal.signal(s, signal.SIG_IGN)",
}


def _child(code: str) -> subprocess.Popen:
    """``code``, then "ready" on stdout, then a wait for signals; its own process group (as kiro run's nodes)."""
    p = subprocess.Popen([sys.executable, "-c", code + "\nprint('ready', flush=True)\nwhile True: signal.pause()"],
                         stdout=subprocess.PIPE, text=True, start_new_session=True)
    assert p.stdout.readline().strip() == "ready"
    return p


def test_stop_gives_each_process_its_own_grace_and_says_which_signal_ended_it(monkeypatch):
    monkeypatch.setattr(processes, "KILL_WAIT_S", 0.3)
    procs = {name: _child(CHILD[kind]) for name, kind in
             (("clean", "clean"), ("deaf", "deaf"), ("stubborn", "stubborn"), ("patient", "deaf"))}
    seen = {}

    def idle():  # once "deaf" took its SIGTERM, "patient" (same code, a long grace) must still be waiting
        if procs["deaf"].poll() is not None and "patient" not in seen:
            seen["patient"] = procs["patient"].poll()
            procs["patient"].kill()  # not kiro run's signal: stop() still saw only its SIGINT
        time.sleep(0.01)  # the polling period of kiro run's own idle (its observer's spin)

    out = processes.stop(procs, {"clean": 0.3, "deaf": 0.3, "stubborn": 0.3, "patient": 60.0}, idle=idle)
    assert seen == {"patient": None}
    assert {n: (o["signal"], p.returncode) for n, (o, p) in ((n, (out[n], procs[n])) for n in procs)} == {
        "clean": ("SIGINT", 0), "deaf": ("SIGTERM", -signal.SIGTERM), "stubborn": ("SIGKILL", -signal.SIGKILL),
        "patient": ("SIGINT", -signal.SIGKILL)}
    assert 0.3 <= out["deaf"]["exit_s"] < out["stubborn"]["exit_s"]  # its grace, then its SIGTERM's wait too
    for p in procs.values():
        p.stdout.close()


def test_a_node_process_dies_of_sigterm_only_once_python_has_finished_with_it():
    """Why a node process's -15 means its teardown was over: a node's SIGTERM handler only ends its loops
    (nodes/process.py), so a SIGTERM during the run or its Python teardown is taken by it; the interpreter
    restores the default action as it finalizes, where rclpy's and DDS's objects are destroyed, and a SIGTERM
    there kills. The stand-in's finalization is a destructor that does not return."""
    code = ("import os, signal, sys, time\n"
            "signal.signal(signal.SIGTERM, lambda *a: print('taken', flush=True))\n"
            "signal.signal(signal.SIGINT, lambda *a: sys.exit(0))\n"
            "class Handles:\n"
            "    def __del__(self):\n"
            "        os.write(1, b'finalizing\\n')\n"
            "        time.sleep(60)  # stands for a slow DDS teardown\n"
            "handles = Handles()\n")
    p = _child(code)
    try:
        p.send_signal(signal.SIGTERM)
        assert p.stdout.readline().strip() == "taken" and p.poll() is None  # during the run: the handler's
        p.send_signal(signal.SIGINT)
        assert p.stdout.readline().strip() == "finalizing"
        p.send_signal(signal.SIGTERM)
        assert p.wait(timeout=30) == -signal.SIGTERM
    finally:
        p.kill()
        p.wait()
        p.stdout.close()


def test_a_graph_process_grace_outlasts_its_own_teardown_bound():
    """kiro run's SIGTERM must not come before a node process's own bound (exit 1 with every thread's stack in
    its log), nor cut the waits for its readers short: one per node it hosts."""
    from kiro_hydraulic.graph import READERS_WAIT_S, exit_deadline_s

    for nodes in {len(n) for layout in processes.LAYOUTS.values() for n in layout.values()}:
        assert processes.graph_grace_s(nodes) > exit_deadline_s(nodes) >= READERS_WAIT_S * nodes
    assert processes.graph_grace_s(1) > processes.STOP_GRACE_S  # the 8 s that cut a 5 s readers wait short


def _result(codes: dict, took: dict | None = None, missing: tuple = (), plant_timing: bool = True) -> dict:
    """A run_graph result of the per-node layout with the recorder; ``took``: processes' last stop signal."""
    nodes = ("kiro_plant", "kiro_estimator", "kiro_controller", "kiro_impedance")
    timing = {n: ({"cycles": 3001} if n not in missing else None) for n in nodes}
    if not plant_timing:
        timing["kiro_plant"] = None
    returncodes = {"kiro_recorder": 0, **{n: 0 for n in nodes}, **codes}
    teardown = {n: {"exit_s": 0.4, "signal": "SIGINT"} for n in returncodes if n != "kiro_plant"}
    teardown.update({n: {"exit_s": 22.0, "signal": s} for n, s in (took or {}).items()})
    return {"timing": timing, "returncodes": returncodes, "processes": {n: [n] for n in nodes},
            "plant_process": "kiro_plant", "recorder": True,
            "recorder_final": None if "kiro_recorder" in missing else {"rt": None},
            "teardown": teardown, "injections": [], "layout": "per-node", "wall_time_total_s": 30.0}


TERM, KILL = -signal.SIGTERM, -signal.SIGKILL


@pytest.mark.parametrize(("result", "inject", "complete", "failed", "slow"), [
    (_result({}), [], True, {}, {}),
    (_result({"kiro_impedance": TERM}, {"kiro_impedance": "SIGTERM"}), [], True, {}, {"kiro_impedance": "SIGTERM"}),
    (_result({"kiro_recorder": KILL}, {"kiro_recorder": "SIGKILL"}), [], True, {}, {"kiro_recorder": "SIGKILL"}),
    (_result({"kiro_impedance": TERM}, {"kiro_impedance": "SIGTERM"}), [], None, {}, {"kiro_impedance": "SIGTERM"}),
    # a crash, or the process's own teardown bound
    (_result({"kiro_controller": 1}), [], True, {"kiro_controller": 1}, {}),
    # SIGTERMed before its final timing: its work may be cut short
    (_result({"kiro_impedance": TERM}, {"kiro_impedance": "SIGTERM"}, missing=("kiro_impedance",)), [], True,
     {"kiro_impedance": TERM}, {}),
    (_result({"kiro_recorder": TERM}, {"kiro_recorder": "SIGTERM"}, missing=("kiro_recorder",)), [], True,
     {"kiro_recorder": TERM}, {}),
    # a SIGTERM kiro run did not send (it exited within its grace)
    (_result({"kiro_impedance": TERM}), [], True, {"kiro_impedance": TERM}, {}),
    # the bag incomplete, the plant without its final timing
    (_result({"kiro_impedance": TERM}, {"kiro_impedance": "SIGTERM"}), [], False, {"kiro_impedance": TERM}, {}),
    (_result({"kiro_impedance": TERM}, {"kiro_impedance": "SIGTERM"}, plant_timing=False), [], True,
     {"kiro_impedance": TERM}, {}),
    # killed by an injection that was its last: expected dead; restarted after it: not
    (_result({"kiro_controller": KILL}, missing=("kiro_controller",)), [("kill", "kiro_controller", 2.0)], True, {},
     {}),
    (_result({"kiro_controller": KILL}, missing=("kiro_controller",)),
     [("kill", "kiro_controller", 2.0), ("start", "kiro_controller", 2.5)], True, {"kiro_controller": KILL}, {}),
], ids=["clean", "late-sigterm", "late-sigkill-recorder", "late-sigterm-no-bag", "crash", "sigterm-before-report",
        "recorder-before-report", "foreign-sigterm", "bag-incomplete", "plant-unfinished", "injected-kill",
        "killed-then-restarted"])
def test_which_exits_fail_a_run(result, inject, complete, failed, slow):
    assert run.exit_verdict(result, inject, complete) == (failed, slow)


@pytest.mark.parametrize(("codes", "took", "rc", "says"), [
    ({"kiro_impedance": TERM}, {"kiro_impedance": "SIGTERM"}, 0,
     "kiro run: warning: kiro_impedance exited on kiro run's SIGTERM (22.0 s after its SIGINT), after its final "
     "report: its teardown is slow, the run is complete"),
    ({"kiro_estimator": 1}, {}, 1, "kiro run: unclean exit codes {'kiro_estimator': 1}"),
], ids=["slow-teardown", "crash"])
def test_kiro_run_says_which_exit_it_forgave_and_which_failed_it(monkeypatch, capsys, codes, took, rc, says):
    monkeypatch.setattr(run, "run_graph", lambda *_a, **_kw: _result(codes, took))
    assert cli.main(["run", "--duration", "0.2", "--json"]) == rc
    captured = capsys.readouterr()
    assert captured.err.strip().splitlines()[-1] == says, captured.err
    summary = json.loads(captured.out)
    assert summary["teardown"]["kiro_impedance"]["signal"] == took.get("kiro_impedance", "SIGINT")


GONE_READER = """
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import QoSProfile, ReliabilityPolicy
rclpy.init()
node = rclpy.create_node("kiro_gone_reader")
want, seen = {"kiro_estimator", "kiro_controller", "kiro_impedance"}, set()
def on_diag(msg):
    before = want <= seen
    seen.update(st.name.split(":")[0] for st in msg.status)
    if want <= seen and not before:
        print("got", flush=True)  # every node of the container has matched this reader
node.create_subscription(DiagnosticArray, "/diagnostics", on_diag,
                         QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
rclpy.spin(node)
"""
LONG_LEASE = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="kiro_gone_reader" is_default_profile="true">
    <rtps><builtin><discovery_config><leaseDuration><sec>120</sec></leaseDuration></discovery_config></builtin></rtps>
  </participant>
</profiles>
"""


@pytest.mark.graph
def test_a_container_whose_nodes_each_wait_for_a_gone_reader_is_let_finish(tmp_path):
    """A reader of /diagnostics SIGKILLed mid-run stays matched until its lease ends (120 s here) and never
    acknowledges: each of the three nodes of the split layout's container waits READERS_WAIT_S for it at its stop,
    one after the other. Its grace covers that (8 s did not: SIGTERM, which its handler takes, then SIGKILL at
    10 s, before the third node's final timing), so it exits 0 on its SIGINT with every final timing."""
    import threading

    from ros_procs import start, wait_for_line

    from kiro_hydraulic.config import load_config
    from kiro_hydraulic.graph import READERS_WAIT_S
    from kiro_hydraulic.launcher.domain import claim_domain, graph_env
    from kiro_hydraulic.launcher.run import graph_overrides, run_graph

    cfg = load_config("step_wall", overrides=graph_overrides({"scenario.duration_s": 0.5}, "tank", "lockstep", False))
    profile = tmp_path / "long_lease.xml"
    profile.write_text(LONG_LEASE)
    out: dict = {}
    with claim_domain() as domain:
        th = threading.Thread(target=lambda: out.update(r=run_graph(cfg, None, tmp_path, domain=domain,
                                                                    layout="split")), daemon=True)
        th.start()
        env = {**graph_env(domain), "FASTRTPS_DEFAULT_PROFILES_FILE": str(profile)}
        reader = start(["-c", GONE_READER], env)
        try:  # killed once each of the container's nodes has sent it something (so each one waits for it at the end)
            assert wait_for_line(reader, "got", 120), "the reader got no /diagnostics from each container node"
        finally:
            reader.kill()
            reader.wait()
        th.join(timeout=300)
    assert "r" in out, "run_graph raised or did not end (see the log above)"
    r = out["r"]
    control = r["teardown"]["kiro_control"]
    assert (r["returncodes"]["kiro_control"], control["signal"]) == (0, "SIGINT"), (r["returncodes"], r["teardown"])
    assert control["exit_s"] > 2 * READERS_WAIT_S, control  # the waits this is about did happen
    assert all(r["timing"][n] is not None for n in r["processes"]["kiro_control"]), r["timing"]
    assert run.exit_verdict(r, [], None) == ({}, {})
