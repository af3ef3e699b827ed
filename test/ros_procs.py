"""Helpers for tests that start ROS node processes: an isolated DDS domain and process handling."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


_CLAIMS: dict[str | None, contextlib.ExitStack] = {}
"""The domains this process holds (:func:`claim_test_domain`), by the test module that claimed them."""


def claim_test_domain() -> int:
    """A ROS_DOMAIN_ID of ``TEST_DOMAIN_RANGE`` (30..101) that no other holder of kiro's domain locks has (another
    test run, a kiro run given it), held by this process until a test of another module claims one, or the
    process ends.

    Held, not only picked: two test runs on one machine used to pick ids at random without a lock, and a test
    run beside another (or beside a kiro run given an id there) could share a domain, each graph reading the
    other's topics. Held per module, not per test: a module-scoped fixture's domain lives as long as the
    module's tests; once a test of the next module runs, the previous module's tests and fixtures are over.
    """
    from kiro_hydraulic.launcher.domain import TEST_DOMAIN_RANGE, claim_domain

    current = os.environ.get("PYTEST_CURRENT_TEST")  # "test/test_x.py::test_y (call)"
    module = current.split("::", 1)[0] if current else None
    for key in [k for k in _CLAIMS if k is not None and k != module]:
        _CLAIMS.pop(key).close()
    stack = _CLAIMS.setdefault(module, contextlib.ExitStack())
    return stack.enter_context(claim_domain(pool=TEST_DOMAIN_RANGE))


def ros_env(domain: int | None = None) -> dict[str, str]:
    """Environment for child processes: this checkout on PYTHONPATH, a DDS domain of its own.

    Other engineers' graphs on the same machine use the same topic names; ``domain``, else one of
    :func:`claim_test_domain` (claimed under kiro's domain locks, apart from kiro run's free ids 1..29),
    keeps the test's traffic apart from theirs. Do not give that domain to a ``kiro run`` that takes
    ``ROS_DOMAIN_ID`` as its own: it claims it too, and is refused (test_run_domain.py picks one another way).
    The processes keep Fast DDS's default writer timing (a foreign publisher's, not the graph's 50 ms
    heartbeat: decision 0018).
    """
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    env["ROS_DOMAIN_ID"] = str(domain if domain is not None else claim_test_domain())
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    env["PYTHONUNBUFFERED"] = "1"
    return env


def start(args: list[str], env: dict[str, str], **kw) -> subprocess.Popen:
    """Start ``python args...`` with stdout/stderr going to temporary files.

    Files, not pipes: a node that logs more than a pipe buffer (64 KiB) while nobody reads the pipe
    blocks on its next write and silently stops processing, which looks like lost messages.
    """
    out = tempfile.TemporaryFile(mode="w+")
    err = tempfile.TemporaryFile(mode="w+")
    proc = subprocess.Popen([sys.executable, *args], env=env, stdout=out, stderr=err, text=True, **kw)
    proc.output_files = (out, err)
    return proc


def output(proc: subprocess.Popen) -> tuple[str, str]:
    """Everything ``proc`` has written so far to (stdout, stderr)."""
    texts = []
    for f in proc.output_files:
        f.flush()
        f.seek(0)
        texts.append(f.read())
    return texts[0], texts[1]


def node_args(module: str, params: dict[str, str]) -> list[str]:
    """``-m module --ros-args -p k:=v ...``."""
    out = ["-m", module, "--ros-args"]
    for k, v in params.items():
        out += ["-p", f"{k}:={v}"]
    return out


def finish(proc: subprocess.Popen, timeout: float) -> tuple[str, str]:
    """Wait for ``proc`` to exit by itself; its (stdout, stderr)."""
    proc.wait(timeout=timeout)
    return output(proc)


def stop(proc: subprocess.Popen, sig=signal.SIGINT, timeout: float = 20.0) -> tuple[int, str, str]:
    """Send ``sig`` and collect (returncode, stdout, stderr); kill after ``timeout``."""
    if proc.poll() is None:
        proc.send_signal(sig)
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    out, err = output(proc)
    return proc.returncode, out, err


def wait_for_line(path_or_proc, needle: str, timeout: float) -> bool:
    """Poll a file, or a process started by :func:`start` (its stdout and stderr), until it contains ``needle``."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if isinstance(path_or_proc, subprocess.Popen):
            if any(needle in text for text in output(path_or_proc)):
                return True
            if path_or_proc.poll() is not None:
                return False
        else:
            p = Path(path_or_proc)
            if p.exists() and needle in p.read_text(errors="replace"):
                return True
        time.sleep(0.05)
    return False


def wait_until(condition, timeout: float, period: float = 0.05) -> bool:
    """Poll ``condition()`` until it is true (True) or ``timeout`` [s] has passed (False)."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() >= deadline:
            return False
        time.sleep(period)
    return True


def acknowledged(publishers, timeout: float = 30.0) -> bool:
    """Wait until every reader each of ``publishers`` has matched acknowledged what it has published.

    Call it after the first message: a reader acknowledges only once it has matched the writer too
    (``get_subscription_count`` sees the writer's side of the match first, and a message sent before the
    reader's side would be repaired only at a later heartbeat), the two-sided match the nodes' join
    handshake also waits for. A best-effort writer has nothing to acknowledge and returns at once.
    """
    from rclpy.duration import Duration

    deadline = time.monotonic() + timeout
    return all([p.wait_for_all_acked(Duration(seconds=max(0.0, deadline - time.monotonic()))) for p in publishers])


RESEND_AFTER_S = 2.0
"""[s] How long :func:`call_service` waits for an answer before it sends the request again."""


def call_service(node, executor, srv_type, name: str, request, timeout: float = 30.0):
    """The response of the service ``name`` to ``request``, sent again every :data:`RESEND_AFTER_S`
    until an answer comes, at most ``timeout`` [s] (AssertionError then); ``executor`` spins ``node``.

    rmw_fastrtps drops a response when the server has not yet matched the client's response reader
    within the response writer's max_blocking_time (100 ms) of taking the request ("client will not
    receive response"). ``wait_for_service`` sees only the client's side of the match, and on a loaded
    machine the server's side can come later than that, so the first request may never be answered.
    A request sent after both sides matched is. Only idempotent requests belong here (get, list,
    describe, or set to one value): the server may take a request whose answer was lost.
    """
    client = node.create_client(srv_type, name)
    try:
        deadline = time.monotonic() + timeout
        assert client.wait_for_service(timeout_sec=timeout), f"no service {name} in {timeout} s"
        futures = []
        while True:
            futures.append(client.call_async(request))
            resend = min(deadline, time.monotonic() + RESEND_AFTER_S)
            while True:
                done = [f for f in futures if f.done()]
                if done:
                    return done[0].result()
                if time.monotonic() >= resend:
                    break
                executor.spin_once(timeout_sec=0.05)
            assert time.monotonic() < deadline, f"no answer from {name} to {len(futures)} requests in {timeout} s"
    finally:
        node.destroy_client(client)
