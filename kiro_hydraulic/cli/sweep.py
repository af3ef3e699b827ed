"""``kiro sweep``: the paper's K_pf × K_if study (sec. 4.2, Figs 11-15) over any parameter grid.

    kiro sweep --scenario rippled_wall --kpf 1,1.75,2 --kif 1,2,3 --jobs 2 --out sweeps/case2
    kiro sweep --scenario friction --param tank.T_u_j=24,32 --backend dask --address tcp://host:8786 --out d
    kiro sweep --scenario step_wall --kpf 2 --kif 3 --param scenario.wall_x_mm=2100,2200,2400 \
               --controller tank,conventional --noise --out walls
    kiro sweep --matrix --out matrix        # the detector's generalisation matrix + acceptance check

One bag + summary JSON per point in DIR, ``sweep.csv`` / ``sweep.md`` and the overlay figures.
``--param`` sweeps any schema parameter (scenario, task, tank, ...; values in YAML syntax, grids of
several ``--param`` are Cartesian). ``--noise`` switches the realistic sensor noise of the matrix file
on for every point. ``--matrix [FILE]`` runs a matrix file (default ``config/matrix/detector.yaml``)
instead of a grid: one summary JSON per run in DIR, ``matrix.md`` / ``matrix.json`` with the
acceptance table (kiro_hydraulic.sim.acceptance). Re-running with the same arguments skips the points
already done. Exit status 2 for bad input.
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


def controllers(text: str) -> list[str]:
    from kiro_hydraulic.config import VARIANTS

    out = split_values(text)
    bad = [c for c in out if c not in VARIANTS]
    if bad or not out:
        raise ConfigError(f"--controller '{text}': expected one or more of {', '.join(VARIANTS)}, comma-separated")
    return out


def cmd_matrix(args) -> int:
    from pathlib import Path

    from kiro_hydraulic import jsonsafe
    from kiro_hydraulic.sim import acceptance
    from kiro_hydraulic.sim.matrix import load_matrix, matrix_points, run_matrix

    matrix = load_matrix(None if args.matrix == "default" else args.matrix)
    cases = split_values(args.cases) if args.cases else None
    extra = {k: v[0] for k, v in parse_params(args.param).items()}
    if any(len(v) > 1 for v in parse_params(args.param).values()):
        raise ConfigError("--matrix takes --param NAME=VALUE with one value (a fixed override of every run)")
    if args.duration is not None:
        extra["scenario.duration_s"] = args.duration
    ctl = controllers(args.controller) if args.controller_given else None
    points = matrix_points(matrix, noise=(False,) if args.no_noise else (False, True), controllers=ctl,
                           cases=cases, extra=extra)
    print(f"kiro sweep: matrix of {len(points)} runs, {args.jobs} jobs, out {args.out}", file=sys.stderr)
    results = run_matrix(points, jobs=args.jobs, out_dir=args.out, progress=not args.quiet)
    out = Path(args.out)
    text = acceptance.table(results) + "\n" + acceptance.pass_line(results) + "\n"
    (out / "matrix.md").write_text("# Detector matrix\n\n" + text)
    refs = acceptance.references(results)
    (out / "matrix.json").write_text(jsonsafe.dumps([{**r, "acceptance": acceptance.judge(r, ref)}
                                                     for r, ref in zip(results, refs, strict=True)], indent=2) + "\n")
    print(text)
    print(out / "matrix.md", file=sys.stderr)
    return 0


def cmd_sweep(args) -> int:
    from kiro_hydraulic.cli.outputs import check_output_dir
    from kiro_hydraulic.config import load_config
    from kiro_hydraulic.report.build import sweep_figures, sweep_table
    from kiro_hydraulic.sim.sweep import grid_points, point_overrides, run_sweep

    check_output_dir(args.out, "--out")
    if args.jobs < 1:
        raise ConfigError(f"--jobs must be >= 1, not {args.jobs}")
    args.controller_given = args.controller is not None
    if args.matrix:
        return cmd_matrix(args)
    params = parse_params(args.param)
    fixed = {k: v[0] for k, v in params.items() if len(v) == 1}
    swept = {k: v for k, v in params.items() if len(v) > 1}
    if args.duration is not None:
        fixed["scenario.duration_s"] = args.duration
    if args.noise:
        from kiro_hydraulic.sim.matrix import load_matrix

        fixed = {**load_matrix().noise, **fixed}
    points = []
    for ctl in controllers(args.controller or "tank"):
        points += grid_points(args.scenario, _floats(args.kpf, "kpf"), _floats(args.kif, "kif"), ctl,
                              fixed, swept, mode=args.mode)
    for spec in points:  # validate every point before starting anything (names, ranges)
        load_config(spec["scenario"], overrides=point_overrides(spec))
    print(f"kiro sweep: {len(points)} points ({args.scenario}/{args.controller or 'tank'}), backend {args.backend}"
          + (f" with {args.jobs} jobs" if args.backend == "local" else f" at {args.address}")
          + f", out {args.out}", file=sys.stderr)
    try:
        result = run_sweep(points, args.out, jobs=args.jobs, backend=args.backend, address=args.address,
                           progress=not args.quiet)
    except ValueError as err:
        raise ConfigError(str(err)) from None
    lead = (["controller"] if len({p["controller"] for p in points}) > 1 else []) + list(swept)
    csv_path, md_path = sweep_table(result.summaries, lead, args.out)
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
    p.add_argument("--controller", help=f"one or more of {', '.join(VARIANTS)}, comma-separated (default tank; "
                   "with --matrix: the matrix file's)")
    p.add_argument("--kpf", default="1,1.75,2", help="K_pf values, comma-separated (default: the paper's)")
    p.add_argument("--kif", default="1,2,3", help="K_if values, comma-separated (default: the paper's)")
    p.add_argument("--param", action="append", metavar="NAME=V1,V2",
                   help="sweep a parameter over values (one value: a fixed override); repeatable")
    p.add_argument("--duration", type=float, help="run length [s] (default: the scenario's 12 s)")
    p.add_argument("--noise", action="store_true",
                   help="realistic sensor noise on every point (F/T 0.5 N, encoder 1e-5 rad, pressure 0.2 bar std)")
    p.add_argument("--matrix", nargs="?", const="default", metavar="FILE",
                   help="run a detector matrix file (default config/matrix/detector.yaml) with the acceptance check")
    p.add_argument("--cases", help="with --matrix: comma-separated case names (default: all)")
    p.add_argument("--no-noise", action="store_true", help="with --matrix: only the runs without sensor noise")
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
