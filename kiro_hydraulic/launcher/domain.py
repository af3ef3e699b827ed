"""The ROS domain of one graph run: a free or requested ROS_DOMAIN_ID held by a lock file, and the
environment its processes get (that domain, discovery on localhost, one BLAS thread)."""

from __future__ import annotations

import contextlib
import fcntl
import os
import random
import tempfile
from pathlib import Path

from kiro_hydraulic.config import ConfigError

DOMAIN_RANGE = range(1, 30)
"""1..29: other tools here pick ids in 30..229 at random without a lock (test/ros_procs.py, bench_recorder)."""
DOMAIN_MAX = 232
"""The largest ROS_DOMAIN_ID whose DDS ports are valid (ROS 2 docs: 0..232 on Linux)."""


def domain_lock_path(domain: int) -> Path:
    return Path(tempfile.gettempdir()) / f"kiro_ros_domain_{domain}.lock"


def requested_domain(option: int | None, environ=os.environ) -> tuple[int | None, str]:
    """The domain the user asked for and where it came from: ``--domain-id``, else ``ROS_DOMAIN_ID``;
    ``(None, "free")`` without either. Raises :class:`ConfigError` for an id outside 0..232."""
    if option is not None:
        value, source = option, "--domain-id"
    elif environ.get("ROS_DOMAIN_ID", "").strip():
        text = environ["ROS_DOMAIN_ID"].strip()
        if not text.isdigit():
            raise ConfigError(f"ROS_DOMAIN_ID '{text}' in the environment is not an integer 0..{DOMAIN_MAX}")
        value, source = int(text), "ROS_DOMAIN_ID"
    else:
        return None, "free"
    if not 0 <= value <= DOMAIN_MAX:
        raise ConfigError(f"{source} {value} is outside 0..{DOMAIN_MAX}")
    return value, source


@contextlib.contextmanager
def claim_domain(requested: int | None = None):
    """``requested``, or a ROS_DOMAIN_ID of DOMAIN_RANGE, that no other holder of this lock uses;
    released on exit. A ``requested`` id another holder has is refused (:class:`ConfigError`): two
    graphs on one domain would read each other's topics."""
    ids = [requested] if requested is not None else random.sample(DOMAIN_RANGE, len(DOMAIN_RANGE))
    for i in ids:
        f = open(domain_lock_path(i), "w")  # noqa: SIM115
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            if requested is not None:
                raise ConfigError(f"ROS_DOMAIN_ID {requested} is in use by another kiro run on this machine "
                                  f"(lock {domain_lock_path(requested)}): choose another with --domain-id") from None
            continue
        try:
            yield i
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)
            f.close()
        return
    raise ConfigError("no free ROS_DOMAIN_ID in 1..29 (every kiro domain lock is held)")


def graph_env(domain: int) -> dict[str, str]:
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", OPENBLAS_NUM_THREADS="1",
               OMP_NUM_THREADS="1", PYTHONUNBUFFERED="1")
    env.pop("ROS_LOCALHOST_ONLY", None)
    root = str(Path(__file__).resolve().parents[2])  # where this kiro_hydraulic was imported from
    env["PYTHONPATH"] = os.pathsep.join([root] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    return env

