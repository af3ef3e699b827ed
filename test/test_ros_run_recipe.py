"""The README's `ros2 run` recipe: the five installed executables started one by one with the shipped
params files (config/kiro.yaml + config/recorded.yaml) give a complete bag whose `kiro summary` has
the figures of the in-process engine (which `kiro run` reproduces: test_nodes_lockstep.py).

`ros2` itself is not installable here; `ros2 run kiro_hydraulic <exe>` executes
<prefix>/lib/kiro_hydraulic/<exe>, which is what this test starts (from .venv, outside the source tree).
The recorder is started last, after the plant has said it waits for it: the nodes must hold the run
until it is there, so the bag still has every message from period 0 on.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from kiro_hydraulic import topics as T
from kiro_hydraulic.bag import read_metadata, topic_counts
from kiro_hydraulic.cli.main import simulate
from kiro_hydraulic.launcher.domain import claim_domain
from kiro_hydraulic.launcher.observer import GraphObserver

ROOT = Path(__file__).resolve().parents[1]
VENV = ROOT / ".venv"
LIB = VENV / "lib/kiro_hydraulic"
SHARE = VENV / "share/kiro_hydraulic/config"
DURATION = 1.0
TIMING_KEYS = ("sim_time_s", "wall_time_s", "realtime_factor", "wall_time_total_s", "bag")

pytestmark = pytest.mark.graph  # starts the installed node executables of .venv (make venv)


def _start(exe: str, extra: list[str], env: dict, log: Path) -> subprocess.Popen:
    args = [str(LIB / exe), "--ros-args", "--params-file", str(SHARE / "kiro.yaml"), "--params-file",
            str(SHARE / "recorded.yaml"), "-p", f"scenario.duration_s:={DURATION}", *extra]
    return subprocess.Popen(args, env=env, stdout=log.open("w"), stderr=subprocess.STDOUT, cwd=log.parent)


def _wait_for(cond, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > deadline:
            pytest.fail(f"timed out after {timeout_s} s waiting for {what}")
        time.sleep(0.1)


def test_nodes_started_one_by_one_give_a_complete_bag_and_the_engine_summary(tmp_path):
    bag = tmp_path / "run.mcap"
    # what `source env.sh` gives (the venv first on PATH), nothing of the source tree
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "AMENT_PREFIX_PATH")}
    env.update(PATH=f"{VENV / 'bin'}:/usr/bin:/bin", VIRTUAL_ENV=str(VENV), AMENT_PREFIX_PATH=str(VENV),
               PYTHONUNBUFFERED="1", OPENBLAS_NUM_THREADS="1", ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    procs: dict[str, subprocess.Popen] = {}
    logs = {n: tmp_path / f"{n}.log" for n in ("kiro_plant", "kiro_estimator", "kiro_controller", "kiro_impedance",
                                                  "kiro_recorder")}
    with claim_domain() as domain:
        env["ROS_DOMAIN_ID"] = str(domain)
        try:
            for name in ("kiro_plant", "kiro_estimator", "kiro_controller", "kiro_impedance"):
                procs[name] = _start(name, [], env, logs[name])
            # the plant waits for the recorder and says so (WARN on /diagnostics and in its log, every 5 s)
            watcher = GraphObserver(domain, "kiro_recipe_test")
            try:
                watcher.wait(lambda: "graph.extra_subscribers" in watcher.waiting.get("kiro_plant", ""), 180)
            finally:
                watcher.close()
            assert "graph.extra_subscribers" in watcher.waiting.get("kiro_plant", ""), logs["kiro_plant"].read_text()
            assert procs["kiro_plant"].poll() is None
            procs["kiro_recorder"] = _start("kiro_recorder", ["-p", f"bag_path:={bag}"], env, logs["kiro_recorder"])
            _wait_for(lambda: procs["kiro_plant"].poll() is not None, 300, "the plant to finish the run")
            assert procs["kiro_plant"].returncode == 0, logs["kiro_plant"].read_text()[-2000:]
            for name in ("kiro_estimator", "kiro_controller", "kiro_impedance"):  # Ctrl-C, the recorder last
                procs[name].send_signal(signal.SIGINT)
            for name in ("kiro_estimator", "kiro_controller", "kiro_impedance"):
                assert procs[name].wait(timeout=60) == 0, logs[name].read_text()[-2000:]
            procs["kiro_recorder"].send_signal(signal.SIGINT)
            assert procs["kiro_recorder"].wait(timeout=60) == 0, logs["kiro_recorder"].read_text()[-2000:]
        finally:
            for p in procs.values():
                if p.poll() is None:
                    p.kill()
                    p.wait()
    n = int(round(DURATION / 0.001)) + 1
    counts = topic_counts(bag)
    for t in T.TOPICS:
        if t.rate == "1 kHz":
            assert counts.get("/" + t.name) == n, (t.name, counts.get("/" + t.name))
    meta = read_metadata(bag, "kiro_run")
    assert (meta["scenario"], meta["controller"]) == ("step_wall", "tank")
    kiro = subprocess.run([str(VENV / "bin/kiro"), "summary", str(bag)], capture_output=True, text=True, env=env,
                          timeout=120, cwd=tmp_path)
    assert kiro.returncode == 0, kiro.stderr
    got = {k: v for k, v in json.loads(kiro.stdout).items() if k not in TIMING_KEYS}
    assert got.pop("complete") is True, got  # the recorder closed the bag with its end record
    want = {k: v for k, v in simulate("step_wall", "tank", {"scenario.duration_s": DURATION}).items()
            if k not in TIMING_KEYS}
    assert got == want
