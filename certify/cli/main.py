"""Command-line interface: a thin shell over the Python API.

Each subcommand lives in ``certify/cli/<name>.py`` with ``add_parser(subparsers)`` and
``run(args) -> int``. This module only builds the parser, dispatches, and turns errors into
one-line messages with the exit codes of problem-format.md: 0 the job was done (whatever the
verdict), 1 the job could not be completed, 2 bad input or usage. An unexpected exception (a bug)
is one line, ``certify: internal error in <command> (<type>: <message>): rerun with --debug for the
traceback``, exit 1; ``--debug`` (before or after the subcommand) prints the traceback too.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import traceback

from certify.cli.common import internal_error_line
from certify.version import __version__
from certify.errors import AnalysisError, CertifyError, ProblemError, SolverError

COMMANDS = ("analyze", "run", "check", "gamma", "simulate", "report", "sweep")
"""Subcommands, in the order ``certify --help`` lists them; a missing module is skipped."""


DEBUG_HELP = "on an internal error (a bug in certify), print the traceback too"


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2, no usage dump
        print(f"certify: {message} (see 'certify --help')", file=sys.stderr)
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="certify", description="Is a CBF safety filter safe for the whole state? "
                     "Certify CBF minimum-phase conditions (Choi, Tomlin, Sastry, Sreenath).")
    parser.add_argument("--version", action="version", version=f"certify {__version__}")
    parser.add_argument("--debug", action="store_true", help=DEBUG_HELP)
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"certify.cli.{name}")
        except ModuleNotFoundError as error:
            if error.name == f"certify.cli.{name}":
                continue
            raise
        sub = module.add_parser(subparsers)
        # SUPPRESS: not given after the subcommand leaves the global flag's value in place
        sub.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=DEBUG_HELP)
        sub.set_defaults(handler=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "handler", None):
        parser.print_help(sys.stderr)
        return 2
    try:
        return int(args.handler(args))
    except ProblemError as error:
        print(f"certify: error: {error}", file=sys.stderr)
        return 2
    except (AnalysisError, SolverError) as error:
        print(f"certify: {error}", file=sys.stderr)
        return 1
    except CertifyError as error:
        print(f"certify: {error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("certify: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into head and closed early
        sys.stderr.close()
        return 0
    except Exception as error:  # a bug in certify: one line (the traceback with --debug), exit 1
        if getattr(args, "debug", False):
            traceback.print_exc(file=sys.stderr)
        print(internal_error_line(args.command, error), file=sys.stderr)
        return 1
