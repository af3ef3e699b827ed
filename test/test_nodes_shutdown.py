"""`kiro run` on Ctrl-C (exit 130) or SIGTERM (exit 143): every node process is stopped, none is left
behind, and the recorder's bag is closed properly (`kiro bag check` exit 0)."""

from __future__ import annotations

import contextlib
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from ros_procs import wait_until

from kiro_hydraulic.launcher.observer import GraphObserver

pytestmark = pytest.mark.graph  # starts ROS node processes

ROOT = Path(__file__).resolve().parents[1]


def _text(path: Path, missing: str = "") -> str:
    try:
        return path.read_text(errors="replace")
    except OSError:
        return missing


def _children(pid: int) -> set[int]:
    out = subprocess.run(["ps", "-eo", "pid,ppid"], capture_output=True, text=True).stdout.split("\n")[1:]
    kids = {int(c) for c, p in (ln.split() for ln in out if ln.strip()) if int(p) == pid}
    return kids


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)], ids=["ctrl-c", "sigterm"])
def test_signal_stops_every_node_and_closes_the_bag(tmp_path, sig, code):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    logs = tmp_path / "logs"
    # as a terminal's foreground job: SIGINT not ignored (a test run started as a background job of a shell
    # without job control, e.g. `make test &` in a script, passes SIGINT ignored down to every child, and kiro
    # run then rightly ignores the Ctrl-C)
    proc = subprocess.Popen([sys.executable, "-m", "kiro_hydraulic.cli.main", "run", "--duration", "60",
                             "--bag", str(tmp_path / "run.mcap"), "--log-dir", str(logs)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    first = ""  # kiro run's start line names the domain before any node starts
    while not (domain := re.search(r"ROS_DOMAIN_ID=(\d+)", first)) and (line := proc.stderr.readline()):
        first += line
    assert domain, first + proc.stderr.read()
    # signal a graph that is stepping: the plant says so on /diagnostics once every node is ready
    watcher = GraphObserver(int(domain.group(1)), "kiro_shutdown_test")
    try:
        stepping = watcher.wait(lambda: watcher.stepping_at is not None or proc.poll() is not None, 120)
    finally:
        watcher.close()
    assert stepping and proc.poll() is None, f"the graph did not step: {first}{_text(logs / 'kiro_plant.log')}"
    kids = _children(proc.pid)
    assert len(kids) >= 5, f"not every node process is running: {kids}"  # the recorder and four nodes
    proc.send_signal(sig)
    # kiro run's escalation may take 2 x (8 + 2 + 2) s (nodes, then the recorder) on a loaded host: 60 s is
    # above that, below a hang (runs here take 7-10 s)
    try:
        _, err = proc.communicate(timeout=60)
        err = first + err
    except subprocess.TimeoutExpired:  # say what hangs, then clean up
        alive = sorted(k for k in kids if os.path.exists(f"/proc/{k}"))
        stacks = subprocess.run(["ps", "-o", "pid,stat,etime,args", "-p", ",".join(map(str, [proc.pid, *kids]))],
                                capture_output=True, text=True).stdout
        for k in [proc.pid, *kids]:
            with contextlib.suppress(ProcessLookupError):
                os.kill(k, signal.SIGKILL)
        _, err = proc.communicate(timeout=10)
        err = first + err
        tails = {f.name: f.read_text(errors="replace").splitlines()[-5:] for f in sorted(logs.glob("*.log"))}
        pytest.fail(f"kiro run still running 60 s after the signal; children alive {alive}\n{stacks}\n"
                    f"kiro run stderr: {err[-2000:]}\nnode logs: {tails}")
    assert proc.returncode == code, err

    def alive():
        return [k for k in kids if "Z" not in _text(Path(f"/proc/{k}/stat"), "0 (gone) Z").split()[2]]
    wait_until(lambda: not alive(), 10)  # a node that is just exiting; an orphan stays
    assert not alive(), f"orphan node processes {alive()}"
    bag_check = [sys.executable, "-m", "kiro_hydraulic.cli.main", "bag", "check", str(tmp_path / "run.mcap")]
    check = subprocess.run(bag_check,
                           env=env, capture_output=True, text=True, timeout=60)
    assert check.returncode == 0, check.stdout + check.stderr


def test_a_teardown_past_its_deadline_prints_where_it_hangs_and_exits_1():
    """A node process whose teardown hangs (rclpy or DDS shutdown) does not hang its caller."""
    code = ("import time\nimport kiro_hydraulic.graph as G\nimport kiro_hydraulic.nodes.process as L\n"
            "G.EXIT_MARGIN_S = 0.3\n"
            "L.bound_teardown(0)\ndef shutting_down():\n    time.sleep(60)\nshutting_down()\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=30,
                          cwd=Path(__file__).resolve().parents[1])
    assert proc.returncode == 1, (proc.returncode, proc.stderr)
    assert "Timeout" in proc.stderr and "shutting_down" in proc.stderr, proc.stderr
