"""``certify check CERT.json``: re-verify a saved certificate from the file alone."""

from __future__ import annotations

import argparse

from certify.cli.common import print_json


def add_parser(subparsers) -> argparse.ArgumentParser:
    parser = subparsers.add_parser("check", help="re-verify a certificate file without re-solving",
                                   description="Re-check every claim of a certificate from its numbers alone "
                                   "(exact LMI tests, SOS Gram tests, eigenvector equations, sampling). "
                                   "Exit 0 if it holds, 1 if something no longer holds.")
    parser.add_argument("certificate", metavar="CERT.json")
    parser.add_argument("--json", action="store_true")
    return parser


def run(args: argparse.Namespace) -> int:
    from certify.certificate.io import load_certificate
    from certify.certificate.check import check_certificate

    data = load_certificate(args.certificate)
    report = check_certificate(data)
    if args.json:
        print_json({"certificate": args.certificate, "verdict": data.get("verdict")} | report.to_json())
    else:
        for name, ok, detail in report.checks:
            print(f"{'ok  ' if ok else 'FAIL'}  {name}" + (f"  ({detail})" if detail else ""))
        numeric = not (len(report.checks) == 1 and report.checks[0][0] == "verdict")
        outcome = ("the certificate holds" if numeric else "no numeric claim to re-check (the reason above is the "
                   "whole content)") if report.passed else "NO LONGER HOLDS: " + "; ".join(report.failures())
        print(f"{args.certificate}: {data.get('verdict')} ({data.get('method')}): {outcome}")
    return 0 if report.passed else 1
