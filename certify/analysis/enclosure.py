"""Rigorous enclosures of zeros of q(eta) = 0 by the Krawczyk test (interval arithmetic, mpmath.iv).

An equilibrium that is not rational (a radical such as sqrt(2), or a root of eta = sin(eta) + ...)
cannot be written down exactly as a float. It is carried instead as a rational midpoint m and a
rational radius r: the box X = m + [-r, r]^n. The Krawczyk operator

    K(X) = m - Y q(m) + (I - Y J(X)) (X - m)

(Y any fixed matrix, here the float inverse of J(m); J(X) an interval enclosure of the Jacobian on X)
satisfies: if K(X) lies in the interior of X, then X holds exactly one zero of q (Krawczyk 1969,
Moore's interval Newton theory). Every operation is outward-rounded (mpmath.iv), so the test is a
proof. ``krawczyk`` runs it; ``enclose`` builds a box around a float estimate and proves it.

The expressions are sympy trees built by certify's safe parser; ``interval_value`` evaluates them
node by node (Add, Mul, integer Pow, rationals, floats read as the exact binary numbers they are,
sin, cos, exp, pi): nothing is eval'ed. Shared by synthesis (which stores the box) and ``certify
check`` (which re-proves it from the file).
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass
from fractions import Fraction
from collections.abc import Sequence

import mpmath
import sympy

PRECISION_BITS = 200
"""Working precision of the interval arithmetic (bits); boxes of radius 1e-30 stay resolvable."""


@dataclass(frozen=True)
class Enclosure:
    """The box m + [-r, r]^n, proved to hold exactly one zero of q (``krawczyk``)."""

    midpoint: tuple[Fraction, ...]
    radius: Fraction

    def to_dict(self) -> dict:
        """The JSON form: rationals as "p/q" strings."""
        return {"midpoint": [_text(v) for v in self.midpoint], "radius": _text(self.radius), "method": "krawczyk"}

    @staticmethod
    def from_dict(data: dict) -> Enclosure:
        """Read back ``to_dict``'s form (raises ValueError on a malformed rational)."""
        return Enclosure(tuple(Fraction(str(v)) for v in data["midpoint"]), Fraction(str(data["radius"])))

    def contains(self, point: Sequence[float]) -> bool:
        """Whether a float point lies in the box (for consistency checks against stored floats)."""
        return all(abs(Fraction(float(x)) - m) <= self.radius for x, m in zip(point, self.midpoint))


def _text(value: Fraction) -> str:
    return f"{value.numerator}/{value.denominator}" if value.denominator != 1 else str(value.numerator)


def interval_value(expr: sympy.Expr, values: dict):
    """expr evaluated in interval arithmetic, ``values`` mapping each symbol to an mpmath.iv interval."""
    iv = mpmath.iv
    if expr.is_Symbol:
        return values[expr]
    if expr.is_Integer:
        return iv.mpf(int(expr))
    if expr.is_Rational:
        return iv.mpf(int(expr.p)) / iv.mpf(int(expr.q))
    if expr.is_Float:
        return iv.mpf(mpmath.mpf(expr._mpf_))  # the exact binary number the Float holds
    if expr is sympy.pi:
        return iv.pi
    if expr is sympy.E:
        return iv.e
    args = [interval_value(a, values) for a in expr.args]
    if expr.is_Add:
        total = args[0]
        for a in args[1:]:
            total = total + a
        return total
    if expr.is_Mul:
        total = args[0]
        for a in args[1:]:
            total = total * a
        return total
    if expr.is_Pow and expr.exp.is_Integer:
        n = int(expr.exp)
        base = args[0]
        power = iv.mpf(1)
        for _ in range(abs(n)):
            power = power * base
        return power if n >= 0 else iv.mpf(1) / power
    functions = {sympy.sin: iv.sin, sympy.cos: iv.cos, sympy.exp: iv.exp}
    if expr.func in functions:
        return functions[expr.func](args[0])
    raise ValueError(f"no interval evaluation for {sympy.sstr(expr)}")


def box_intervals(box: Enclosure, eta: Sequence[sympy.Symbol]) -> dict:
    """{eta_i: the box's side m_i + [-r, r]} as mpmath.iv intervals (call inside ``interval_precision``)."""
    return {s: _interval(m, box.radius) for s, m in zip(eta, box.midpoint)}


