"""``kiro run``: the node graph as separate processes, on a fresh ROS domain, with the recorder.

    kiro run --scenario step_wall --controller tank --mode lockstep --bag run.mcap [--summary-json s.json]
             [--json] [--param name=value ...] [--duration S]

1. the configuration is loaded and validated here first (a bad ``--param`` exits 2 before any
   process starts) and written as one params-file every node reads (``--ros-args --params-file``);
2. the ROS_DOMAIN_ID is ``--domain-id``, else the environment's ``ROS_DOMAIN_ID``, else a free one of
   1..29; a lock file per id keeps two ``kiro run`` on this machine off one domain (a chosen id another
   run holds is refused, exit 2); the DDS traffic stays on loopback (``--transport``: shm, Fast DDS's
   shared memory and UDP, or udp alone, which a restart after a SIGKILL needs: decision 0017). One
   line on stderr names the domain, the nodes, the layout and the bag, and the summary repeats them;
3. the recorder (``kiro_hydraulic.nodes.recorder_node``, when installed) and the four nodes start,
   each its own process group, each killed with the parent if ``kiro run`` dies (PR_SET_PDEATHSIG);
4. the run ends when the plant exits (after ``scenario.duration_s`` of sim time); the rest get
   SIGINT, then SIGTERM, then SIGKILL (also on Ctrl-C): a node process gets SIGTERM once it outlives its own
   teardown bound (launcher/processes.py ``graph_grace_s``: 22 s for one node), the recorder after 8 s;
5. the summary is that of ``kiro sim`` computed from the bag (sim/summary.py), plus each node's
   timing figures (the final timing status each node sends on /diagnostics when it stops).

What a person reads (cli/terminal.py): while the graph starts and runs, a progress line on stderr (the
nodes ready, then sim time, real-time factor and the faults so far: watchdog trips, input events, ERROR
statuses), rewritten in place on a terminal, else plain lines at most once a second (``--quiet``: none);
at the end a short table of the key figures on stdout. ``--json`` prints the whole summary on stdout
instead (what a script parses), ``--summary-json FILE`` writes it to a file.

The graph's start, stop and fault injections are :func:`kiro_hydraulic.launcher.run.run_graph`; this
module is the command line around it.

Fault injection (``--inject``, repeatable or comma-separated): ``kill:NODE@T`` SIGKILLs the node,
``start:NODE@T`` starts it again (a restart is ``kill:estimator@3,start:estimator@3.5``, with
``--transport udp`` so the replacement cannot leave a survivor deaf); NODE is
plant/estimator/controller/impedance with or without ``kiro_``; T [s] is wall time after the plant
said on /diagnostics that it steps (= sim time in realtime while the plant keeps up). Each injection is published as a
WARN ``kiro run: inject`` on /diagnostics (so the recorder's bag shows it) and listed in the summary.
A killed node is not an error of the run; SIGTERM or Ctrl-C on ``kiro run`` stops every node first.

Exit status (:func:`exit_verdict`): 0 for a run whose every process exited 0 or on its SIGINT (or was killed by
an injection that was its last); 1 for a failed run: ``kiro run: <what failed>`` (the graph did not start, a
node exited early, the plant failed), or ``kiro run: unclean exit codes {...}`` for a process that exited
with another code (1: a crash, or its own teardown bound) or needed SIGTERM / SIGKILL before it sent its
final report. A process that needed them only after (every node it hosts sent its final timing, the plant
ran all its periods and exited 0, the bag is complete) does not fail the run: its teardown was slow, not its
work, and it is a warning naming the process and the signal, and the summary's ``teardown``
(docs/decisions/0022); 2 for bad input, 130 / 143 for Ctrl-C / SIGTERM.

Message faults (docs/decisions/0004-fault-injection.md): ``drop:TOPIC@T[:FRACTION[:DUR]]``,
``delay:TOPIC@T:SECONDS[:DUR]`` (both realtime only: refused in lockstep, exit 2) and
``freeze:TOPIC@T[:DUR]`` go to the nodes as the parameter ``graph.inject``; the node publishing TOPIC
applies them from sim time T (nodes/faults.py) and reports start and end as ``<node>: inject`` on
/diagnostics; the summary lists them with their counts (from each node's final timing).
"""

from __future__ import annotations

import signal
import sys
import tempfile
from pathlib import Path

