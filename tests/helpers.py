"""Shared test helpers: loading bundled problems, variants of them, equality of expressions."""

from __future__ import annotations

import contextlib
import functools
import io
import json
import tempfile
import tomllib
from pathlib import Path

import sympy

from certify.model.problem import Problem, load_problem, problem_from_data

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent
PROBLEMS = ROOT / "problems"
BAD_PROBLEMS = TESTS / "bad_problems"

SCRATCH: Path | None = None
"""pytest's session folder (set by conftest.py), so that tests write nowhere but pytest's own temporary folders."""


def scratch_dir(prefix: str) -> Path:
    """A fresh folder under pytest's session folder (under the system temp folder only outside pytest)."""
    return Path(tempfile.mkdtemp(prefix=prefix, dir=SCRATCH))


def bundled(name: str, **parameters: float) -> Problem:
    return load_problem(PROBLEMS / f"{name}.toml", parameters or None)


def variant(name: str, **tables) -> Problem:
    """A bundled problem with some tables replaced (e.g. internal={'style': 'plain'})."""
    data = tomllib.loads((PROBLEMS / f"{name}.toml").read_text())
    for table, value in tables.items():
        if value is None:
            data.pop(table, None)
        else:
            data[table] = value
    return problem_from_data(data, source=f"{name} (variant)")


def same(a: sympy.Expr, b: sympy.Expr) -> bool:
    return sympy.simplify(sympy.expand(a - b)) == 0


def symbols(problem: Problem) -> dict[str, sympy.Symbol]:
    return {str(s): s for s in problem.states + problem.inputs}


@functools.lru_cache(maxsize=1)
def bundled_run() -> tuple[Path, tuple[dict, ...], tuple[str, ...]]:
    """`certify run FILE --no-validation --json` for each bundled problem, in this process, once per session.

    Returns the output folder, the run objects, and one message per problem whose run failed (so one
    crashing problem does not hide the others).
    """
    from certify.cli import main

    out = scratch_dir("certify-results-")
    records, failures = [], []
    for path in sorted(PROBLEMS.glob("*.toml")):
        buffer = io.StringIO()
        try:
            with contextlib.redirect_stdout(buffer), contextlib.redirect_stderr(io.StringIO()):
                code = main(["run", str(path), "--out", str(out), "--no-validation", "--json"])
        except Exception as error:  # noqa: BLE001 - reported below, per problem
            failures.append(f"{path.name}: certify run crashed: {type(error).__name__}: {error}")
            continue
        if code != 0:
            failures.append(f"{path.name}: certify run exited with {code}")
            continue
        records.append(json.loads(buffer.getvalue()))
    return out, tuple(records), tuple(failures)


INTERNAL_STATE_PROBLEM = """
[problem]
name = "{name}"
[system]
states = ["x1", {states}]
inputs = ["u"]
[dynamics]
f = ["0", {f}]
g = [["1"], {g}]
[cbf]
h = "x1"
gamma = [1]
[domain]
bounds = {{ x1 = [0, 2], {bounds} }}
[reference]
u = ["-x1"]
[simulation]
x0 = [0.5, {x0}]
t_final = 5.0
dt = 0.01
"""
"""A relative-degree-1 problem (h = x1, x1' = u) whose internal states, dynamics f, input columns g, bounds and
x0 are filled in by str.format: states, f, g, bounds, x0 (and name). Its zero dynamics are the internal rows at
x1 = 0, with mu entering through g."""
