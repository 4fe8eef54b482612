"""Input bounds: the admissible input set U, a box per input and a polytope (problem-format.md [inputs]).

``[inputs] bounds = { u = [-10, 10] }`` limits each named input to [low, high]. One side may be
infinite (TOML ``inf`` / ``-inf``: a one-sided limit such as a thrust u >= 0), not both (that is
no bound: leave the input out). The limits are numbers or expressions of parameters (so
``certify sweep --param u_max=...`` moves them), parsed by the safe parser like every other
string; they are kept exact (sympy Rationals, or sympy's +-oo for an open side).

``[inputs] polytope = { A = [[1, 1], [1, -1]], b = [2, 2] }`` adds the rows A u <= b (one column per
input of ``system.inputs``, in order; numbers or parameter expressions). U is the box intersected with
the polytope; it must not be empty, must have an interior, and must be bounded (every question about U
is then answered at its vertices, certify/model/polytope.py). A row with one nonzero entry is a side of
the box and is folded into it (the same set: stages that know only boxes, e.g. one input, see all of U).

An input without an entry is unbounded. An empty or absent table means U = R^m: every stage
then behaves exactly as without this module.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, Callable

import sympy

from certify.errors import ProblemError
from certify.model import polytope as poly

InputBox = Mapping[sympy.Symbol, tuple[sympy.Expr, sympy.Expr]]
"""input symbol -> (low, high), exact; -oo / +oo for an open side."""
InputPolytope = tuple[poly.Row, ...]
"""The rows a' u <= b of [inputs] polytope with two or more nonzero entries, over problem.inputs in order."""

_FIX_PAIR = "write it as a pair [low, high], e.g. u = [-10, 10]"
_FIX_POLYTOPE = "write it as polytope = { A = [[1, 1], [1, -1]], b = [2, 2] } (A u <= b, one column per input)"


def admissible_inputs(data: Mapping[str, Any], expr: Callable[..., sympy.Expr], inputs: tuple[sympy.Symbol, ...],
              parameters: Mapping[str, sympy.Expr], source: str) -> tuple[dict, InputPolytope]:
    """``[inputs] bounds`` and ``[inputs] polytope``, validated: (the box, the polytope's other rows)."""
    box = input_box(data, expr, inputs, parameters, source)
    raw = (data.get("inputs") or {}).get("polytope")
    if raw is None:
        return box, ()
    rows = _polytope_rows(raw, expr, inputs, parameters, source)
    everything = half_spaces(box, rows, inputs)
    try:
        points = poly.basic_points(everything, len(inputs))
    except ValueError as error:  # more row subsets than the exact enumeration tries
        raise ProblemError(f"{error}: use fewer rows (at most {poly.MAX_SUBSETS} subsets are enumerated)",
                           where=source, key="inputs.polytope") from None
    if not points:
        raise ProblemError("the box and A u <= b leave no admissible input (U is empty): loosen b or the box",
                           where=source, key="inputs.polytope")
    if not poly.bounded(everything, len(inputs)):
        raise ProblemError("U (the box and A u <= b) is unbounded: add rows or inputs.bounds so that every input is "
                           "limited on both sides", where=source, key="inputs.polytope")
    if not poly.full_dimensional(points, len(inputs)):
        raise ProblemError("U (the box and A u <= b) has no interior (a point, segment or face): loosen b",
                           where=source, key="inputs.polytope")
    return _fold(box, rows, inputs)


def _polytope_rows(raw: Any, expr, inputs, parameters, source: str) -> list[poly.Row]:
    """A and b of [inputs] polytope as exact rows (shapes, numbers, no zero row)."""
    key = "inputs.polytope"
    if not isinstance(raw, Mapping) or set(raw) != {"A", "b"}:
        raise ProblemError(f"must be a table with exactly the keys A and b: {_FIX_POLYTOPE}", where=source, key=key)
    A, b = raw["A"], raw["b"]
    m = len(inputs)
    if not isinstance(A, list) or not A:
        raise ProblemError(f"must be a non-empty list of rows: {_FIX_POLYTOPE}", where=source, key=f"{key}.A")
    for i, row in enumerate(A):
        if not isinstance(row, list) or len(row) != m:
            raise ProblemError(f"must be a row of {m} numbers, one per input ({', '.join(map(str, inputs))}), got "
                               f"{row!r}", where=source, key=f"{key}.A[{i}]")
    if not isinstance(b, list) or len(b) != len(A):
        raise ProblemError(f"must be a list of {len(A)} numbers, one per row of A, got {b!r}", where=source,
                           key=f"{key}.b")
    rows = []
    for i, (row, side) in enumerate(zip(A, b)):
        coefficients = tuple(_number(v, f"{key}.A[{i}][{j}]", expr, parameters, source) for j, v in enumerate(row))
        if all(c == 0 for c in coefficients):
            raise ProblemError("is a zero row (0 <= b says nothing about u): remove it", where=source,
                               key=f"{key}.A[{i}]")
        rows.append((coefficients, _number(side, f"{key}.b[{i}]", expr, parameters, source)))
    return rows


def _number(value: Any, key: str, expr, parameters, source: str) -> sympy.Expr:
    """A finite entry of A or b (no open side: inf in a row bounds nothing)."""
    if isinstance(value, float) and math.isinf(value):
        raise ProblemError("is infinite: entries of A and b must be finite numbers (drop the row instead)",
                           where=source, key=key)
    return _limit(value, key, expr, parameters, source)


