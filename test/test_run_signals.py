"""`kiro run`'s exit code names the signal that stopped it (Ctrl-C 130, SIGTERM 143), also when the signal
lands inside an rclpy callback: called from C++, pybind11 turns the KeyboardInterrupt or Terminated raised
there into a RuntimeError ("Unable to convert call argument ..."), which must not read as a failed run
(exit 1). The graph itself is replaced by a stand-in here; test_nodes_shutdown.py signals a real one."""

from __future__ import annotations

import signal

import pytest

from kiro_hydraulic.cli import main as cli
from kiro_hydraulic.cli import run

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