from kiro_hydraulic import graph
from kiro_hydraulic.cli.terminal import RunProgress, summary_table
from kiro_hydraulic.config import ConfigError, load_layers, parse_override
from kiro_hydraulic.launcher.domain import TRANSPORTS, claim_domain, requested_domain, transport_env
from kiro_hydraulic.launcher.processes import LAYOUTS, recorder_available
from kiro_hydraulic.launcher.run import graph_faults, graph_overrides, parse_injections, run_graph, run_report
from kiro_hydraulic.sim.bag_summary import summary_from_bag


class Terminated(Exception):
    """SIGTERM on ``kiro run``: unwind like Ctrl-C (every node stopped, the bag closed), exit 143."""


_SIGNALLED: list[int] = []  # the signals that stopped this kiro run


def _on_stop_signal(signum, _frame):
    # raised inside an rclpy callback (the observer's, called from C++), pybind11 turns the exception into a
    # RuntimeError ("Unable to convert call argument ..."): the record says it was the signal all the same
    _SIGNALLED.append(signum)
    raise Terminated if signum == signal.SIGTERM else KeyboardInterrupt


def _stopped_by(signum: int) -> int:
    """What kiro run says and returns when ``signum`` stopped it (the graph is down, the bag closed)."""
    print("kiro run: terminated" if signum == signal.SIGTERM else "kiro run: interrupted", file=sys.stderr)
    return 128 + signum


def start_line(domain: int, source: str, nodes: list[str], layout: str, transport: str, bag: Path | None) -> str:
    """The one line ``kiro run`` prints before the nodes start: what a user needs to look at the graph."""
    how = {"free": "a free one", "--domain-id": "--domain-id", "ROS_DOMAIN_ID": "from the environment"}[source]
    return (f"kiro run: ROS_DOMAIN_ID={domain} ({how}); nodes {' '.join(nodes)}; layout {layout}; "
            f"transport {transport}; bag {bag.resolve() if bag else 'none'} -- "
            f"e.g. ROS_DOMAIN_ID={domain} ros2 topic hz /joint_states")


def _reported(result: dict, name: str) -> bool:
    """Whether process ``name`` of ``result`` (run_graph's) sent its final report: every node it hosts its final
    timing; the recorder its closing summary; the Foxglove bridge its figures."""
    if name == graph.RECORDER.name:
        return result.get("recorder_final") is not None
    return all(result["timing"].get(n) is not None for n in result["processes"].get(name, [name]))


def exit_verdict(result: dict, inject: list[tuple[str, str, float]], bag_complete: bool | None) -> tuple[dict, dict]:
    """``(failed, slow)`` of a finished run_graph ``result``: the processes whose exit fails the run (name ->
    exit code), and those that took kiro run's SIGTERM or SIGKILL only after their work was done (name ->
    that signal's name). ``bag_complete``: the bag summary's ``complete`` (None without a bag).

    Slow, not failed, needs all of: the process outlived its SIGINT grace (``result["teardown"]``) and died of
    that escalation (-15 / -9); it sent its final report (:func:`_reported`); the plant's process exited 0
    with the plant's final timing; the bag, if any, is complete. A process that exited 1 (a crash, or its own
    teardown bound), on a signal kiro run did not send, or was killed before its final report fails the run;
    a process killed by an injection that was its last is expected dead."""
    host = {n: p for p, nodes in result["processes"].items() for n in nodes}
    last = {host[n]: k for k, n, _ in inject}  # a process whose last injection was a kill is expected dead
    codes = result["returncodes"]
    plant_done = codes.get(result["plant_process"]) == 0 and result["timing"].get("kiro_plant") is not None
    failed, slow = {}, {}
    for name, rc in codes.items():
        if rc in (0, -signal.SIGINT) or (last.get(name) == "kill" and rc == -signal.SIGKILL):
            continue
        took = (result.get("teardown") or {}).get(name, {}).get("signal")
        escalated = (took, rc) in (("SIGTERM", -signal.SIGTERM), ("SIGKILL", -signal.SIGKILL))
        if escalated and plant_done and bag_complete is not False and _reported(result, name):
            slow[name] = took
        else:
            failed[name] = rc
    return failed, slow


