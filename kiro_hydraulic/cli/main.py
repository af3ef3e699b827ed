"""The ``kiro`` command.

    kiro sim --scenario step_wall --controller tank --out run.mcap --summary-json run.json   # [--json]
    kiro summary run.mcap
    kiro demo

Exit status: 0 on success, 2 for bad input (unknown scenario, invalid parameter, unreadable bag)
with one line on stderr naming the problem, 1 for an unexpected failure.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from kiro_hydraulic import jsonsafe
from kiro_hydraulic.cli.outputs import check_output_file, write_text_atomic
from kiro_hydraulic.cli.terminal import SimProgress, summary_table
from kiro_hydraulic.config import SCENARIOS, VARIANTS, ConfigError, load_layers, parse_override, parse_param_at


def _gain_overrides(args) -> dict:
    ov = dict(parse_override(p) for p in args.param or [])
    if args.kpf is not None:
        ov["impedance.K_pf"] = [args.kpf] * 3
    if args.kif is not None:
        ov["impedance.K_if"] = [args.kif] * 3
    if args.duration is not None:
        ov["scenario.duration_s"] = args.duration
    return ov


PROCESS_FAULTS = ("kill", "start")
"""Fault kinds that act on a process (``kiro run --inject kill:NODE@T``): the engine has none."""


def simulate(scenario: str, controller: str, overrides: dict | None = None, out: str | None = None,
             config: str | None = None, progress: bool = False, record_window=None, param_at=()) -> dict:
    """Run the in-process engine; write the bag if ``out``; return the summary with timing.

    ``param_at``: live changes ``[(t_s, name, value), ...]`` (``--param-at``), checked against the schema first."""
    from kiro_hydraulic.sim.engine import Engine
    from kiro_hydraulic.sim.recording import BackgroundBagSink, end_record, run_metadata
    from kiro_hydraulic.sim.summary import signals_from_trace, summarize

    cfg, warnings = load_layers(scenario, config, overrides)
    for w in warnings:
        print(f"kiro sim: warning: {w}", file=sys.stderr)
    changes, later = [], cfg
    for t_s, name, value in sorted(param_at, key=lambda c: c[0]):
        later = later.with_overrides({name: value})  # a bad value stops here, before the run
        changes.append((t_s, {name: value}))
    try:
        engine = Engine(cfg, controller)
    except ValueError as err:  # e.g. task.x_initial_mm out of reach (the IK finds no initial configuration)
        raise ConfigError(str(err)) from None
    window = tuple(record_window) if record_window else None  # (t0, t1) [s]: write only that span
    sink = BackgroundBagSink(out, run_metadata(cfg, controller), window=window) if out else None

    end = end_record(False, "the engine stopped with an error", "engine")
    report = SimProgress(f"{scenario}/{controller}") if progress else None
    try:
        tr, timing = engine.run(sink=sink, progress=report, param_at=changes)
        end = end_record(True, "run finished", "engine", steps_done=engine.steps_done, steps_expected=engine.n_steps)
    except KeyboardInterrupt:
        end = end_record(False, f"interrupted after {engine.steps_done} of {engine.n_steps} periods", "engine")
        raise
    finally:
        if report is not None:
            report.close()
        if sink is not None:
            sink.close(getattr(engine, "trace", None), getattr(engine, "steps_done", 0), end)
    summary = summarize(signals_from_trace(tr), run_metadata(cfg, controller))
    faults = {k: timing.pop(k) for k in ("injections", "input_events", "statuses") if k in timing}
    summary.update({k: round(v, 4) for k, v in timing.items()})
    if faults:  # graph.inject: what was falsified and what the nodes' checks made of it
        summary.update({"injections": faults["injections"], "input_events": faults["input_events"],
                        "sensor_faults": faults["statuses"]})
    if out:
        summary["bag"] = str(out)
    return summary


def engine_faults(specs: list[str]) -> list[str]:
    """``--inject`` of kiro sim (repeatable, comma-separated) -> the fault items; a process fault is refused."""
    items = [x.strip() for spec in specs for x in spec.split(",") if x.strip()]
    for item in items:
        if item.partition(":")[0] in PROCESS_FAULTS:
            raise ConfigError(f"--inject {item}: kill and start act on the node processes, which the in-process engine "
                              "does not have: use kiro run --inject")
    return items


def cmd_sim(args) -> int:
    t0 = time.perf_counter()
    check_output_file(args.out, "--out")
    check_output_file(args.summary_json, "--summary-json")
    if args.out and args.summary_json and Path(args.out).resolve() == Path(args.summary_json).resolve():
        raise ConfigError("--out and --summary-json name the same file")
    if args.record_window and not (args.record_window[0] <= args.record_window[1]):
        raise ConfigError(f"--record-window {args.record_window[0]:g} {args.record_window[1]:g}: T0 must be <= T1")
    overrides = _gain_overrides(args)
    if args.inject:
        overrides["graph.inject"] = ",".join(engine_faults(args.inject))
    summary = simulate(args.scenario, args.controller, overrides, args.out, args.config,
                       progress=not args.quiet, record_window=args.record_window,
                       param_at=[parse_param_at(x) for x in args.param_at or []])
    summary["wall_time_total_s"] = round(time.perf_counter() - t0, 3)
    _emit(summary, args.summary_json, table=None if args.json else "sim")
    return 0


def cmd_summary(args) -> int:
    from kiro_hydraulic.sim.bag_summary import summarize_bag

    path = Path(args.bag)
    if not path.is_file():
        raise ConfigError(f"bag not found: {path}" if not path.exists() else f"{path}: not a file")
    check_output_file(args.summary_json, "--summary-json")
    try:
        summary, warnings = summarize_bag(path)
    except ValueError as err:
        raise ConfigError(str(err)) from None
    except Exception as err:  # mcap raises several types for a non-MCAP or truncated file
        raise ConfigError(f"{path}: not a readable MCAP bag ({type(err).__name__}: {err})") from None
    for w in warnings:
        print(f"kiro summary: warning: {w}", file=sys.stderr)
    if not summary.get("complete", True):
        print(f"kiro summary: warning: {path}: incomplete run: {summary.get('incomplete_reason')}", file=sys.stderr)
    _emit(summary, args.summary_json)
    return 0


def cmd_demo(args) -> int:
    """Case 1: the node graph (lockstep, separate processes, recorded) and the in-process engine for
    both controllers; bags, summaries and the paper's figures in ``runs/``."""
    import subprocess

    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    graph_bag = out / "graph_step_wall_tank.mcap"
    cmd = [sys.executable, "-m", "kiro_hydraulic.cli.main", "run", "--scenario", "step_wall", "--controller", "tank",
           "--mode", "lockstep", "--bag", str(graph_bag), "--summary-json", str(out / "graph_step_wall_tank.json"),
           "--json"]
    print("kiro run --scenario step_wall --controller tank --mode lockstep --bag", graph_bag,
          "(4 node processes + recorder)", file=sys.stderr, flush=True)
    done = subprocess.run(cmd, stdout=subprocess.PIPE, text=True)  # its progress and errors: on our stderr
    if done.returncode != 0:
        print(f"kiro demo: the node graph run failed (exit {done.returncode}; kiro run's words above)", file=sys.stderr)
        return 1
    graph = json.loads(done.stdout)
    graph["controller"] = "tank (node graph)"
    for controller in VARIANTS:
        bag = out / f"step_wall_{controller}.mcap"
        print(f"kiro sim --scenario step_wall --controller {controller} --out {bag}", file=sys.stderr)
        s = simulate("step_wall", controller, out=str(bag), progress=True)
        write_text_atomic(out / f"step_wall_{controller}.json", jsonsafe.dumps(s, indent=2) + "\n")
        rows.append(s)
    rows.append(graph)
    main(["report", str(out / "step_wall_tank.mcap"), str(out / "step_wall_conventional.mcap"),
          "--out", str(out / "report")])
    print("\nCase 1 (step wall, contact lost at 7.62 s) -- paper sec. 4.2: detection ~7.63 s, conventional "
          "re-contact ~8.2 s")
    print(f"{'controller':20s} {'detect [s]':>10s} {'re-contact [s]':>14s} {'shift [mm]':>10s} "
          f"{'F rms [N]':>9s} {'max F [N]':>9s} {'RTF':>6s}")
    for s in rows:
        print(f"{s['controller']:20s} {_f(s['detection_time_s']):>10s} {_f(s['recontact_time_s']):>14s} "
              f"{_f(s['max_shift_after_detection_mm'], 1):>10s} {_f(s['force_rmse_contact_N'], 2):>9s} "
              f"{_f(s['max_force_N'], 0):>9s} {s['realtime_factor']:6.2f}")
    same = all(graph[k] == rows[0][k] for k in ("detection_time_s", "max_shift_after_detection_mm",
                                                 "force_rmse_contact_N", "max_force_N"))
    print(f"\nnode graph reproduces the in-process engine: {'yes' if same else 'NO'}")
    print(f"bags, JSON summaries and figures in {out}/ (open the .mcap files in Foxglove; `kiro summary BAG`)")
    return 0 if same else 1


