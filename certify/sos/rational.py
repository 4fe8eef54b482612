"""Exact rational arithmetic for SOS certificates: numbers, sparse polynomials, the LDL' PSD test.

A certificate's floats are dyadic rationals, so every stored float64 *is* an exact rational
(``Fraction(x)``); exact data are written as strings "p/q" (or "p"). Polynomials here are plain
dicts from exponent tuples to ``Fraction``: small, immutable in use, and independent of the
decision-variable polynomials of :mod:`certify.sos.polynomial`.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
import math
from fractions import Fraction
from typing import Any

from certify.errors import CertifyError

__all__ = ["RationalPolynomial", "fraction", "fraction_text", "round_rational", "psd_by_ldl"]


def fraction(value: Any) -> Fraction:
    """The exact value of a float, an int, a Fraction or a "p/q" string."""
    if isinstance(value, Fraction):
        return value
    if isinstance(value, str):
        try:
            return Fraction(value)
        except (ValueError, ZeroDivisionError) as error:
            raise CertifyError(f"not a rational number: {value!r} (expected 'p/q')") from error
    if isinstance(value, bool):
        raise CertifyError(f"not a rational number: {value!r}")
    try:
        return Fraction(value)
    except (TypeError, ValueError, OverflowError) as error:
        raise CertifyError(f"not a finite number: {value!r}") from error


def fraction_text(value: Fraction) -> str:
    """'p/q' (or 'p' for an integer): the JSON form of an exact number."""
    return str(value)


def round_rational(x: float, grid_bits: int = 40, denominator: int = 0) -> Fraction:
    """A rational near x: with ``denominator``, the continued-fraction convergent with denominator <=
    ``denominator`` when it is within 2^-grid_bits relative (recovers 1/3, 0.1); else (the default,
    whose dyadic denominators keep exact arithmetic cheap) x rounded to the grid 2^-grid_bits.

    Values below the grid's resolution become 0: that is what removes a solver's 1e-24 noise. A
    coarse grid (few bits) snaps a boundary solution's 1e-9 noise to the nearby simple rationals.
    """
    x = float(x)
    scale = 1 << grid_bits
    if denominator:
        snapped = Fraction(x).limit_denominator(denominator)
        if abs(float(snapped) - x) <= max(1.0, abs(x)) / scale:
            return snapped
    return Fraction(round(x * scale), scale)


def psd_by_ldl(matrix: Sequence[Sequence[Any]]) -> tuple[bool, str]:
    """Exact PSD test of a symmetric rational matrix: (PSD?, why not).

    Fast path first (:func:`psd_by_cholesky_remainder`: Q = L L' + R exactly with R diagonally
    dominant), which proves a positive definite Q in integer matrix products; when it cannot (Q
    singular or nearly so), the exact LDL'. Symmetric Gaussian elimination in order: every pivot
    must be >= 0, and a zero pivot must have a zero row (a PSD matrix with Q_kk = 0 has Q_kj = 0;
    that index is then dropped, which leaves the Schur complement unchanged). Done fraction-free
    (Bareiss): the matrix is scaled to integers by its denominators' lcm (a positive factor), and
    each step divides exactly by the previous pivot, so every entry is a scaled Schur-complement
    entry of the same sign and no gcd is ever computed.
    """
    n = len(matrix)
    q = [[fraction(v) for v in row] for row in matrix]
    for i in range(n):
        for j in range(i):
            if q[i][j] != q[j][i]:
                return False, f"not symmetric at ({i}, {j})"
    scale = 1
    for row in q:
        for v in row:
            scale = math.lcm(scale, v.denominator)
    a = [[v.numerator * (scale // v.denominator) for v in row] for row in q]
    if psd_by_cholesky_remainder(a, scale):
        return True, ""
    active = list(range(n))
    previous = 1
    for position, k in enumerate(active):
        pivot = a[k][k]
        later = active[position + 1:]
        if pivot < 0:
            return False, f"pivot {k} is negative ({pivot / (previous * scale):.3g})"
        if pivot == 0:
            nonzero = next((j for j in later if a[k][j] != 0), None)
            if nonzero is not None:
                return False, f"pivot {k} is 0 but its row has the entry {a[k][nonzero] / (previous * scale):.3g}"
            continue
        row = a[k]
        for i in later:
            ai, aik = a[i], row[i]
            for j in later:
                if j >= i:
                    ai[j] = (pivot * ai[j] - aik * row[j]) // previous
        for i in later:
            for j in later:
                if j > i:
                    a[j][i] = a[i][j]
        previous = pivot
    return True, ""


FAST_MIN_SIZE = 8
"""Below this size the exact LDL' is as fast as the Cholesky-remainder proof: it runs directly."""


