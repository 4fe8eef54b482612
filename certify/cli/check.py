"""``certify check CERT.json [CERT.json ...] [--x0 ...]``: re-prove saved certificates from the files alone."""

from __future__ import annotations

import argparse

import numpy as np

from certify.cli.common import print_json


def add_parser(subparsers) -> argparse.ArgumentParser:
    parser = subparsers.add_parser("check", help="re-verify a certificate file without re-solving",
                                   description="Re-prove every claim of a certificate from its numbers alone "
                                   "(the system re-derived from the stored problem text, exact LMI tests, SOS Gram "
                                   "tests, eigenvector equations, sampling); fields with no check fail as "
                                   "'unchecked claim'. Exit 0 if it holds, 1 if something no longer holds.")
    parser.add_argument("certificates", metavar="CERT.json", nargs="+",
                        help="one or more certificate files (e.g. results/*/certificate.json)")
    parser.add_argument("--x0", nargs="+", type=float, metavar="V",
                        help="also say whether this state lies in the certified full-state region")
    parser.add_argument("--json", action="store_true")
    return parser


def run(args: argparse.Namespace) -> int:
    """Exit 0 when every claim of every file holds, 1 when one does not (2: a file is not a certificate)."""
    from certify.certificate.io import load_certificate
    from certify.errors import ProblemError

    if args.x0 is not None and len(args.certificates) > 1:
        raise ProblemError("--x0 places one state in one certificate's region: give a single CERT.json")
    loaded = [(path, load_certificate(path)) for path in args.certificates]  # every input error before any check
    records = [_check_one(path, data, args) for path, data in loaded]
    if args.json:
        print_json(records[0][1] if len(records) == 1 else [record for _, record in records])
    return 0 if all(passed for passed, _ in records) else 1


def _check_one(path: str, data: dict, args: argparse.Namespace) -> tuple[bool, dict]:
    """Check one certificate; print its lines unless --json; (passed, the --json object)."""
    from certify.certificate.check import check_certificate

    report = check_certificate(data)
    membership = _membership(data, args.x0, path) if args.x0 is not None else None
    record = ({"certificate": path, "verdict": data.get("verdict")} | report.to_json()
              | ({"x0": membership} if membership is not None else {}))
    if not args.json:
        for name, ok, detail in report.checks:
            print(f"{'ok  ' if ok else 'FAIL'}  {name}" + (f"  ({detail})" if detail else ""))
        outcome = "every claim holds" if report.passed else "NO LONGER HOLDS: " + "; ".join(report.failures())
        print(f"{path}: {data.get('verdict')} ({data.get('method')}): {outcome}")
        for claim in data.get("claims") or []:
            print(f"  claim ({claim.get('kind')}): {claim.get('statement')}")
        if membership is not None:
            print(f"x0 = {membership['x']}: {membership['message']}"
                  + ("" if report.passed else " (but the certificate does not hold)"))
    return report.passed, record


def _membership(data: dict, x0: list[float], where: str) -> dict:
    from certify.certificate.check_report import CheckReport
    from certify.certificate.numbers import full_state_membership
    from certify.certificate.provenance import derive
    from certify.errors import CertifyError, ProblemError

    derived = derive(data, CheckReport())
    if derived is None:
        raise ProblemError("the certificate's problem text cannot be re-derived, so --x0 cannot be placed",
                           where=where, key="meta.problem_text")
    try:
        return full_state_membership(data, derived, np.array(x0, dtype=float))
    except CertifyError as error:
        raise ProblemError(str(error), where=where, key="--x0") from None