def exact_of(value) -> Fraction:
    """The exact rational an mpmath number, or a point interval (an ``iv`` endpoint such as x.a), holds."""
    if hasattr(value, "_mpi_"):
        lo, hi = value._mpi_
        if lo != hi:
            raise ValueError("exact_of takes a point, not an interval")
        value = mpmath.mp.make_mpf(lo)
    return _exact(value)


@contextmanager
def interval_precision(bits: int):
    """mpmath.iv at ``bits`` of precision for the block (iv has no workprec of its own)."""
    saved = mpmath.iv.prec
    mpmath.iv.prec = bits
    try:
        yield
    finally:
        mpmath.iv.prec = saved


def _interval(value: Fraction, radius: Fraction = Fraction(0)):
    iv = mpmath.iv
    lo, hi = value - radius, value + radius
    return iv.mpf([iv.mpf(lo.numerator) / lo.denominator, iv.mpf(hi.numerator) / hi.denominator])


def krawczyk(q: Sequence[sympy.Expr], eta: Sequence[sympy.Symbol], box: Enclosure) -> bool:
    """Whether the Krawczyk test proves that ``box`` holds exactly one zero of q (module docstring)."""
    import numpy as np

    n = len(eta)
    if n == 0 or len(q) != n or box.radius <= 0:
        return False
    J = sympy.Matrix(q).jacobian(list(eta))
    with interval_precision(PRECISION_BITS):
        at_m = {s: _interval(m) for s, m in zip(eta, box.midpoint)}
        on_X = {s: _interval(m, box.radius) for s, m in zip(eta, box.midpoint)}
        try:
            q_m = [interval_value(e, at_m) for e in q]
            J_X = [[interval_value(J[i, j], on_X) for j in range(n)] for i in range(n)]
            J_m = np.array([[float(mpmath.mpf(interval_value(J[i, j], at_m).mid)) for j in range(n)]
                            for i in range(n)])
            Y = np.linalg.inv(J_m)
        except (ValueError, ZeroDivisionError, np.linalg.LinAlgError):
            return False
        if not np.all(np.isfinite(Y)):
            return False
        iv = mpmath.iv
        Yi = [[iv.mpf(float(Y[i, j])) for j in range(n)] for i in range(n)]
        deviation = _interval(Fraction(0), box.radius)
        for i in range(n):
            k = _interval(box.midpoint[i])
            for j in range(n):
                k = k - Yi[i][j] * q_m[j]
            for j in range(n):
                entry = iv.mpf(1 if i == j else 0)
                for l in range(n):
                    entry = entry - Yi[i][l] * J_X[l][j]
                k = k + entry * deviation
            lo, hi = _interval(box.midpoint[i], box.radius).a, _interval(box.midpoint[i], box.radius).b
            if not (k.a > lo and k.b < hi):
                return False
    return True


def enclose(q: Sequence[sympy.Expr], eta: Sequence[sympy.Symbol], estimate: Sequence,
            radii: Sequence[float] = (1e-30, 1e-24, 1e-18, 1e-12)) -> Enclosure | None:
    """A proved box around the zero near ``estimate``: the midpoint is ``estimate`` refined to 60 digits
    (mpmath.findroot) and rounded to a rational; the first radius (relative to max(1, |m|)) whose
    Krawczyk test passes. None when no radius passes (a singular Jacobian, or no zero near)."""
    n = len(eta)
    with mpmath.workdps(60):
        f = sympy.lambdify(list(eta), list(q), modules="mpmath")
        try:
            root = mpmath.findroot(lambda *e: f(*e), [mpmath.mpf(str(sympy.N(v, 40))) if isinstance(v, sympy.Basic)
                                                      else mpmath.mpf(float(v)) for v in estimate])
            values = [root[i] for i in range(n)] if isinstance(root, mpmath.matrix) else [root]
        except (ValueError, TypeError, ZeroDivisionError, ArithmeticError):
            values = [mpmath.mpf(float(sympy.N(v)) if isinstance(v, sympy.Basic) else float(v)) for v in estimate]
        midpoint = tuple(_round(_exact(mpmath.mpf(v)), 120) for v in values)
    scale = max([Fraction(1)] + [abs(m) for m in midpoint])
    for radius in radii:
        box = Enclosure(midpoint, Fraction(str(radius)) * scale)
        if krawczyk(q, eta, box):
            return box
    return None