def _f(v, nd=3) -> str:
    return "-" if v is None else f"{v:.{nd}f}"


def _emit(summary: dict, path: str | None, table: str | None = None) -> None:
    """The JSON summary to ``path`` (``--summary-json``) and on stdout; ``table`` ("sim", "run"): on stdout the short
    table of that command instead (cli/terminal.py)."""
    text = jsonsafe.dumps(summary, indent=2)
    if path:
        write_text_atomic(path, text + "\n")
    print(summary_table(summary, table) if table else text)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="kiro", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("sim", help="run the in-process engine (no DDS) and print its summary table (--json: the "
                       "JSON summary)")
    p.add_argument("--scenario", default="step_wall", metavar="NAME|FILE",
                   help=f"built-in scenario ({', '.join(SCENARIOS)}) or a scenario YAML file of your own")
    p.add_argument("--controller", choices=VARIANTS, default="tank")
    p.add_argument("--kpf", type=float, help="force proportional gain K_pf (all axes)")
    p.add_argument("--kif", type=float, help="force integral gain K_if (all axes)")
    p.add_argument("--duration", type=float, help="run length [s] (default: the scenario's 12 s)")
    p.add_argument("--out", help="write the run to this MCAP bag")
    p.add_argument("--record-window", nargs=2, type=float, metavar=("T0", "T1"),
                   help="write only sim time T0 <= t <= T1 [s] to the bag (golden bags)")
    p.add_argument("--summary-json", help="also write the summary to this file")
    p.add_argument("--json", action="store_true", help="print the whole JSON summary on stdout instead of the table")
    p.add_argument("--param", action="append", metavar="NAME=VALUE", help="override a parameter (repeatable)")
    p.add_argument("--config", metavar="FILE", help="params file layered over the scenario (layers: config/kiro.yaml "
                   "< scenario < --config < --param; a value --config changes is a warning)")
    p.add_argument("--param-at", action="append", metavar="T:NAME=VALUE",
                   help="change a live parameter at sim time T [s], as `ros2 param set` on kiro_impedance does at "
                   "the period it announces (repeatable)")
    p.add_argument("--inject", action="append", metavar="SPEC",
                   help="falsify the plant's measurements as kiro run --inject does (repeatable or comma-separated): "
                   "freeze:TOPIC@T[:DUR], offset:TOPIC@T:VALUE[:DUR] on joint_states, wrench or chamber_pressures; "
                   "the nodes' input checks and safe holds then act as in the lockstep graph")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(func=cmd_sim)

    p = sub.add_parser("summary", help="compute the run summary from a bag")
    p.add_argument("bag")
    p.add_argument("--summary-json", help="also write the summary to this file")
    p.set_defaults(func=cmd_summary)

    p = sub.add_parser("demo", help="case 1: node graph + in-process engine, both controllers; bags in runs/")
    p.add_argument("--out-dir", default="runs")
    p.set_defaults(func=cmd_demo)

    from kiro_hydraulic.cli import run as run_cmd  # kiro run: the node graph

    run_cmd.add_parser(sub)

    from kiro_hydraulic.cli import bagtools  # bag check / bag recover / replay

    bagtools.add_parsers(sub)

    from kiro_hydraulic.cli import report, sweep  # kiro report / kiro sweep

    report.add_parser(sub)
    sweep.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ConfigError as err:
        print(f"kiro {args.command}: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"kiro {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `kiro summary BAG | head`: the reader left; nothing more to say
        sys.stderr.close()
        return 1
    except OSError as err:  # a path given on the command line that the OS refuses (name too long, no access...)
        name = str(err.filename or "")
        name = name if len(name) <= 80 else name[:77] + "..."
        print(f"kiro {args.command}: {name + ': ' if name else ''}{err.strerror or err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