def _check_reachable(cfg) -> None:
    """The plant's initial configuration exists (IK of task.x_initial_mm), before any node starts."""
    from kiro_hydraulic.model.arm import KiroArm
    from kiro_hydraulic.model.plant import initial_configuration

    try:
        initial_configuration(cfg, KiroArm.from_config(cfg))
    except ValueError as err:
        raise ConfigError(str(err)) from None


def cmd_run(args) -> int:
    inject = parse_injections(args.inject)
    faults = graph_faults(args.inject, args.mode)
    overrides = dict(parse_override(p) for p in args.param or [])
    if faults:
        overrides["graph.inject"] = ",".join(x for x in (overrides.get("graph.inject") or "", faults) if x)
    if args.duration is not None:
        overrides["scenario.duration_s"] = args.duration
    bag = Path(args.bag) if args.bag else None
    overrides = graph_overrides(overrides, args.controller, args.mode, bag is not None and recorder_available())
    foxglove = None
    if args.foxglove is not None:
        if not 0 <= args.foxglove <= 65535:
            raise ConfigError(f"--foxglove {args.foxglove}: the port must be in [0, 65535]")
        foxglove = ["-p", f"port:={args.foxglove}"]
        overrides["graph.extra_subscribers"] = int(overrides.get("graph.extra_subscribers", 0)) + 1
    from kiro_hydraulic.cli.outputs import check_output_file

    cfg, warnings = load_layers(args.scenario, args.config, overrides)
    for w in warnings:
        print(f"kiro run: warning: {w}", file=sys.stderr)
    _check_reachable(cfg)
    check_output_file(args.summary_json, "--summary-json")
    requested, source = requested_domain(args.domain_id)
    transport_env(args.transport)  # a transport that would not take effect is refused before anything starts
    recorded = bag is not None and recorder_available()
    layout = args.layout
    nodes = (["kiro_foxglove"] if foxglove is not None else []) + [s.name for s in graph.graph_nodes(recorded)]
    if bag is not None:
        if bag.is_dir():
            raise ConfigError(f"--bag {bag}: is a directory, not a file")
        bag.parent.mkdir(parents=True, exist_ok=True)
        bag.unlink(missing_ok=True)
    with tempfile.TemporaryDirectory(prefix="kiro_run_") as tmp, claim_domain(requested) as domain:
        print(start_line(domain, source, nodes, layout, args.transport, bag), file=sys.stderr, flush=True)
        log_dir = Path(args.log_dir) if args.log_dir else Path(tmp)
        log_dir.mkdir(parents=True, exist_ok=True)
        _SIGNALLED.clear()
        previous = {sig: signal.signal(sig, _on_stop_signal) for sig in (signal.SIGTERM, signal.SIGINT)
                    if sig == signal.SIGTERM or signal.getsignal(sig) is signal.default_int_handler}
        progress = None if args.quiet else RunProgress(float(cfg["scenario.duration_s"]))
        try:
            if foxglove is not None:
                where = (f"ws://127.0.0.1:{args.foxglove}" if args.foxglove else
                         "a free port (its /diagnostics status 'kiro_foxglove: bridge' says which)")
                print(f"kiro run: live view on {where} (Foxglove: open connection; layout "
                      "share/kiro_hydraulic/config/foxglove/kiro_layout.json)", file=sys.stderr, flush=True)
            if progress is not None:
                progress.starting(len(LAYOUTS[layout]) + recorded + (foxglove is not None))
            try:
                result = run_graph(cfg, str(bag) if bag else None, log_dir, domain=domain, inject=inject,
                                   foxglove=foxglove, layout=layout, transport=args.transport, progress=progress)
            finally:
                if progress is not None:
                    progress.close()  # the line in place ends before kiro run's last words
        except RuntimeError as err:
            if _SIGNALLED:
                return _stopped_by(_SIGNALLED[0])
            print(f"kiro run: {err}", file=sys.stderr)
            return 1
        except Terminated:
            return _stopped_by(signal.SIGTERM)
        except KeyboardInterrupt:
            return _stopped_by(signal.SIGINT)
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
    summary: dict = {}
    if bag is not None and bag.is_file():
        try:
            summary = summary_from_bag(bag, cfg)
        except ValueError as err:  # no kiro_run metadata
            summary = {"summary_error": str(err)}
        summary["bag"] = str(bag)
    elif bag is not None:
        summary["bag"] = None
        summary["summary_error"] = "no bag written (recorder node not installed)"
    plant = result["timing"].get("kiro_plant") or {}
    summary.update({"domain_id": domain, "nodes": nodes, "layout": layout, "transport": args.transport})
    summary.update({"mode": args.mode, "sim_time_s": plant.get("sim_time_s"), "wall_time_s": plant.get("wall_time_s"),
                    "realtime_factor": plant.get("realtime_factor"), "timing": result["timing"],
                    "wall_time_total_s": result["wall_time_total_s"]})
    summary.update(run_report(result))
    summary["teardown"] = result.get("teardown", {})
    message_faults = [a for t in result["timing"].values() if t for a in t.pop("injections", [])]
    if inject or message_faults:
        summary["injections"] = result["injections"] + message_faults
    from kiro_hydraulic import jsonsafe
    from kiro_hydraulic.cli.outputs import write_text_atomic

    text = jsonsafe.dumps(summary, indent=2)
    if args.summary_json:
        write_text_atomic(args.summary_json, text + "\n")
    print(text if args.json else summary_table(summary, "run", Path(args.scenario).stem, args.controller), flush=True)
    bad, slow = exit_verdict(result, inject, summary.get("complete") is True if recorded else None)
    for name, sig in slow.items():
        took = result["teardown"][name]
        after = f"{took['exit_s']:.1f} s" if took.get("exit_s") is not None else "long"
        print(f"kiro run: warning: {name} exited on kiro run's {sig} ({after} after its SIGINT), after its final "
              "report: its teardown is slow, the run is complete", file=sys.stderr)
    if bad:
        print(f"kiro run: unclean exit codes {bad}", file=sys.stderr)
        return 1
    return 0