def _exact(value) -> Fraction:
    """The exact rational an mpmath number holds (``man_exp`` gives |mantissa|: the sign is read apart)."""
    if value == 0:
        return Fraction(0)
    mantissa, exponent = value.man_exp
    magnitude = Fraction(int(mantissa)) * Fraction(2) ** int(exponent)
    return -magnitude if value < 0 else magnitude


def _round(value: Fraction, bits: int) -> Fraction:
    """value on the dyadic grid 2^-bits (exact rounding of a long binary fraction to a shorter one)."""
    return Fraction(round(value * 2**bits), 2**bits)


def right_half_plane_count(q: Sequence[sympy.Expr], eta: Sequence[sympy.Symbol], box: Enclosure) -> tuple[int, str]:
    """(k, how): every Jacobian of q on ``box`` has at least k eigenvalues with Re > 0, proved.

    The characteristic polynomial s^n + c1 s^(n-1) + ... + cn of the interval Jacobian J(X) is formed by
    the Faddeev-LeVerrier recursion in interval arithmetic, so each coefficient interval holds the true
    coefficient of every Jacobian in X. When every entry of the Routh array's first column excludes 0,
    its sign changes count the roots with Re > 0 exactly (Routh-Hurwitz), for every polynomial with
    coefficients in the intervals, in particular the Jacobian at the zero that X encloses. Otherwise a
    coefficient proved < 0 shows one such root (a monic real polynomial with every root in Re <= 0 has
    coefficients >= 0). k = 0 when neither decides.
    """
    n = len(eta)
    J = sympy.Matrix(q).jacobian(list(eta))
    with interval_precision(PRECISION_BITS):
        on_X = {s: _interval(m, box.radius) for s, m in zip(eta, box.midpoint)}
        try:
            A = [[interval_value(J[i, j], on_X) for j in range(n)] for i in range(n)]
        except (ValueError, ZeroDivisionError):
            return 0, "the Jacobian has no interval enclosure"
        coefficients = _characteristic(A)
        column = _routh_first_column(coefficients)
        if column is not None and not any(c.a <= 0 <= c.b for c in column):
            signs = [1 if c.a > 0 else -1 for c in column]
            changes = sum(1 for a, b in zip(signs, signs[1:]) if a != b)
            return changes, f"Routh-Hurwitz: {changes} sign change(s) in the first column"
        negative = [k for k, c in enumerate(coefficients) if c.b < 0]
        if negative:
            return 1, f"the characteristic coefficient c{negative[0]} < 0"
    return 0, "undecided (a Routh pivot interval contains 0 and no coefficient is proved negative)"


def _characteristic(A) -> list:
    """[1, c1, ..., cn] with det(sI - A) = s^n + c1 s^(n-1) + ... (Faddeev-LeVerrier, interval entries)."""
    iv = mpmath.iv
    n = len(A)
    identity = [[iv.mpf(int(i == j)) for j in range(n)] for i in range(n)]
    M = [[iv.mpf(0)] * n for _ in range(n)]
    coefficients = [iv.mpf(1)]
    for k in range(1, n + 1):
        M = [[sum((A[i][l] * M[l][j] for l in range(n)), iv.mpf(0)) + coefficients[-1] * identity[i][j]
              for j in range(n)] for i in range(n)]
        AM_trace = sum((A[i][l] * M[l][i] for i in range(n) for l in range(n)), iv.mpf(0))
        coefficients.append(-AM_trace / k)
    return coefficients


def _routh_first_column(coefficients) -> list | None:
    """The first column of the Routh array of a0 s^n + a1 s^(n-1) + ... (None on a zero pivot interval)."""
    iv = mpmath.iv
    rows = [list(coefficients[0::2]), list(coefficients[1::2])]
    width = len(rows[0])
    rows = [r + [iv.mpf(0)] * (width - len(r)) for r in rows]
    column = [rows[0][0]]
    for _ in range(len(coefficients) - 1):
        upper, lower = rows[-2], rows[-1]
        column.append(lower[0])
        if lower[0].a <= 0 <= lower[0].b:
            return None
        nxt = [(lower[0] * upper[j + 1] - upper[0] * lower[j + 1]) / lower[0] for j in range(width - 1)]
        rows.append(nxt + [iv.mpf(0)])
    return column
