"""launch/kiro.launch.py as installed (share/kiro_hydraulic/launch): it loads without `launch`/`launch_ros`
(neither is on PyPI), declares the arguments the README names, starts only executables and files the
package installs, and its node list and parameters are `kiro run`'s."""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

import pytest

from kiro_hydraulic import graph
from kiro_hydraulic.config import ConfigError, load_config
from kiro_hydraulic.launcher.domain import FASTDDS_PROFILES, transport_env
from kiro_hydraulic.launcher.processes import NODES
from kiro_hydraulic.launcher.run import graph_overrides

ROOT = Path(__file__).resolve().parents[1]
VENV = ROOT / ".venv"
LAUNCH = VENV / "share/kiro_hydraulic/launch/kiro.launch.py"
SHARE_CONFIG = VENV / "share/kiro_hydraulic/config"



@pytest.fixture(autouse=True, scope="module")
def installed_package():
    """These tests read the files `make venv` installs: without them they fail, saying so."""
    assert (VENV / "bin" / "python").exists(), "no .venv: run make venv"


@pytest.fixture(scope="module")
def launch_file():
    spec = importlib.util.spec_from_file_location("kiro_launch", LAUNCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # `launch` is imported only inside generate_launch_description
    return module


def test_installed_with_the_arguments_of_the_readme(launch_file):
    assert LAUNCH.is_file()
    assert LAUNCH.read_text() == (ROOT / "launch/kiro.launch.py").read_text()
    assert set(launch_file.ARGUMENTS) == {"mode", "scenario", "controller", "bag", "params_file", "transport"}
    if importlib.util.find_spec("launch") is None:  # here: generate_launch_description says what is missing
        with pytest.raises(ModuleNotFoundError, match="launch"):
            launch_file.generate_launch_description()


@pytest.mark.parametrize(("mode", "scenario", "controller", "bag"), [
    ("lockstep", "step_wall", "tank", "/tmp/run.mcap"), ("realtime", "rippled_wall", "conventional", "")])
def test_node_list_and_parameters_are_kiro_runs(launch_file, mode, scenario, controller, bag):
    params = str(SHARE_CONFIG / "kiro.yaml")
    procs = launch_file.graph_processes(mode, scenario, controller, bag, params)
    recorded = bool(bag)
    assert [p["name"] for p in procs] == (["kiro_recorder"] if recorded else []) + list(NODES)
    for p in procs:
        exe = VENV / "lib/kiro_hydraulic" / p["executable"]
        assert exe.is_file() and os.access(exe, os.X_OK), exe  # what ros2 run / launch_ros execute
        files = [x for x in p["parameters"] if isinstance(x, str)]
        assert files == [params] and Path(files[0]).is_file()
    # every graph node gets the configuration kiro run validates and writes for the same options
    kiro_run = load_config(scenario, overrides=graph_overrides({}, controller, mode, recorded))
    for p in procs:
        (overrides,) = [x for x in p["parameters"] if isinstance(x, dict)]
        schema = {k: v for k, v in overrides.items() if k not in ("bag_path", "use_sim_time")}
        assert load_config(schema["scenario.name"], base=params, overrides=schema) == kiro_run, p["name"]
    if recorded:
        (rec,) = [x for x in procs[0]["parameters"] if isinstance(x, dict)]
        assert rec["bag_path"] == bag and rec["use_sim_time"] is True
        assert graph.node_parameters(graph.RECORDER, bag) == {"bag_path": bag, "use_sim_time": True}


@pytest.mark.parametrize("transport", ["shm", "udp"])
def test_a_transport_gives_every_node_kiro_runs_variables_and_none_keeps_the_shells(launch_file, transport,
                                                                                      monkeypatch):
    params = str(SHARE_CONFIG / "kiro.yaml")
    for var in ("RMW_IMPLEMENTATION", "FASTRTPS_DEFAULT_PROFILES_FILE"):
        monkeypatch.delenv(var, raising=False)
    procs = launch_file.graph_processes("lockstep", "step_wall", "tank", "/tmp/run.mcap", params, transport)
    assert [p["env"] for p in procs] == [transport_env(transport, {})] * len(procs)
    # the profile it names exists, and make venv installs it beside kiro.yaml
    profile = Path(procs[0]["env"]["FASTRTPS_DEFAULT_PROFILES_FILE"])
    name = FASTDDS_PROFILES[transport]
    assert profile.name == name and profile.is_file() and (SHARE_CONFIG / name).is_file()
    shell = launch_file.graph_processes("lockstep", "step_wall", "tank", "/tmp/run.mcap", params, "")
    assert [p["env"] for p in shell] == [{}] * len(shell)
    with pytest.raises(ConfigError, match="allowed one of shm, udp"):
        launch_file.graph_processes("lockstep", "step_wall", "tank", "", params, "tcp")
