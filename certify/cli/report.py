"""``certify report FILE|DIR``: write <out>/<problem>/report.md and report.html."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from certify.cli.common import print_json, problem_files


def add_parser(subparsers) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(
        "report", help="write a Markdown and an HTML report per problem",
        description="Write <out>/<problem>/report.md and report.html: the problem, the normal form and zero "
                    "dynamics, the verdict in words, the certificate's numbers, gamma_min, the validation and the "
                    "figures in that folder. Reads <out>/<problem>/certificate.json when it exists and was made "
                    "from the same problem text; otherwise runs the pipeline first and writes the certificate too.")
    parser.add_argument("target", metavar="FILE|DIR")
    parser.add_argument("--out", default="results", help="results folder (default: results/)")
    parser.add_argument("--no-validation", action="store_true",
                        help="when the pipeline has to run: skip the closed-loop simulations")
    parser.add_argument("--json", action="store_true", help="print {problem, verdict, markdown, html, certificate}")
    return parser


def run(args: argparse.Namespace) -> int:
    from certify.model.certificate import Certificate
    from certify.analysis.normal_form import normal_form
    from certify.pipeline.run import RunOutcome, run_problem
    from certify.model.problem import load_problem
    from certify.certificate.io import write_certificate
    from certify.report.document import write_report

    problems = [load_problem(path) for path in problem_files(args.target)]
    out = Path(args.out)
    records = []
    for problem in problems:
        target = out / problem.name / "certificate.json"
        certificate = None
        if target.exists():
            try:
                data = json.loads(target.read_text())
                if (data.get("meta") or {}).get("problem_sha256") == problem.sha256:
                    certificate = Certificate.from_json(data)
                else:
                    print(f"certify: {target} was made from another version of {problem.source}: re-running",
                          file=sys.stderr)
            except (json.JSONDecodeError, TypeError, ValueError):
                print(f"certify: {target} is not a readable certificate: re-running", file=sys.stderr)
        if certificate is None:
            outcome = run_problem(problem, validation=not args.no_validation)
            write_certificate(target, outcome.certificate.to_json())
        else:
            outcome = RunOutcome(problem, normal_form(problem), certificate)
        markdown, page = write_report(outcome, out)
        records.append({"problem": problem.name, "verdict": outcome.certificate.verdict, "markdown": str(markdown),
                        "html": str(page), "certificate": str(target)})
        if not args.json:
            print(f"{problem.name}: {outcome.certificate.verdict}\n  {markdown}\n  {page}")
    if args.json:
        print_json(records[0] if len(records) == 1 else records)
    return 0
