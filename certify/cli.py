"""Command-line interface (a thin shell over the Python API)."""

from __future__ import annotations

import sys


def main(argv: list[str] | None = None) -> int:
    print("certify: no commands yet", file=sys.stderr)
    return 2
