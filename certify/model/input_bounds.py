"""Input bounds: the admissible input set U, a box per input (problem-format.md [inputs]).

``[inputs] bounds = { u = [-10, 10] }`` limits each named input to [low, high]. One side may be
infinite (TOML ``inf`` / ``-inf``: a one-sided limit such as a thrust u >= 0), not both (that is
no bound: leave the input out). The limits are numbers or expressions of parameters (so
``certify sweep --param u_max=...`` moves them), parsed by the safe parser like every other
string; they are kept exact (sympy Rationals, or sympy's +-oo for an open side).

An input without an entry is unbounded. An empty or absent table means U = R^m: every stage
then behaves exactly as without this module.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, Callable

import sympy

from certify.errors import ProblemError

InputBox = Mapping[sympy.Symbol, tuple[sympy.Expr, sympy.Expr]]
"""input symbol -> (low, high), exact; -oo / +oo for an open side."""

_FIX_PAIR = "write it as a pair [low, high], e.g. u = [-10, 10]"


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


def mu_max_terms(b: tuple[sympy.Expr, ...], box: InputBox, inputs: tuple[sympy.Symbol, ...]) -> sympy.Expr:
    """sum_i max over u_i in [lo_i, hi_i] of b_i u_i, for constant (number) b_i.

    The largest input contribution to mu(x, u) = a(x) + b u over the box (+oo if some b_i != 0
    pushes towards an open side or an unbounded input).
    """
    total = sympy.Integer(0)
    for b_i, u in zip(b, inputs):
        if b_i == 0:
            continue
        low, high = box.get(u, (-sympy.oo, sympy.oo))
        total += b_i * high if b_i > 0 else b_i * low
    return total


def box_json(box: InputBox) -> dict[str, list[str]]:
    """The box as exact strings (``"-10"``, ``"oo"``), for certificates and reports."""
    return {str(u): [sympy.sstr(low), sympy.sstr(high)] for u, (low, high) in box.items()}