def add_parser(sub) -> None:
    from kiro_hydraulic.config import SCENARIOS, VARIANTS

    p = sub.add_parser("run", help="run the ROS 2 node graph (separate processes) and print its summary table")
    p.add_argument("--scenario", default="step_wall", metavar="NAME|FILE",
                   help=f"built-in scenario ({', '.join(SCENARIOS)}) or a scenario YAML file of your own")
    p.add_argument("--controller", choices=VARIANTS, default="tank")
    p.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
    p.add_argument("--bag", help="record the run to this MCAP bag (needs the recorder node)")
    p.add_argument("--summary-json", help="also write the summary to this file")
    p.add_argument("--json", action="store_true", help="print the whole JSON summary on stdout instead of the table")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr (the start line and warnings stay)")
    p.add_argument("--param", action="append", metavar="NAME=VALUE", help="override a parameter (repeatable)")
    p.add_argument("--duration", type=float, help="run length [s] (default: the scenario's)")
    p.add_argument("--config", metavar="FILE", help="params file layered over the scenario (layers: config/kiro.yaml "
                   "< scenario < --config < --param; a value --config changes is a warning)")
    p.add_argument("--inject", action="append", metavar="SPEC",
                   help="fault injection (repeatable or comma-separated): kill:NODE@T, start:NODE@T (T: wall s after "
                   "the plant starts); drop:TOPIC@T[:FRACTION[:DUR]], delay:TOPIC@T:SECONDS[:DUR] (realtime only), "
                   "freeze:TOPIC@T[:DUR] (T, DUR: sim time s)")
    p.add_argument("--log-dir", help="keep each node's log here (default: a temporary directory)")
    p.add_argument("--domain-id", type=int, metavar="N", help="ROS_DOMAIN_ID of the graph, 0..232 (default: the "
                   "environment's ROS_DOMAIN_ID, else a free one of 1..29); refused if another kiro run holds it")
    p.add_argument("--layout", choices=tuple(LAYOUTS), default=graph.LAYOUT,
                   help="processes carrying the nodes: per-node (one each), split (plant | estimator + controller + "
                   "impedance), single (all in one); the recorder always runs apart")
    p.add_argument("--transport", choices=TRANSPORTS, default="shm",
                   help="DDS transport on loopback: shm (Fast DDS shared memory + UDP, the faster) or udp (UDPv4 only: "
                   "a SIGKILLed node's replacement cannot leave a live node deaf; docs/decisions/0017)")
    p.add_argument("--foxglove", type=int, nargs="?", const=8765, metavar="PORT",
                   help="serve the graph's topics live over the Foxglove WebSocket protocol (kiro_foxglove) on PORT "
                   "(default 8765)")
    p.set_defaults(func=cmd_run)