def psd_by_cholesky_remainder(a: list[list[int]], scale: int) -> bool:
    """True when Q = a / scale (a symmetric integer matrix) is proven PSD as Q = L L' + R.

    L is a floating-point Cholesky factor of Q - delta I (delta half Q's smallest eigenvalue, so
    that R is about delta I), read as the exact dyadic numbers it holds: L = L_int / 2^e with
    |L_int| < 2^52. L L' is formed exactly by splitting L_int into 26-bit halves (three int64
    products, each entry < n 2^52 < 2^63), and R = Q - L L' is computed in integers. R diagonally
    dominant with a nonnegative diagonal is PSD (Gershgorin), so Q is a sum of two PSD matrices.
    False means "not proven this way" (Q singular, nearly so, or too large for int64 sums), never
    "not PSD": the caller then runs the exact LDL'. Exact zero rows are set aside first.
    """
    import numpy as np

    n = len(a)
    if n < FAST_MIN_SIZE or n >= 2000:
        return False
    keep = [i for i in range(n) if a[i][i] != 0 or any(a[i])]
    if any(a[i][i] == 0 for i in keep):
        return False  # a zero diagonal with a nonzero row: the LDL' reports it
    a = [[a[i][j] for j in keep] for i in keep]
    m = len(a)
    q = np.array([[float(Fraction(v, scale)) for v in row] for row in a])
    if not np.all(np.isfinite(q)):
        return False
    lam = float(np.linalg.eigvalsh(q)[0])
    if not lam > 0:
        return False
    try:
        chol = np.linalg.cholesky(q - 0.5 * lam * np.eye(m))
    except np.linalg.LinAlgError:
        return False
    top = float(np.abs(chol).max())
    if not np.isfinite(top) or top == 0:
        return False
    e = 51 - math.frexp(top)[1]  # |chol| * 2^e < 2^51
    l_int = np.rint(np.ldexp(chol, e)).astype(np.int64)
    hi = l_int >> 26
    lo = l_int - (hi << 26)
    hh, hl, ll = hi @ hi.T, hi @ lo.T, lo @ lo.T
    # L L' * 2^(2e) exactly, in Python integers
    prod = (hh.astype(object) * (1 << 52)) + (hl + hl.T).astype(object) * (1 << 26) + ll.astype(object)
    if e >= 0:
        left, right = 1 << (2 * e), scale  # R * scale * 2^(2e) = a * 2^(2e) - prod * scale
    else:
        left, right = 1, scale << (-2 * e)
    for i in range(m):
        row, prow = a[i], prod[i]
        r = [row[j] * left - int(prow[j]) * right for j in range(m)]
        diagonal = r[i]
        if diagonal < 0 or diagonal < sum(abs(v) for v in r) - diagonal:
            return False
    return True


class RationalPolynomial:
    """A polynomial with ``Fraction`` coefficients: ``terms`` maps exponent tuples to nonzero values."""

    __slots__ = ("nvars", "terms")

    def __init__(self, nvars: int, terms: Mapping[tuple[int, ...], Fraction] | None = None) -> None:
        self.nvars = nvars
        self.terms = {e: c for e, c in (terms or {}).items() if c != 0}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], nvars: int) -> RationalPolynomial:
        """From {"exponents": [[...]], "coefficients": [...]} (floats read exactly, or "p/q" strings)."""
        result: dict[tuple[int, ...], Fraction] = {}
        for exps, c in zip(data.get("exponents", []), data.get("coefficients", [])):
            key = tuple(int(e) for e in exps)
            if len(key) != nvars:
                raise CertifyError(f"a monomial has {len(key)} exponents, expected {nvars}")
            result[key] = result.get(key, Fraction(0)) + fraction(c)
        return cls(nvars, result)

    @classmethod
    def from_gram(cls, basis: Sequence[Sequence[int]], gram: Sequence[Sequence[Any]]) -> RationalPolynomial:
        """m' Q m for the monomial vector m of ``basis`` (rows of exponents) and a rational Q."""
        nvars = len(basis[0]) if len(basis) else 0
        terms: dict[tuple[int, ...], Fraction] = {}
        rows = [tuple(int(e) for e in b) for b in basis]
        for i, mi in enumerate(rows):
            for j, mj in enumerate(rows):
                q = fraction(gram[i][j])
                if q:
                    key = tuple(a + b for a, b in zip(mi, mj))
                    terms[key] = terms.get(key, Fraction(0)) + q
        return cls(nvars, terms)

    def to_dict(self) -> dict[str, Any]:
        keys = sorted(self.terms)
        return {"exponents": [list(k) for k in keys], "coefficients": [fraction_text(self.terms[k]) for k in keys]}

    def __add__(self, other: RationalPolynomial) -> RationalPolynomial:
        terms = dict(self.terms)
        for e, c in other.terms.items():
            terms[e] = terms.get(e, Fraction(0)) + c
        return RationalPolynomial(self.nvars, terms)

    def __neg__(self) -> RationalPolynomial:
        return RationalPolynomial(self.nvars, {e: -c for e, c in self.terms.items()})

    def __sub__(self, other: RationalPolynomial) -> RationalPolynomial:
        return self + (-other)

    def __mul__(self, other: RationalPolynomial | Fraction | int) -> RationalPolynomial:
        if not isinstance(other, RationalPolynomial):
            factor = fraction(other)
            return RationalPolynomial(self.nvars, {e: c * factor for e, c in self.terms.items()})
        terms: dict[tuple[int, ...], Fraction] = {}
        for e1, c1 in self.terms.items():
            for e2, c2 in other.terms.items():
                key = tuple(a + b for a, b in zip(e1, e2))
                terms[key] = terms.get(key, Fraction(0)) + c1 * c2
        return RationalPolynomial(self.nvars, terms)

    __rmul__ = __mul__

    def diff(self, index: int) -> RationalPolynomial:
        """d/dx_index."""
        terms: dict[tuple[int, ...], Fraction] = {}
        for e, c in self.terms.items():
            if e[index]:
                key = e[:index] + (e[index] - 1,) + e[index + 1:]
                terms[key] = terms.get(key, Fraction(0)) + c * e[index]
        return RationalPolynomial(self.nvars, terms)

    def is_zero(self) -> bool:
        return not self.terms

    @classmethod
    def sum(cls, items: Iterable[RationalPolynomial], nvars: int) -> RationalPolynomial:
        total = cls(nvars)
        for item in items:
            total = total + item
        return total
