"""The pip-installed ament layout in .venv: what `ros2 run kiro_hydraulic <exe>` needs, and env.sh.

Run `make venv` first (it reinstalls the package when sources change); the test checks the installed
copy, so a stale install fails it.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest
from ros_procs import claim_test_domain

ROOT = Path(__file__).resolve().parents[1]
VENV = ROOT / ".venv"
EXECUTABLES = ("kiro_plant", "kiro_estimator", "kiro_controller", "kiro_impedance", "kiro_recorder", "kiro_foxglove",
               "kiro_container")
NODES = EXECUTABLES[:4]

pytestmark = pytest.mark.graph  # starts the installed node executables


@pytest.fixture(autouse=True, scope="module")
def installed_package():
    """These tests start the executables `make venv` installs: without them they fail, saying so."""
    assert (VENV / "bin" / "python").exists(), "no .venv: run make venv"


def sourced(cmd: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("AMENT_PREFIX_PATH", "PYTHONPATH", "VIRTUAL_ENV")}
    env["PATH"] = "/usr/bin:/bin"
    return subprocess.run(["bash", "-c", f". {ROOT / 'env.sh'} && {cmd}"], env=env, capture_output=True, text=True,
                          timeout=120, cwd="/")


def test_ament_index_marker_package_xml_and_executables():
    assert (VENV / "share/ament_index/resource_index/packages/kiro_hydraulic").is_file()
    assert "<name>kiro_hydraulic</name>" in (VENV / "share/kiro_hydraulic/package.xml").read_text()
    for exe in EXECUTABLES:
        path = VENV / "lib/kiro_hydraulic" / exe
        assert path.is_file() and os.access(path, os.X_OK), path


def test_env_sh_makes_the_venv_an_ament_prefix():
    proc = sourced("python -c 'from ament_index_python.packages import get_package_prefix as g; "
                   "print(g(\"kiro_hydraulic\"))'; echo $AMENT_PREFIX_PATH")
    prefix, ament = proc.stdout.split()
    assert proc.returncode == 0, proc.stderr
    assert Path(prefix).resolve() == VENV.resolve() and str(VENV) in ament.split(":")


@pytest.mark.parametrize("exe", NODES)
def test_each_installed_executable_starts(exe):
    """What `ros2 run` executes: <prefix>/lib/kiro_hydraulic/<exe>, from outside the source tree."""
    path = VENV / "lib/kiro_hydraulic" / exe
    ok = sourced(f"{path} --help")
    assert ok.returncode == 0 and "params-file" in ok.stdout, ok.stderr
    bad = sourced(f"ROS_DOMAIN_ID={claim_test_domain()} {path} --ros-args -p plant.dt_s:=-1.0")
    assert bad.returncode == 2 and "plant.dt_s" in bad.stderr, bad.stderr


def test_the_container_hosts_named_nodes_and_refuses_a_bad_parameter_or_node_name():
    path = VENV / "lib/kiro_hydraulic/kiro_container"
    ok = sourced(f"{path} kiro_estimator kiro_impedance --help")
    assert ok.returncode == 0 and "params-file" in ok.stdout, ok.stderr
    domain = claim_test_domain()
    bad = sourced(f"ROS_DOMAIN_ID={domain} {path} kiro_estimator kiro_impedance --ros-args -p plant.dt_s:=-1.0")
    assert bad.returncode == 2 and "plant.dt_s" in bad.stderr, bad.stderr
    for args in ("", "kiro_estimator kiro_nothing", "kiro_estimator kiro_estimator"):
        wrong = sourced(f"ROS_DOMAIN_ID={domain} {path} {args} --ros-args")
        assert wrong.returncode == 2 and wrong.stderr.startswith("kiro_container: name each node once"), wrong.stderr
