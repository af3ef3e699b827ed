"""The contact-loss detector's generalisation matrix (config/matrix/detector.yaml) with its acceptance check.

Runs every case × controller × sensor noise off/on on the in-process engine (what ``kiro sim`` runs),
in parallel, prints the Markdown table (every number, class and verdict per run), the pass count per
controller and the median engine time per run. Results are kept in ``--out`` (default
``runs/detector_matrix``), keyed by the run and a hash of its whole configuration: an interrupted
matrix resumes, and a changed parameter recomputes its runs. The hash does not cover the code:
after a change to the code use ``--fresh``.

    python bench/bench_detector_matrix.py --fresh --readme     # recompute, rewrite the docs/results.md section
    python bench/bench_detector_matrix.py --cases "paper case 1,step away 30 mm" --no-noise
"""

import argparse
import os
import re
import shutil
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # this checkout, not an installed copy

from kiro_hydraulic.sim import acceptance  # noqa: E402
from kiro_hydraulic.sim.matrix import load_matrix, matrix_points, run_matrix  # noqa: E402

README = ROOT / "docs" / "results.md"
BEGIN, END = "<!-- BEGIN detector-matrix -->", "<!-- END detector-matrix -->"


def readme_block(results, commit: str) -> str:
    return (f"Measured on commit `{commit}` with `python bench/bench_detector_matrix.py --fresh --readme` "
            f"({len(results)} runs). **{acceptance.pass_line(results)}.**\n\n" + acceptance.table(results))


def write_readme(block: str) -> None:
    text = README.read_text()
    pattern = re.compile(rf"({re.escape(BEGIN)}\n).*?({re.escape(END)})", re.S)
    if not pattern.search(text):
        raise SystemExit(f"docs/results.md has no {BEGIN} ... {END} markers")
    README.write_text(pattern.sub(lambda m: m.group(1) + block + m.group(2), text))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--matrix", help="matrix file (default: config/matrix/detector.yaml)")
    ap.add_argument("--cases", help="comma-separated case names (default: all)")
    ap.add_argument("--controllers", help="comma-separated (default: the matrix file's)")
    ap.add_argument("--no-noise", action="store_true", help="only the runs without sensor noise")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default=str(ROOT / "runs" / "detector_matrix"), help="result cache directory")
    ap.add_argument("--fresh", action="store_true", help="discard the cached results first")
    ap.add_argument("--readme", action="store_true", help="rewrite docs/results.md's 'Where the detector holds' table")
    args = ap.parse_args()
    matrix = load_matrix(args.matrix)
    cases = [c.strip() for c in args.cases.split(",")] if args.cases else None
    controllers = [c.strip() for c in args.controllers.split(",")] if args.controllers else None
    points = matrix_points(matrix, noise=(False,) if args.no_noise else (False, True), controllers=controllers,
                           cases=cases)
    if args.fresh and Path(args.out).is_dir():
        shutil.rmtree(args.out)
    print(f"{len(points)} runs, {args.jobs} jobs, results in {args.out}", file=sys.stderr)
    t0 = time.perf_counter()
    results = run_matrix(points, jobs=args.jobs, out_dir=args.out)
    wall = time.perf_counter() - t0
    print(acceptance.table(results))
    print(acceptance.pass_line(results))
    engine = [r["wall_time_s"] for r in results if r.get("wall_time_s")]
    if engine:
        print(f"engine wall time per run: median {statistics.median(engine):.1f} s "
              f"(min {min(engine):.1f}, max {max(engine):.1f}); matrix {wall:.0f} s with {args.jobs} jobs")
    if args.readme:
        import subprocess

        commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                                text=True).stdout.strip() or "?"
        write_readme(readme_block(results, commit))
        print(f"docs/results.md: 'Where the detector holds' rewritten ({len(results)} runs)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