def _fold(box: dict, rows: list[poly.Row], inputs) -> tuple[dict, InputPolytope]:
    """Rows with one nonzero entry a_i u_i <= b tightened into the box side b / a_i; the others kept."""
    box, kept = dict(box), []
    for a, b in rows:
        nonzero = [i for i, a_i in enumerate(a) if a_i != 0]
        if len(nonzero) > 1:
            kept.append((a, b))
            continue
        (i,) = nonzero
        low, high = box.get(inputs[i], (-sympy.oo, sympy.oo))
        side = b / a[i]
        box[inputs[i]] = (low, min(high, side)) if a[i] > 0 else (max(low, side), high)
    return box, tuple(kept)


def half_spaces(box: InputBox, polytope: InputPolytope, inputs: tuple[sympy.Symbol, ...]) -> list[poly.Row]:
    """All rows of U: each finite side of the box as +-e_i' u <= side, then the polytope's rows."""
    rows: list[poly.Row] = []
    for i, u in enumerate(inputs):
        low, high = box.get(u, (-sympy.oo, sympy.oo))
        unit = tuple(sympy.Integer(int(i == j)) for j in range(len(inputs)))
        if high.is_finite:
            rows.append((unit, high))
        if low.is_finite:
            rows.append((tuple(-e for e in unit), -low))
    return rows + list(polytope)


def input_rows(problem) -> list[poly.Row]:
    """The half-spaces of the problem's U (box sides and polytope rows)."""
    return half_spaces(problem.input_bounds, problem.input_polytope, problem.inputs)


def input_box(data: Mapping[str, Any], expr: Callable[..., sympy.Expr], inputs: tuple[sympy.Symbol, ...],
              parameters: Mapping[str, sympy.Expr], source: str) -> dict[sympy.Symbol, tuple[sympy.Expr, sympy.Expr]]:
    """Validate ``[inputs] bounds`` of the raw problem data into an exact box per input.

    ``expr(value, key, allowed)`` is the problem reader's expression parser (``allowed`` =
    the parameters only: a bound may not depend on the state or the input).
    """
    table = data.get("inputs")
    if table is None:
        return {}
    if not isinstance(table, Mapping):
        raise ProblemError("[inputs] must be a table, e.g. [inputs] bounds = { u = [-10, 10] }", where=source,
                           key="inputs")
    raw = table.get("bounds", {})
    if not isinstance(raw, Mapping):
        raise ProblemError("must be a table {input = [low, high], ...}, e.g. bounds = { u = [-10, 10] }",
                           where=source, key="inputs.bounds")
    by_name = {str(u): u for u in inputs}
    box: dict[sympy.Symbol, tuple[sympy.Expr, sympy.Expr]] = {}
    for name, pair in raw.items():
        key = f"inputs.bounds.{name}"
        if name not in by_name:
            raise ProblemError(f"'{name}' is not an input (inputs: {', '.join(by_name)})", where=source, key=key)
        if not isinstance(pair, list) or len(pair) != 2:
            raise ProblemError(f"must be a pair [low, high]: {_FIX_PAIR}", where=source, key=key)
        low, high = (_limit(v, f"{key}[{i}]", expr, parameters, source) for i, v in enumerate(pair))
        if low == -sympy.oo and high == sympy.oo:
            raise ProblemError("both sides are infinite, which bounds nothing: give at least one finite limit, "
                               "or leave the input out of inputs.bounds", where=source, key=key)
        if not bool(high > low):
            raise ProblemError(f"needs low < high, got [{low}, {high}]: swap them or widen the interval",
                               where=source, key=key)
        box[by_name[name]] = (low, high)
    return box


def _limit(value: Any, key: str, expr: Callable[..., sympy.Expr], parameters: Mapping[str, sympy.Expr],
           source: str) -> sympy.Expr:
    """One side of a bound: a finite number or parameter expression, or +-inf (a TOML float)."""
    if isinstance(value, float) and math.isinf(value):
        return sympy.oo if value > 0 else -sympy.oo
    if isinstance(value, float) and math.isnan(value):
        raise ProblemError("is nan: give a finite number, or inf / -inf for an open side", where=source, key=key)
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise ProblemError(f"must be a number or an expression of parameters, got {type(value).__name__} "
                           f"{value!r}", where=source, key=key)
    limit = expr(value, key, parameters)
    if limit.free_symbols or not limit.is_real or not limit.is_finite:
        raise ProblemError(f"must be a finite real number, got {limit}", where=source, key=key)
    return limit


def mu_range_terms(b, problem) -> tuple[sympy.Expr, sympy.Expr]:
    """(min, max) over U of b'u for constant (number) b: the input's share of mu_min and mu_max
    (mu(x, u) = a(x) + b u; +-oo where U is open in a direction b uses). certify/model/polytope.py's support."""
    rows = input_rows(problem)
    return -poly.support(rows, tuple(-b_i for b_i in b)).value, poly.support(rows, tuple(b)).value


def box_json(box: InputBox) -> dict[str, list[str]]:
    """The box as exact strings (``"-10"``, ``"oo"``), for certificates and reports."""
    return {str(u): [sympy.sstr(low), sympy.sstr(high)] for u, (low, high) in box.items()}


def polytope_json(polytope: InputPolytope, inputs: tuple[sympy.Symbol, ...]) -> dict[str, list]:
    """The polytope rows as exact strings {inputs: the columns, A: rows, b: sides}, for certificates and reports."""
    return {"inputs": [str(u) for u in inputs], "A": [[sympy.sstr(a_i) for a_i in a] for a, _ in polytope],
            "b": [sympy.sstr(b) for _, b in polytope]}
