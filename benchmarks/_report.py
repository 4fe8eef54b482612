"""Shared writer for results/benchmarks.md.

Each benchmark script owns one section, delimited by HTML comments, and replaces only that
section, so scripts can be run in any order and the file keeps every other section.
"""

from __future__ import annotations

import os
import platform
import re
import tempfile
from pathlib import Path

BENCHMARKS_MD = Path(__file__).resolve().parent.parent / "results" / "benchmarks.md"
HEADER = "# certify benchmarks\n\nEach section is written by one script under `benchmarks/`; ratios are against a baseline run in the same command.\n"


def machine_line() -> str:
    """The machine, and how loaded it was when the section was written (the 2 cores are shared)."""
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return (f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}; load "
            f"average {load:.1f} when this section was written (other jobs shared the cores; run under `nice`).")


def write_section(name: str, markdown: str, path: Path = BENCHMARKS_MD) -> Path:
    """Replace (or append) the section ``name`` of the benchmarks file, atomically."""
    start, end = f"<!-- bench:{name} -->", f"<!-- /bench:{name} -->"
    block = f"{start}\n{markdown.rstrip()}\n{end}\n"
    text = path.read_text() if path.exists() else HEADER
    pattern = re.compile(re.escape(start) + r".*?" + re.escape(end) + r"\n?", re.S)
    text = pattern.sub(lambda _: block, text) if pattern.search(text) else text.rstrip() + "\n\n" + block
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".benchmarks-", suffix=".md")
    with os.fdopen(fd, "w") as handle:
        handle.write(text)
    os.replace(tmp, path)
    return path
