"""``kiro report BAG [BAG ...] --out DIR``: the paper's figures and a metrics table from bags.

Any mix of ``kiro sim`` and ``kiro run`` bags; a tank and a conventional bag are overlaid
(paper Figs 6-10). Exit status 2 (one line on stderr) for a missing or unreadable bag.
"""

from __future__ import annotations

import sys
from pathlib import Path

from kiro_hydraulic.config import ConfigError


def cmd_report(args) -> int:
    from kiro_hydraulic import jsonsafe
    from kiro_hydraulic.cli.outputs import check_output_dir
    from kiro_hydraulic.report.build import BagReadError, build_report

    check_output_dir(args.out, "--out")
    try:
        result = build_report(args.bags, args.out)
    except BagReadError as err:
        raise ConfigError(str(err)) from None
    for fig in result["figures"]:
        print(fig)
    print(Path(args.out) / "metrics.json")
    print(Path(args.out) / "metrics.md")
    if args.print_metrics:
        print(jsonsafe.dumps(result["metrics"], indent=2), file=sys.stderr)
    return 0


def add_parser(sub) -> None:
    p = sub.add_parser("report", help="figures (paper Figs 6-10) and a metrics table from bags")
    p.add_argument("bags", nargs="+", metavar="BAG")
    p.add_argument("--out", required=True, help="output directory (created)")
    p.add_argument("--print-metrics", action="store_true", help="also print the summaries on stderr")
    p.set_defaults(func=cmd_report)
