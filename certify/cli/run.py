"""``certify run FILE|DIR``: the whole pipeline on each problem, a verdict line each, a summary."""

from __future__ import annotations

import argparse
import sys
import time
import traceback
from pathlib import Path
from typing import Any

from certify.cli.common import internal_error_line, print_json, problem_files
from certify.errors import CertifyError, ProblemError


def add_parser(subparsers) -> argparse.ArgumentParser:
    parser = subparsers.add_parser("run", help="certify problems end to end and write certificates",
                                   description="Analyse, certify (kappa >= 0 and V), validate by simulation and "
                                   "write <out>/<problem>/certificate.json for one problem or every problem in a folder.")
    parser.add_argument("target", metavar="FILE|DIR")
    parser.add_argument("--out", default="results", help="output folder (default: results/)")
    parser.add_argument("--json", action="store_true", help="print the run objects of problem-format.md")
    parser.add_argument("--no-validation", action="store_true", help="skip the closed-loop simulations")
    parser.add_argument("--quiet", action="store_true", help="no progress messages")
    parser.add_argument("--gamma-time-budget", type=float, default=None, metavar="SECONDS",
                        help="also stop refining each gamma_min bracket after SECONDS (default: no time limit; the "
                        "refinement is a fixed number of bisection steps, so reruns give the same gamma_min)")
    parser.add_argument("--synthesis", action="append", default=[], metavar="KEY=VALUE",
                        help="override a [synthesis] setting: v_degree=2,4 multiplier_degree=2 cone=sos|sdsos|dsos "
                             "time_budget=SECONDS alternations=N kappa_alternations=N kappa_degree=D "
                             "alternation_time=SECONDS (repeatable; kappa_alternations unset: automatic, the "
                             "V <-> kappa alternation runs when the designed kappa's region misses eta(x0); 0: never)")
    return parser


def run(args: argparse.Namespace) -> int:
    """Exit 0 when every problem was run; 1 when a run could not be completed; 2 when a file was bad input.

    In a folder, a bad file is reported on one line and skipped: the other problems still run.
    """
    from certify.certificate.io import write_certificate
    from certify.pipeline.run import run_problem
    from certify.report.document import write_report

    files = problem_files(args.target)
    problems, bad = _load_problems(files, single=not Path(args.target).is_dir(), overrides=args.synthesis)
    out = Path(args.out)
    results, failed = [], 0
    started = time.perf_counter()
    progress = None if (args.quiet or args.json) else _progress_printer()
    for problem in problems:
        begun = time.perf_counter()
        target = out / problem.name / "certificate.json"
        try:
            outcome = run_problem(problem, validation=not args.no_validation, progress=progress,
                                  gamma_time_budget=args.gamma_time_budget)
        except ProblemError:
            raise
        except CertifyError as error:
            failed += 1
            _mark_stale(target)
            results.append({"problem": problem.name, "verdict": "inconclusive", "error": str(error)})
            print(f"certify: {problem.name}: the job could not be completed: {error}", file=sys.stderr)
            continue
        except Exception as error:  # a bug: report it on one line, go on with the other problems
            if getattr(args, "debug", False):
                traceback.print_exc(file=sys.stderr)
            failed += 1
            _mark_stale(target)
            results.append({"problem": problem.name, "verdict": "inconclusive", "error": repr(error)})
            print(internal_error_line("run", error, problem.name), file=sys.stderr)
            continue
        seconds = time.perf_counter() - begun
        write_certificate(target, outcome.certificate.to_json(), seconds=seconds)
        write_report(outcome, out)
        record = outcome.run_json(str(target))
        record["seconds"] = round(seconds, 2)
        results.append(record)
        if not args.json:
            _verdict_line(record)
    if args.json:
        print_json(results[0] if len(results) == 1 else results)
    elif results:
        _summary(results, time.perf_counter() - started)
    for path, error in bad:
        print(f"certify: error: {error} (skipped {path})", file=sys.stderr)
    return 2 if bad else (1 if failed else 0)


def _load_problems(files: list[Path], *, single: bool, overrides: list[str]):
    """The problems of ``files`` (with the --synthesis ``overrides``) and the bad files with their errors;
    one bad file alone is raised (exit 2), and so is a bad override (it is wrong for every file)."""
    from certify.model.problem import load_problem
    from certify.model.synthesis_settings import with_overrides

    problems, bad = [], []
    for path in files:
        try:
            problem = load_problem(path)
        except ProblemError as error:
            if single:
                raise
            bad.append((path, error))
            continue
        problems.append(with_overrides(problem, overrides))
    return problems, bad


def _mark_stale(target: Path) -> None:
    """A failed run must not leave an old certificate that looks current."""
    if target.exists():
        target.replace(target.with_name("certificate.stale.json"))


def _progress_printer():
    from rich.console import Console
    from rich.markup import escape

    console = Console(stderr=True, highlight=False, soft_wrap=True)

    def show(message: str) -> None:
        console.print(f"[dim]  .. {escape(message)}[/dim]")

    return show


_COLOURS = {"certified": "green", "refuted": "red", "inconclusive": "yellow"}


def _verdict_line(record: dict[str, Any]) -> None:
    """Two lines per problem: the CBF's verdict (from the claims), then the user's filter (simulation evidence)."""
    from rich.console import Console
    from rich.markup import escape

    console = Console(highlight=False, soft_wrap=True)
    colour = _COLOURS.get(record["verdict"], "white")
    cbf, yours = record.get("verdict_line") or (record["verdict"], "")
    console.print(f"[bold]{escape(record['problem'])}[/bold]: [{colour}]{escape(cbf)}[/{colour}]")
    if yours:
        console.print(f"    {escape(yours)}")
    for claim in record.get("claims") or []:  # under [inputs] bounds: the filter-feasibility claim, as proved
        if claim.get("kind") == "filter-feasibility":
            console.print(f"    input bounds (the verdict above ignores them): {escape(claim['statement'])}")
        elif claim.get("kind") in ("bounded-zero-dynamics", "bounded-full-state"):
            console.print(f"    minimum phase under the input bounds: {escape(claim['statement'])}")


def _full_state_text(full: dict[str, Any] | None) -> str:
    """The full-state claim in a table cell: its gammas and its region's kind."""
    if not full:
        return "-"
    if full["gamma"]["kind"] == "every":
        return "every gamma > 0, " + ("global" if (full.get("region") or {}).get("kind") == "global" else
                                      (full.get("region") or {}).get("kind", "-"))
    gammas = ", ".join(f"{g:.4g}" for g in full["gamma"]["values"])
    return f"gamma = {gammas}, {(full.get('region') or {}).get('kind', '-')}"


def _summary(results: list[dict[str, Any]], seconds: float) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"certify run: {len(results)} problem(s) in {seconds:.1f} s")
    for column in ("problem", "CBF minimum phase (proved)", "full-state claim", "x0 in region",
                   "filter feasible under input bounds", "your filter from x0 (simulation)"):
        table.add_column(column)
    for r in results:
        colour = _COLOURS.get(r["verdict"], "white")
        condition = f" ({r['condition']})" if r.get("condition") else ""
        yours = (r.get("filter") or {}).get("verdict", "-") if "error" not in r else "-"
        table.add_row(r["problem"], f"[{colour}]{r['verdict']}{condition}[/{colour}]",
                      _full_state_text(r.get("full_state")),
                      {True: "yes", False: "no", None: "-"}[r.get("x0_in_region")], r.get("feasibility") or "-", yours)
    console = Console(highlight=False)
    if not console.is_terminal:
        console = Console(highlight=False, width=150)
    console.print(table)
