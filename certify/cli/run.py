"""``certify run FILE|DIR``: the whole pipeline on each problem, a verdict line each, a summary."""

from __future__ import annotations

import argparse
import sys
import time
import traceback
from pathlib import Path
from typing import Any

from certify.cli.common import internal_error_line, print_json, problem_files, write_atomic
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
    parser.add_argument("--synthesis", action="append", default=[], metavar="KEY=VALUE",
                        help="override a [synthesis] setting: v_degree=2,4 multiplier_degree=2 cone=sos|sdsos|dsos "
                             "time_budget=SECONDS (repeatable)")
    return parser


def run(args: argparse.Namespace) -> int:
    from certify.pipeline.run import run_problem
    from certify.model.problem import load_problem
    from certify.report.document import write_report

    files = problem_files(args.target)
    from certify.model.synthesis_settings import with_overrides

    problems = [with_overrides(load_problem(path), args.synthesis) for path in files]  # input errors before output
    out = Path(args.out)
    results, failed = [], 0
    started = time.perf_counter()
    progress = None if (args.quiet or args.json) else _progress_printer()
    for problem in problems:
        begun = time.perf_counter()
        target = out / problem.name / "certificate.json"
        try:
            outcome = run_problem(problem, validation=not args.no_validation, progress=progress)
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
        write_atomic(target, outcome.certificate.dumps())
        write_report(outcome, out)
        record = outcome.run_json(str(target))
        record["seconds"] = round(time.perf_counter() - begun, 2)
        results.append(record)
        if not args.json:
            _verdict_line(record)
    if args.json:
        print_json(results[0] if len(results) == 1 else results)
    else:
        _summary(results, time.perf_counter() - started)
    return 1 if failed else 0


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
    from rich.console import Console
    from rich.markup import escape

    console = Console(highlight=False, soft_wrap=True)
    colour = _COLOURS.get(record["verdict"], "white")
    condition = f" ({record['condition']})" if record.get("condition") else ""
    console.print(f"[bold {colour}]{record['verdict']:>12}[/bold {colour}]{condition}  {record['problem']}: "
                  + escape(record.get("headline") or record["reason"]))


def _full_state_text(full: dict[str, Any] | None) -> str:
    """The full-state claim in a table cell: its gammas and its region's kind."""
    if not full:
        return "-"
    if full["gamma"]["kind"] == "every":
        return "every gamma > 0, global"
    gammas = ", ".join(f"{g:.4g}" for g in full["gamma"]["values"])
    return f"gamma = {gammas}, {(full.get('region') or {}).get('kind', '-')}"


def _summary(results: list[dict[str, Any]], seconds: float) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"certify run: {len(results)} problem(s) in {seconds:.1f} s")
    for column in ("problem", "verdict", "condition", "zero-dynamics region", "full state bounded", "x0 in region",
                   "filter from x0"):
        table.add_column(column)
    for r in results:
        colour = _COLOURS.get(r["verdict"], "white")
        validation = r.get("validation") or {}
        run = validation.get("filter_from_x0")
        filter_text = "-" if not run else ("bounded" if run["bounded"] else "NOT bounded") + (
            ", converged" if run.get("converged") else "")
        table.add_row(r["problem"], f"[{colour}]{r['verdict']}[/{colour}]", r.get("condition") or "-",
                      (r.get("region") or {}).get("kind", "-") if r["verdict"] == "certified" else "-",
                      _full_state_text(r.get("full_state")),
                      {True: "yes", False: "no", None: "-"}[r.get("x0_in_region")], filter_text)
    console = Console(highlight=False)
    if not console.is_terminal:
        console = Console(highlight=False, width=150)
    console.print(table)
