"""Helpers for tests that start ROS node processes: an isolated DDS domain and process handling."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def ros_env(domain: int | None = None) -> dict[str, str]:
    """Environment for child processes: this checkout on PYTHONPATH, a DDS domain of its own.

    Other engineers' graphs on the same machine use the same topic names; a random domain id in
    [30, 200) keeps the test's traffic apart from theirs.
    """
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    env["ROS_DOMAIN_ID"] = str(domain if domain is not None else random.randrange(30, 200))
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    env["PYTHONUNBUFFERED"] = "1"
    return env


def start(args: list[str], env: dict[str, str], **kw) -> subprocess.Popen:
    """Start ``python args...`` with pipes for stdout/stderr."""
    return subprocess.Popen([sys.executable, *args], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, **kw)


def node_args(module: str, params: dict[str, str]) -> list[str]:
    """``-m module --ros-args -p k:=v ...``."""
    out = ["-m", module, "--ros-args"]
    for k, v in params.items():
        out += ["-p", f"{k}:={v}"]
    return out


def stop(proc: subprocess.Popen, sig=signal.SIGINT, timeout: float = 20.0) -> tuple[int, str, str]:
    """Send ``sig`` and collect (returncode, stdout, stderr); kill after ``timeout``."""
    if proc.poll() is None:
        proc.send_signal(sig)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
    return proc.returncode, out, err


def wait_for_line(path_or_proc, needle: str, timeout: float) -> bool:
    """Poll a file until it contains ``needle``."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        p = Path(path_or_proc)
        if p.exists() and needle in p.read_text(errors="replace"):
            return True
        time.sleep(0.05)
    return False
