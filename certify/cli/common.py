"""One module per CLI subcommand: ``add_parser(subparsers)`` and ``run(args) -> int``."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from certify.certificate.io import write_atomic  # noqa: F401  (re-exported for the subcommands)
from certify.errors import ProblemError


def problem_files(target: str) -> list[Path]:
    """The problem files named by a CLI argument: one .toml file, or every .toml in a folder."""
    path = Path(target)
    if path.is_dir():
        files = sorted(path.glob("*.toml"))
        if not files:
            raise ProblemError("no .toml problem files in this folder", where=str(path))
        return files
    if not path.exists():
        raise ProblemError("file not found", where=str(path))
    return [path]


def print_json(data: Any) -> None:
    json.dump(data, sys.stdout, indent=2, allow_nan=False, default=str)
    sys.stdout.write("\n")


def internal_error_line(command: str, error: BaseException, subject: str | None = None) -> str:
    """The one line printed for an unexpected exception (newlines in its message folded)."""
    message = " ".join(str(error).split())
    where = f"{command} on {subject}" if subject else command
    return (f"certify: internal error in {where} ({type(error).__name__}" + (f": {message}" if message else "")
            + "): rerun with --debug for the traceback")
