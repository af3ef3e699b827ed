"""A node process from start to exit: argv checks, rclpy, signals, the real-time settings, spin, finish.

``run_main`` starts one node (each node module's ``main``); ``run_nodes`` several in one process
(kiro_container), their loops on one wait set. SIGINT and SIGTERM end the loops (``running`` false);
each node then finishes (final timing, readers' acknowledgements) before rclpy shuts down. A teardown
that outlasts ``graph.exit_deadline_s`` dumps every thread's stack to the log and exits 1.
"""

from __future__ import annotations

import faulthandler
import os
import signal
import sys
import time

import rclpy
from rclpy.signals import SignalHandlerOptions

from kiro_hydraulic import graph, rt
from kiro_hydraulic.config import ConfigError
from kiro_hydraulic.nodes.adapter import NodeAdapter
from kiro_hydraulic.nodes.waitloop import LoopGroup


def _bad_params_file(argv: list[str]) -> str | None:
    """One line naming the first ``--params-file`` that is missing or not valid YAML (rcl would print a traceback)."""
    import yaml

    for flag, path in zip(argv, argv[1:], strict=False):
        if flag != "--params-file":
            continue
        try:
            with open(path) as f:
                yaml.safe_load(f)
        except OSError as err:
            return f"params file {path}: {err.strerror}"
        except yaml.YAMLError as err:
            mark = getattr(err, "problem_mark", None)
            where = f" (line {mark.line + 1})" if mark is not None else ""
            return f"params file {path} is not valid YAML{where}"
    return None




def bound_teardown(n_nodes: int) -> None:
    """From now on the process exits within ``graph.exit_deadline_s``: past it, every thread's stack goes to
    stderr (the node's log) and the process exits 1."""
    faulthandler.dump_traceback_later(graph.exit_deadline_s(n_nodes), exit=True)


def run_main(cls, argv: list[str] | None = None) -> int:
    """Entry point of one node process: exit 0 on a clean stop, 2 on a parameter error."""
    return run_nodes((cls,), argv, cls.name, cls.__doc__)


def run_nodes(classes, argv: list[str] | None, prog: str, doc: str | None) -> int:
    """Entry point of a process hosting the nodes ``classes`` (one, or several: kiro_container): their
    loops share one wait set (:class:`LoopGroup`), the process gets their real-time settings
    (kiro_hydraulic/rt.py); exit 0 on a clean stop, 2 on a parameter error."""
    argv = sys.argv if argv is None else argv
    bad = _bad_params_file(argv)
    if bad:
        print(f"{prog}: {bad}", file=sys.stderr, flush=True)
        return 2
    try:
        plain = rclpy.utilities.remove_ros_args(argv)[1:]
    except Exception as err:  # noqa: BLE001 - rcl's argument parser (RCLInvalidROSArgsError): one line
        print(f"{prog}: invalid ROS arguments: {str(err).splitlines()[0]}", file=sys.stderr, flush=True)
        return 2
    if any(a in ("-h", "--help") for a in plain):
        print(f"usage: {prog} [--ros-args --params-file FILE -p name:=value ...]\n\n{doc}\n"
              "Parameters: the schema of kiro_hydraulic/config.py (see config/kiro.yaml).")
        return 0
    rt.block_guard_signal()  # before rclpy starts the middleware's threads: they inherit the mask
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    nodes: list[NodeAdapter] = []

    def stop(signum, _frame):
        if not nodes:
            raise KeyboardInterrupt
        for node in nodes:
            node.running = False

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    try:
        group = LoopGroup()
        try:
            built = [cls(None, group) for cls in classes]
        except ConfigError as err:
            print(f"{prog}: {err}", file=sys.stderr, flush=True)
            return 2
        nodes.extend(built)
        granted = rt.apply(rt.wanted(nodes[0].cfg, [n.name for n in nodes]))
        for node in nodes:
            node.rt = granted
        rt.freeze_heap()
        try:
            rc = _profiled(spin_nodes, nodes)
        finally:
            rt.release()  # the loops are over: shutting down (teardown CPU work) at normal priority
            bound_teardown(len(nodes))
            for node in nodes:
                node.finish()
        return rc
    except KeyboardInterrupt:
        return 0
    finally:
        if rclpy.ok():
            rclpy.shutdown()


def _profiled(spin, nodes):
    """``spin(nodes)``, under cProfile when KIRO_PROFILE names a directory (bench/: where a node's period goes);
    the statistics go to ``<dir>/<first node>.pstats``."""
    out = os.environ.get("KIRO_PROFILE")
    if not out:
        return spin(nodes)
    import cProfile

    prof = cProfile.Profile(time.thread_time)  # the loop thread's CPU, not the wall time it waits
    try:
        return prof.runcall(spin, nodes)
    finally:
        prof.dump_stats(os.path.join(out, f"{nodes[0].name}.pstats"))


def spin_nodes(nodes: list[NodeAdapter]) -> int:
    """Run the nodes of one process: a node that drives the graph (the plant's stepping loop) runs its
    own loop and the shared wait set serves the others on each of its passes; otherwise one loop serves
    all. Ends when a node stops (the driver at the end of the run, or all on a signal)."""
    if len(nodes) == 1:
        return nodes[0].spin()
    driver = next((n for n in nodes if n.drives), None)
    for node in nodes:
        if node is not driver:
            node.wait_for_extra_readers()
    if driver is not None:
        return driver.spin()
    group = nodes[0].loop.group
    while all(n.running for n in nodes):
        group.spin_once(0.1)
    return 0

