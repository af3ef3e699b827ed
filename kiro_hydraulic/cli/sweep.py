"""``kiro sweep``: the paper's K_pf × K_if study (sec. 4.2, Figs 11-15) over any parameter grid.

    kiro sweep --scenario rippled_wall --kpf 1,1.75,2 --kif 1,2,3 --jobs 2 --out sweeps/case2
    kiro sweep --scenario friction --param tank.T_u_j=24,32 --backend dask --address tcp://host:8786 --out d

One bag + summary JSON per point in DIR, ``sweep.csv`` / ``sweep.md`` and the overlay figures.
Re-running with the same arguments skips the points already done. Exit status 2 for bad input.
"""

from __future__ import annotations

import sys

from kiro_hydraulic.config import ConfigError, parse_override


def split_values(text: str) -> list[str]:
    """``1,2,[3,4]`` → ``["1", "2", "[3,4]"]`` (commas inside brackets belong to the value)."""
    out, depth, cur = [], 0, ""
    for c in text:
        if c in "[{":
            depth += 1
        elif c in "]}":
            depth -= 1
        if c == "," and depth == 0:
            out.append(cur)
            cur = ""
        else:
            cur += c
    out.append(cur)
    return [v.strip() for v in out if v.strip()]


def _floats(text: str, name: str) -> list[float]:
    try:
        return [float(v) for v in split_values(text)]
    except ValueError:
        raise ConfigError(f"--{name} '{text}': expected comma-separated numbers") from None


def parse_params(items: list[str] | None) -> dict[str, list]:
    """``name=v1,v2`` (values in YAML syntax) → ``{name: [v1, v2]}``."""
    params: dict[str, list] = {}
    for item in items or []:
        name, sep, raw = item.partition("=")
        if not sep or not name.strip():
            raise ConfigError(f"--param '{item}' is not of the form name=v1,v2,...")
        params[name.strip()] = [parse_override(f"{name}={v}")[1] for v in split_values(raw)]
        if not params[name.strip()]:
            raise ConfigError(f"--param '{item}': no values")
    return params


def cmd_sweep(args) -> int:
    from kiro_hydraulic.cli.outputs import check_output_dir
    from kiro_hydraulic.config import load_config
    from kiro_hydraulic.report.build import sweep_figures, sweep_table
    from kiro_hydraulic.sim.sweep import grid_points, point_overrides, run_sweep

    check_output_dir(args.out, "--out")
    if args.jobs < 1:
        raise ConfigError(f"--jobs must be >= 1, not {args.jobs}")
    params = parse_params(args.param)
    fixed = {k: v[0] for k, v in params.items() if len(v) == 1}
    swept = {k: v for k, v in params.items() if len(v) > 1}
    if args.duration is not None:
        fixed["scenario.duration_s"] = args.duration
    points = grid_points(args.scenario, _floats(args.kpf, "kpf"), _floats(args.kif, "kif"), args.controller,
                         fixed, swept, mode=args.mode)
    for spec in points:  # validate every point before starting anything (names, ranges)
        load_config(spec["scenario"], overrides=point_overrides(spec))
    print(f"kiro sweep: {len(points)} points ({args.scenario}/{args.controller}), backend {args.backend}"
          + (f" with {args.jobs} jobs" if args.backend == "local" else f" at {args.address}")
          + f", out {args.out}", file=sys.stderr)
    try:
        result = run_sweep(points, args.out, jobs=args.jobs, backend=args.backend, address=args.address,
                           progress=not args.quiet)
    except ValueError as err:
        raise ConfigError(str(err)) from None
    csv_path, md_path = sweep_table(result.summaries, list(swept), args.out)
    figs = [] if args.no_figures else sweep_figures(result.summaries, args.out)
    print(md_path.read_text())
    print(f"kiro sweep: {len(result.computed)} points computed, {len(result.skipped)} already done; "
          f"{result.wall_time_s:.1f} s", file=sys.stderr)
    for path in [csv_path, md_path, *figs]:
        print(path, file=sys.stderr)
    return 0


def add_parser(sub) -> None:
    from kiro_hydraulic.config import SCENARIOS, VARIANTS
    from kiro_hydraulic.sim.sweep import BACKENDS

    p = sub.add_parser("sweep", help="parallel, resumable gain/parameter sweep (paper Figs 11-15)")
    p.add_argument("--scenario", choices=SCENARIOS, default="rippled_wall")
    p.add_argument("--controller", choices=VARIANTS, default="tank")
    p.add_argument("--kpf", default="1,1.75,2", help="K_pf values, comma-separated (default: the paper's)")
    p.add_argument("--kif", default="1,2,3", help="K_if values, comma-separated (default: the paper's)")
    p.add_argument("--param", action="append", metavar="NAME=V1,V2",
                   help="sweep a parameter over values (one value: a fixed override); repeatable")
    p.add_argument("--duration", type=float, help="run length [s] (default: the scenario's 12 s)")
    p.add_argument("--jobs", type=int, default=2, help="local worker processes (default 2)")
    p.add_argument("--backend", choices=BACKENDS, default="local")
    p.add_argument("--address", help="dask scheduler address, e.g. tcp://127.0.0.1:8786")
    p.add_argument("--mode", choices=("engine", "lockstep"), default="engine",
                   help="engine: in-process engine (default); lockstep: each point through the node graph "
                   "(kiro run, its own ROS_DOMAIN_ID; ~5 processes per point: use --jobs 1 on 2 cores)")
    p.add_argument("--out", required=True, help="output directory (created; re-use it to resume)")
    p.add_argument("--no-figures", action="store_true", help="table only")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_sweep)
