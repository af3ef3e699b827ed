"""The ROS domain of one graph run: a free or requested ROS_DOMAIN_ID held by a lock file, and the
environment its processes get (that domain, a transport on loopback, one BLAS thread)."""

from __future__ import annotations

import contextlib
import fcntl
import os
import random
import tempfile
from pathlib import Path

from kiro_hydraulic.config import ConfigError, package_config_dir

DOMAIN_RANGE = range(1, 30)
"""1..29: the ids ``kiro run`` (and run_graph without a domain) picks a free one from. The tests claim theirs
from :data:`TEST_DOMAIN_RANGE` with the same locks (test/ros_procs.py); bench_recorder and bench_replay use
200..229 without a lock."""
TEST_DOMAIN_RANGE = range(30, 102)
"""30..101: the ids the tests claim (test/ros_procs.py ``ros_env``), apart from kiro run's free ones. At most 101:
the DDS ports of a higher id fall in Linux's ephemeral port range (32768-60999), where any socket may hold
them (ROS 2 docs, "About Domain ID")."""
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
def claim_domain(requested: int | None = None, pool: range = DOMAIN_RANGE):
    """``requested``, or a ROS_DOMAIN_ID of ``pool`` (:data:`DOMAIN_RANGE`), that no other holder of this lock
    uses; released on exit. A ``requested`` id another holder has is refused (:class:`ConfigError`): two
    graphs on one domain would read each other's topics.

    The lock is this process's: a child started with the claimed id in ``ROS_DOMAIN_ID`` that claims it
    again (``kiro run``) is refused. To have a child take an id itself, pick one free at that instant
    (claim it and let go), and try another if the child is refused (test/test_run_domain.py)."""
    ids = [requested] if requested is not None else random.sample(pool, len(pool))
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
    raise ConfigError(f"no free ROS_DOMAIN_ID in {pool[0]}..{pool[-1]} (every kiro domain lock is held)")


TRANSPORTS = ("shm", "udp")
"""The graph's DDS transports (docs/decisions/0017): ``shm``, rmw_fastrtps's LOCALHOST range (UDP on
127.0.0.1 plus shared memory), the default and the faster; ``udp``, UDPv4 on 127.0.0.1 only, for a
deployment that restarts SIGKILLed (crashed) nodes: Fast DDS's shared-memory ports can leave a live
node deaf after a peer is SIGKILLed."""
FASTDDS_PROFILES = {"shm": "fastdds_shm.xml", "udp": "fastdds_udp_loopback.xml"}
"""Each transport's Fast DDS profile in the package's config/. Both give every data writer a 50 ms
heartbeat (Fast DDS's default is 3 s: decision 0018); ``udp``'s also replaces the transports."""
FASTDDS_RMW = "rmw_fastrtps_cpp"


def transport_env(transport: str = "shm", environ=os.environ) -> dict[str, str]:
    """The discovery and transport variables of :data:`TRANSPORTS` ``transport``; both keep the graph's
    DDS traffic on this machine.

    ``shm`` is the LOCALHOST range (rmw_fastrtps builds the transports) and, unless the user has a
    Fast DDS profile file of their own (theirs is kept), the package's writer profile. ``udp`` is the
    package's profile with ``ROS_AUTOMATIC_DISCOVERY_RANGE`` SUBNET: the LOCALHOST range would make
    rmw_fastrtps add its own transports, shared memory among them; the profile's interface whitelist is
    what keeps discovery on 127.0.0.1. It needs Fast DDS and no profile file of the user's
    (:class:`ConfigError` otherwise: it would not take effect).
    """
    if transport not in TRANSPORTS:
        raise ConfigError(f"transport '{transport}': allowed one of {', '.join(TRANSPORTS)}")
    rmw = environ.get("RMW_IMPLEMENTATION", FASTDDS_RMW)
    profile = str(package_config_dir() / FASTDDS_PROFILES[transport])
    if transport == "shm":
        env = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
        if rmw == FASTDDS_RMW and not environ.get("FASTRTPS_DEFAULT_PROFILES_FILE"):
            env["FASTRTPS_DEFAULT_PROFILES_FILE"] = profile
        return env
    if rmw != FASTDDS_RMW:
        raise ConfigError(f"transport 'udp' is a Fast DDS profile: RMW_IMPLEMENTATION is {rmw}, not {FASTDDS_RMW}")
    if environ.get("FASTRTPS_DEFAULT_PROFILES_FILE"):
        raise ConfigError(f"transport 'udp' sets FASTRTPS_DEFAULT_PROFILES_FILE, which is already "
                          f"{environ['FASTRTPS_DEFAULT_PROFILES_FILE']}: unset it, or put the transport in your "
                          "profile")
    return {"FASTRTPS_DEFAULT_PROFILES_FILE": profile, "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}


def fastdds_shm_files(pid: int) -> list[str]:
    """The Fast DDS shared-memory files (``/dev/shm/fastrtps_*``: segments and ports) that process
    ``pid`` maps, sorted; empty on the ``udp`` transport, or when the process is gone. Other /dev/shm
    files (LTTng's, for one) are not counted."""
    try:
        with open(f"/proc/{pid}/maps") as f:
            return sorted({w for line in f for w in line.split() if w.startswith("/dev/shm/fastrtps_")})
    except OSError:
        return []


def graph_env(domain: int, transport: str = "shm") -> dict[str, str]:
    """The environment of a graph's processes: ``domain``, the :func:`transport_env` of ``transport``, one
    BLAS thread, this kiro_hydraulic first on PYTHONPATH."""
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain), OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", PYTHONUNBUFFERED="1",
               **transport_env(transport, os.environ))
    env.pop("ROS_LOCALHOST_ONLY", None)
    root = str(Path(__file__).resolve().parents[2])  # where this kiro_hydraulic was imported from
    env["PYTHONPATH"] = os.pathsep.join([root] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    return env

