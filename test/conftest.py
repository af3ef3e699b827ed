"""Shared fixtures (the shipped configuration and the arm model built from it) and the tier guard.

Two tiers (README, "The two commands"): ``make test`` runs every test, ``make test-fast`` only those
marked neither ``graph`` nor ``slow`` (pyproject.toml registers the markers). A test that starts a
ROS node process or an rclpy context must be marked ``graph``, or the fast tier would silently grow
DDS discovery waits: :func:`_unmarked_tests_start_no_graph` fails such a test. It sees what the test's
own process starts (directly, through ``run_graph``, a forked worker or a wider-scoped fixture it sets
up); what a CLI subprocess starts
(``kiro run``, ``kiro replay``, ``kiro sweep --mode lockstep``) is beyond it: those tests are marked
by hand, and the fast tier's time shows a miss.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from kiro_hydraulic.config import load_config
from kiro_hydraulic.model.arm import KiroArm

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))  # probe, readme_tables: not installed


NODE_EXECUTABLES = ("kiro_plant", "kiro_estimator", "kiro_controller", "kiro_impedance", "kiro_recorder")


@pytest.fixture(scope="session")
def cfg():
    return load_config()


@pytest.fixture(scope="session")
def arm(cfg):
    return KiroArm.from_config(cfg)


def starts_ros(args) -> bool:
    """Whether a command line starts a ROS node: ROS arguments, a node module or executable, ros2.

    ``kiro run`` and ``kiro replay`` are not caught here: their error paths (the CLI tests) start no node.
    """
    words = args.split() if isinstance(args, str | bytes) else [str(a) for a in args]
    words = [w.decode() if isinstance(w, bytes) else w for w in words]
    return "--ros-args" in words or any(
        w.startswith("kiro_hydraulic.nodes") or w.rsplit("/", 1)[-1] in ("ros2", *NODE_EXECUTABLES) for w in words)


_UNMARKED: list[str] = []  # the node id of the unmarked test being set up, run or torn down, if any


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item):
    _UNMARKED[:] = [] if item.get_closest_marker("graph") else [item.nodeid]


@pytest.fixture(scope="session", autouse=True)
def _unmarked_tests_start_no_graph():
    """Fails an unmarked test that starts a ROS node process or an rclpy context, also from a module- or
    session-scoped fixture it sets up: the guard is installed once, before any such fixture."""

    class GuardedPopen(subprocess.Popen):
        def __init__(self, args, *a, **kw):
            if _UNMARKED and starts_ros(args):
                pytest.fail(f"{_UNMARKED[0]} starts a ROS node process ({args!r}) but is not marked graph",
                            pytrace=False)
            super().__init__(args, *a, **kw)

    import rclpy  # what a graph test would use

    real_init = rclpy.init

    def guarded_init(*a, **kw):
        if _UNMARKED:
            pytest.fail(f"{_UNMARKED[0]} creates an rclpy context but is not marked graph", pytrace=False)
        return real_init(*a, **kw)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(subprocess, "Popen", GuardedPopen)
        mp.setattr(rclpy, "init", guarded_init)
        yield
