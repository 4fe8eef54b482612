"""Shared test helpers: loading bundled problems, variants of them, equality of expressions."""

from __future__ import annotations

import tomllib
from pathlib import Path

import sympy

from certify.model.problem import Problem, load_problem, problem_from_data

PROBLEMS = Path(__file__).resolve().parent.parent / "problems"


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
