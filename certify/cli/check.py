"""``certify check CERT.json [--x0 ...]``: re-prove a saved certificate from the file alone."""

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
    parser.add_argument("certificate", metavar="CERT.json")
    parser.add_argument("--x0", nargs="+", type=float, metavar="V",
                        help="also say whether this state lies in the certified full-state region")
    parser.add_argument("--json", action="store_true")
    return parser


def run(args: argparse.Namespace) -> int:
    from certify.certificate.check import check_certificate
    from certify.certificate.io import load_certificate

    data = load_certificate(args.certificate)
    report = check_certificate(data)
    membership = _membership(data, args.x0, args.certificate) if args.x0 is not None else None
    if args.json:
        print_json({"certificate": args.certificate, "verdict": data.get("verdict")} | report.to_json()
                   | ({"x0": membership} if membership is not None else {}))
    else:
        for name, ok, detail in report.checks:
            print(f"{'ok  ' if ok else 'FAIL'}  {name}" + (f"  ({detail})" if detail else ""))
        outcome = "every claim holds" if report.passed else "NO LONGER HOLDS: " + "; ".join(report.failures())
        print(f"{args.certificate}: {data.get('verdict')} ({data.get('method')}): {outcome}")
        for claim in data.get("claims") or []:
            print(f"  claim ({claim.get('kind')}): {claim.get('statement')}")
        if membership is not None:
            print(f"x0 = {membership['x']}: {membership['message']}"
                  + ("" if report.passed else " (but the certificate does not hold)"))
    return 0 if report.passed else 1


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
