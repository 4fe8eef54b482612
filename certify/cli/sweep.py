"""``certify sweep FILE --param a=-2:2:41 [--param gamma=1:20:20]``: verdict (and gamma_min) over a grid."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from certify.cli.common import print_json
from certify.errors import ProblemError


def add_parser(subparsers) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(
        "sweep", help="verdict (and gamma_min) over a parameter grid, with a phase diagram",
        description="Evaluate the verdict at every point of a grid of [parameters] values (and/or 'gamma', which "
                    "scales the [cbf] gamma profile so that min gamma_i = gamma), write <out>/<problem>/sweep-<names>.csv "
                    "(one line per finished point: an interrupted sweep resumes without redoing them) and the phase "
                    "diagram sweep-<names>.png. Closed-loop validation is skipped unless --validate.")
    parser.add_argument("file", help="problem file (.toml)")
    parser.add_argument("--param", action="append", required=True, metavar="NAME=START:STOP:COUNT",
                        help="a grid: START:STOP:COUNT (inclusive) or V1,V2,...; repeat for a 2-D sweep")
    parser.add_argument("--out", default="results", help="output folder (default: results/)")
    parser.add_argument("--csv", default=None, help="CSV journal (default: <out>/<problem>/sweep-<names>.csv)")
    parser.add_argument("--workers", type=int, default=2, help="local worker processes (default 2; 0: in-process)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="run on a Dask distributed cluster, e.g. tcp://host:8786, instead of local processes")
    parser.add_argument("--validate", action="store_true", help="also run the closed-loop validation at each point")
    parser.add_argument("--json", action="store_true", help="print the sweep result as JSON")
    parser.add_argument("--quiet", action="store_true", help="no progress messages")
    return parser


def run(args: argparse.Namespace) -> int:
    from certify.model.problem import load_problem
    from certify.pipeline.sweep import check_grid, parse_grid, run_sweep

    grid: dict[str, list[float]] = {}
    for item in args.param:
        name, values = parse_grid(item)
        if name in grid:
            raise ProblemError(f"--param {name} given twice")
        grid[name] = values
    if len(grid) > 2:
        raise ProblemError("at most two --param grids (the phase diagram is 1-D or 2-D)")
    if args.workers < 0:
        raise ProblemError(f"--workers must be >= 0, got {args.workers}")
    problem = load_problem(args.file)
    check_grid(problem, grid)
    stem = "sweep-" + "-".join(grid)
    folder = Path(args.out) / problem.name
    csv_path = Path(args.csv) if args.csv else folder / f"{stem}.csv"
    progress = None if (args.quiet or args.json) else _printer()
    try:
        result = run_sweep(problem, grid, validate=args.validate, workers=args.workers, scheduler=args.scheduler,
                           csv_path=csv_path, figure_path=folder / f"{stem}.png", progress=progress)
    except KeyboardInterrupt:
        print(f"certify: sweep interrupted; finished points are in {csv_path}: run the same command to resume",
              file=sys.stderr)
        return 130
    if args.json:
        print_json(result.to_json())
    else:
        counts = result.to_json()["counts"]
        print(f"{problem.name}: {len(result.points)} point(s) over {', '.join(result.names)} in {result.seconds:.1f} s"
              + (f" ({result.resumed} resumed from the CSV)" if result.resumed else ""))
        print("  " + ", ".join(f"{v} {n}" for v, n in counts.items() if n))
        for where, before, after in result.switches():
            lo, hi = where.values()
            print(f"  verdict changes from {before} to {after} between {result.names[0]} = {lo:g} and {hi:g}")
        blanks = [p for p in result.points if p.note]
        if blanks:
            print(f"  {len(blanks)} certified point(s) without gamma_min, e.g. "
                  + ", ".join(f"{k} = {v:g}" for k, v in blanks[0].values.items()) + f": {blanks[0].note}")
        print(f"  {result.csv}\n  {result.figure}")
    for point in result.errors[:3]:
        print(f"certify: point {point.values}: {point.error}", file=sys.stderr)
    return 1 if result.errors else 0


def _printer():
    def show(done: int, total: int, point) -> None:
        values = ", ".join(f"{k} = {v:g}" for k, v in point.values.items())
        note = f" ({point.note})" if point.note else ""
        print(f"  .. [{done}/{total}] {values}: {point.verdict}{note}", file=sys.stderr, flush=True)

    return show
