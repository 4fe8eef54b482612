"""Exact linear programming over the admissible input set U = {u : a_k' u <= b_k} (small m, rationals).

U is the box of ``[inputs] bounds`` (each finite side a row +-e_i' u <= side) intersected with the
rows of ``[inputs] polytope``. The barrier input is affine in u (paper eq. barrier-constraint:
mu(x, u) = a(x) + b(x) u), so every question about U that certify asks is a support value

    sigma_U(c) = max over u in U of c' u      (mu_max = a + sigma_U(b), mu_min = a - sigma_U(-b)),

answered here by enumeration in exact arithmetic, no solver:

* **primal**: the basic points of U. With A of rank k and L = null(A) its lineality space, U = (U n L^perp) + L
  and U n L^perp is pointed; its vertices are the minimum-norm solutions u = A_T'(A_T A_T')^-1 b_T of k
  independent rows T that satisfy every row. For a bounded U (rank m, no recession direction) these are
  exactly U's vertices.
* **dual**: sigma_U(c) = min { b'y : A'y = c, y >= 0 } (LP duality; U not empty). The dual set is pointed,
  so its minimum is at a basic y: rows S independent with A_S' y_S = c, y_S >= 0. No such y: sigma_U(c) = oo
  (c is not in the cone of the rows: U recedes along some d with c'd > 0).

A finite sigma_U(c) comes with both halves of its proof: a point u* of U with c'u* = sigma (so sigma is
reached) and multipliers y >= 0 with A'y = c and b'y = sigma (so nothing in U does better: c'u = y'A u <= y'b).
For a box this is max(c_i lo_i, c_i hi_i) summed over the inputs, found by the same enumeration.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import sympy

Row = tuple[tuple[sympy.Expr, ...], sympy.Expr]
"""(a, b) of one half-space a' u <= b, exact."""

MAX_SUBSETS = 20000
"""Most row subsets one enumeration tries (the polytope is small: a few inputs, a few rows)."""


@dataclass(frozen=True)
class Support:
    """sigma_U(c) = max over U of c'u with its proof (module docstring); value oo: no point, no multipliers."""

    value: sympy.Expr
    point: tuple[sympy.Expr, ...] | None
    multipliers: tuple[sympy.Expr, ...] | None


def _nonnegative(value: sympy.Expr) -> bool:
    """value >= 0 decided exactly (rationals; sympy's certified evaluation for other exact constants)."""
    decided = sympy.sympify(value).is_nonnegative
    if decided is None:
        raise ValueError(f"cannot decide the sign of {value}")
    return bool(decided)


def _subsets(count: int, size: int):
    if _choose(count, size) > MAX_SUBSETS:
        raise ValueError(f"the input set has too many rows ({count}) for the exact enumeration")
    return itertools.combinations(range(count), size)


def _choose(n: int, k: int) -> int:
    from math import comb

    return comb(n, k) if 0 <= k <= n else 0


def contains(rows: list[Row], u) -> bool:
    """u in U: every row a'u <= b, decided exactly."""
    return all(_nonnegative(b - sum((a_i * u_i for a_i, u_i in zip(a, u)), sympy.Integer(0))) for a, b in rows)


def basic_points(rows: list[Row], m: int) -> list[tuple[sympy.Expr, ...]]:
    """The vertices of U n rowspace(A) (for a bounded U: U's vertices), exact, without repeats.

    No rows at all (U = R^m): the origin, the one basic point of U n {0}."""
    if not rows:
        return [tuple(sympy.Integer(0) for _ in range(m))]
    A = sympy.Matrix([list(a) for a, _ in rows])
    k = A.rank()
    points: list[tuple[sympy.Expr, ...]] = []
    for chosen in _subsets(len(rows), k):
        A_T = A.extract(list(chosen), list(range(m)))
        gram = A_T * A_T.T
        if gram.det() == 0:
            continue
        u = A_T.T * gram.LUsolve(sympy.Matrix([rows[i][1] for i in chosen]))
        point = tuple(sympy.simplify(v) for v in u)
        if point not in points and contains(rows, point):
            points.append(point)
    return points


def _dual(rows: list[Row], c: tuple[sympy.Expr, ...]) -> tuple[sympy.Expr, tuple[sympy.Expr, ...]] | None:
    """min b'y over basic y >= 0 with A'y = c (module docstring), or None: no such y (sigma_U(c) = oo)."""
    m = len(c)
    if all(c_i == 0 for c_i in c):
        return sympy.Integer(0), tuple(sympy.Integer(0) for _ in rows)
    if not rows:
        return None
    A = sympy.Matrix([list(a) for a, _ in rows])
    target = sympy.Matrix(list(c))
    best = None
    for size in range(1, min(len(rows), m) + 1):
        for chosen in _subsets(len(rows), size):
            A_S = A.extract(list(chosen), list(range(m)))
            gram = A_S * A_S.T
            if gram.det() == 0:
                continue
            y_S = gram.LUsolve(A_S * target)
            if any(sympy.simplify(e) != 0 for e in A_S.T * y_S - target) or not all(_nonnegative(v) for v in y_S):
                continue
            y = [sympy.Integer(0)] * len(rows)
            for i, v in zip(chosen, y_S):
                y[i] = sympy.simplify(v)
            value = sympy.simplify(sum((y_i * b for y_i, (_, b) in zip(y, rows)), sympy.Integer(0)))
            if best is None or _nonnegative(best[0] - value):
                best = (value, tuple(y))
    return best


def support(rows: list[Row], c) -> Support:
    """sigma_U(c) = max over U of c'u, exactly, with a maximiser of U and the dual multipliers (one per row).

    c is a vector of exact numbers (a number per input). U must not be empty (the problem reader checks)."""
    c = tuple(sympy.sympify(c_i) for c_i in c)
    dual = _dual(rows, c)
    if dual is None:
        return Support(sympy.oo, None, None)
    value, y = dual
    for point in basic_points(rows, len(c)):
        if sympy.simplify(sum((c_i * u_i for c_i, u_i in zip(c, point)), sympy.Integer(0)) - value) == 0:
            return Support(value, point, y)
    raise ValueError("no basic point of U attains the dual bound: U is empty")  # LP duality: unreachable otherwise


def bounded(rows: list[Row], m: int) -> bool:
    """U bounded: sigma_U(+-e_i) finite for every input i."""
    unit = [tuple(sympy.Integer(sign * int(i == j)) for j in range(m)) for i in range(m) for sign in (1, -1)]
    return all(_dual(rows, e) is not None for e in unit)


def full_dimensional(points: list[tuple[sympy.Expr, ...]], m: int) -> bool:
    """The points of a bounded U span R^m affinely (U has an interior)."""
    if not points:
        return False
    base = sympy.Matrix(points[0])
    return sympy.Matrix.hstack(*[sympy.Matrix(p) - base for p in points[1:]] or [sympy.zeros(m, 1)]).rank() == m
