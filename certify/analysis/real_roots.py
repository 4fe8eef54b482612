"""Exact count of the real solutions of a polynomial system q(eta) = 0 (rational arithmetic throughout).

Used to prove that a list of real roots is complete: when disjoint boxes, each proved by the Krawczyk
test to hold exactly one real zero (certify.analysis.enclosure), are as many as the exact count of
distinct real zeros, every real zero lies in one of them, and no root was lost to a floating-point
decision "real or complex".

* One unknown: the Sturm count of the square-free part of q's numerator (sympy's ``count_roots``).
* Several unknowns: Hermite's quadratic form. For a zero-dimensional ideal I = <q_1, ..., q_n> with
  quotient algebra A = Q[eta]/I (finite dimension d, the normal set of a Groebner basis as its basis
  b_1..b_d), the symmetric matrix H_ij = Tr(M_{b_i b_j}) (M_f the matrix of multiplication by f on A)
  has rank = the number of distinct complex zeros and signature = the number of distinct real zeros
  (Hermite 1856; Pedersen, Roy and Szpirglas 1993; Basu, Pollack and Roy, "Algorithms in Real
  Algebraic Geometry", Thm. 4.102). H has rational entries; its signature is found by an exact
  symmetric (congruence) elimination, so the count is a proof, not a numerical estimate.

Floats in q are read as the exact binary rationals they are (as the interval evaluation reads them).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from fractions import Fraction
from itertools import product
from collections.abc import Sequence

import sympy

TIME_LIMIT = 20.0
"""Seconds for the Groebner basis and the Hermite form together (main thread only)."""
MAX_DIMENSION = 60
"""Largest quotient dimension d for which the d x d Hermite form is built (d^4 rational products)."""


@dataclass(frozen=True)
class RealRootCount:
    """Distinct zeros of q: ``real`` real ones, ``complex`` in all (real included), by ``method``."""

    real: int
    complex: int
    method: str  # "sturm" or "hermite"
    dimension: int  # d = dim Q[eta]/I (with multiplicity); the degree for one unknown

    def to_dict(self) -> dict:
        """The JSON form stored in the proof (re-computed by ``certify check``)."""
        return {"real": self.real, "complex": self.complex, "method": self.method, "dimension": self.dimension}


def exact_rational(expr: sympy.Expr) -> sympy.Expr:
    """expr with every Float replaced by the exact rational it holds."""
    return expr.xreplace({f: sympy.Rational(f) for f in expr.atoms(sympy.Float)})


def real_root_count(q: Sequence[sympy.Expr], eta: Sequence[sympy.Symbol]) -> RealRootCount | None:
    """The exact number of distinct real zeros of the polynomial system q = 0 (module docstring).

    None when q is not polynomial in eta, the zero set is not finite (not zero-dimensional), or the
    computation exceeds TIME_LIMIT or MAX_DIMENSION: no count is claimed then.
    """
    from certify.analysis.symbolic import _SimplifyTimeout, _time_limit

    eta = list(eta)
    if len(q) != len(eta) or not eta:
        return None
    try:
        polys = [sympy.Poly(exact_rational(sympy.expand(e)), *eta, domain="QQ") for e in q]
    except (sympy.PolynomialError, sympy.CoercionFailed, ValueError, TypeError):
        return None
    try:
        with _time_limit(TIME_LIMIT):
            if len(eta) == 1:
                return _sturm_count(polys[0])
            return _hermite_count(polys, eta)
    except (_SimplifyTimeout, sympy.PolynomialError, NotImplementedError, ValueError):
        return None


def _sturm_count(p: sympy.Poly) -> RealRootCount | None:
    """One unknown: the Sturm count of p's square-free part (distinct real roots), exact over Q."""
    if p.is_zero:
        return None
    if p.degree() <= 0:
        return RealRootCount(0, 0, "sturm", 0)
    square_free = p.sqf_part()
    return RealRootCount(int(square_free.count_roots()), int(square_free.degree()), "sturm", int(p.degree()))


def _hermite_count(polys: list[sympy.Poly], eta: list[sympy.Symbol]) -> RealRootCount | None:
    """Several unknowns: rank and signature of Hermite's trace form on Q[eta]/I (module docstring)."""
    quotient = _quotient(tuple(polys), tuple(eta))
    if quotient is None:
        return None
    basis, multiply = quotient
    if not basis:
        return RealRootCount(0, 0, "hermite", 0)
    H = _trace_form(_basis_matrices(basis, multiply))
    positive, negative = _inertia(H)
    return RealRootCount(positive - negative, positive + negative, "hermite", len(basis))


def numerical_zeros(q: Sequence[sympy.Expr], eta: Sequence[sympy.Symbol]) -> list[tuple[complex, ...]] | None:
    """Every complex zero of q = 0 (several unknowns), in floating point, from the quotient algebra.

    Stickelberger's theorem: the row vector e = (b_1(z), ..., b_d(z)) of each zero z is a left eigenvector of
    every multiplication matrix, e M_f = f(z) e; the eigenvectors of a generic combination f = sum r_v eta_v
    (fixed seed, so reruns agree) therefore list all zeros, and eta_v(z) = (e M_{eta_v})_1 / e_1 (b_1 = 1).
    Unlike ``sympy.solve`` (which returned 2 of the 15 zeros of a^5 + b^5 = a b + 1, a^3 = b^2 + 2, and none
    of a system of three cubics with 27), this misses none; it is only an estimate, so each real zero must
    still be enclosed (Krawczyk) and the list checked against ``real_root_count``. None when the zeros are
    not finitely many, on the limits of ``real_root_count``, or for one unknown.
    """
    import numpy as np
    from certify.analysis.symbolic import _SimplifyTimeout, _time_limit

    eta = list(eta)
    if len(eta) < 2 or len(q) != len(eta):
        return None
    try:
        polys = tuple(sympy.Poly(exact_rational(sympy.expand(e)), *eta, domain="QQ") for e in q)
        with _time_limit(TIME_LIMIT):
            quotient = _quotient(polys, tuple(eta))
    except (_SimplifyTimeout, sympy.PolynomialError, sympy.CoercionFailed, NotImplementedError, ValueError,
            TypeError):
        return None
    if quotient is None:
        return None
    basis, multiply = quotient
    if not basis:
        return []
    matrices = [np.array([[float(v) for v in row] for row in M]) for M in multiply]
    weights = np.random.default_rng(0).uniform(0.5, 1.5, len(eta))
    generic = sum(w * M for w, M in zip(weights, matrices))
    _, vectors = np.linalg.eig(generic.T)
    zeros = []
    for e in vectors.T:
        if abs(e[0]) < 1e-8 * np.abs(e).max():
            return None  # a degenerate eigenvector (a multiple zero): no reliable list
        zeros.append(tuple(complex((e @ M)[0] / e[0]) for M in matrices))
    return zeros


@lru_cache(maxsize=32)
def _quotient(polys: tuple, eta: tuple):
    """(normal set, multiplication matrices by each eta_v) of Q[eta]/<polys>; ([], []) when 1 is in the ideal;
    None when it is not zero-dimensional or larger than MAX_DIMENSION. Cached: the count and the zeros of the
    same system share one Groebner basis."""
    G = sympy.groebner([p.as_expr() for p in polys], *eta, order="grevlex", domain="QQ")
    if G.exprs == [1] or G.exprs == [sympy.Integer(1)]:
        return [], []
    if not G.is_zero_dimensional:
        return None
    basis = _normal_set(G, list(eta))
    if len(basis) > MAX_DIMENSION:
        return None
    index = {m: i for i, m in enumerate(basis)}
    return basis, [_multiplication_matrix(G, list(eta), basis, index, v) for v in range(len(eta))]


def _normal_set(G, eta) -> list[tuple[int, ...]]:
    """The monomials divisible by no leading monomial of G (grevlex), 1 first, in increasing degree."""
    leading = [sympy.Poly(g, *eta).monoms(order="grevlex")[0] for g in G.exprs]
    n = len(eta)
    bounds = [min(m[v] for m in leading if all(m[w] == 0 for w in range(n) if w != v)) for v in range(n)]
    standard = [e for e in product(*(range(b) for b in bounds))
                if not any(all(e[v] >= m[v] for v in range(n)) for m in leading)]
    return sorted(standard, key=lambda e: (sum(e), e))


def _multiplication_matrix(G, eta, basis, index, v) -> list[list[Fraction]]:
    """M[i][j]: coefficient of b_i in the normal form of eta_v * b_j (column j is eta_v b_j)."""
    d = len(basis)
    M = [[Fraction(0)] * d for _ in range(d)]
    for j, b in enumerate(basis):
        shifted = tuple(e + (1 if w == v else 0) for w, e in enumerate(b))
        if shifted in index:
            M[index[shifted]][j] = Fraction(1)
            continue
        monomial = sympy.Mul(*(s**e for s, e in zip(eta, shifted)))
        _, remainder = G.reduce(monomial)
        for exponents, coefficient in sympy.Poly(remainder, *eta, domain="QQ").terms():
            if exponents not in index:
                raise ValueError("a normal form left the normal set (not a Groebner basis)")
            M[index[exponents]][j] = Fraction(int(coefficient.numerator), int(coefficient.denominator))
    return M


def _basis_matrices(basis, multiply) -> list[list[list[Fraction]]]:
    """M_{b} for every normal-set monomial b, each one multiplication matrix times an earlier one."""
    d = len(basis)
    identity = [[Fraction(int(i == j)) for j in range(d)] for i in range(d)]
    found = {basis[0]: identity}
    for b in basis[1:]:
        v = next(w for w, e in enumerate(b) if e > 0)
        lower = tuple(e - (1 if w == v else 0) for w, e in enumerate(b))
        found[b] = _product(multiply[v], found[lower])  # the normal set is closed under division
    return [found[b] for b in basis]


def _product(A, B) -> list[list[Fraction]]:
    columns = list(zip(*B))
    return [[sum((a * c for a, c in zip(row, col) if a and c), Fraction(0)) for col in columns] for row in A]


def _trace_form(matrices) -> list[list[Fraction]]:
    """H_ij = Tr(M_{b_i} M_{b_j}) = Tr(M_{b_i b_j}) (multiplication matrices commute and compose)."""
    d = len(matrices)
    transposed = [list(zip(*M)) for M in matrices]
    H = [[Fraction(0)] * d for _ in range(d)]
    for i in range(d):
        for j in range(i, d):
            total = sum((a * b for row, col in zip(matrices[i], transposed[j]) for a, b in zip(row, col) if a and b),
                        Fraction(0))
            H[i][j] = H[j][i] = total
    return H


def _inertia(H) -> tuple[int, int]:
    """(positive, negative) eigenvalue counts of a rational symmetric matrix, by exact congruence.

    Symmetric elimination: a nonzero diagonal pivot eliminates its row and column; when every remaining
    diagonal entry is 0 but an off-diagonal a_ij is not, adding row/column j to row/column i makes the
    diagonal 2 a_ij != 0 (a congruence, so the inertia is unchanged: Sylvester's law of inertia).
    """
    A = [row[:] for row in H]
    positive = negative = 0
    active = list(range(len(A)))
    while active:
        pivot = next((k for k in active if A[k][k] != 0), None)
        if pivot is None:
            pair = next(((i, j) for i in active for j in active if A[i][j] != 0), None)
            if pair is None:
                break  # the rest is the zero matrix
            i, j = pair
            for k in active:
                A[i][k] += A[j][k]
            for k in active:
                A[k][i] += A[k][j]
            pivot = i
        p = A[pivot][pivot]
        positive, negative = positive + (p > 0), negative + (p < 0)
        active.remove(pivot)
        row = {k: A[pivot][k] for k in active if A[pivot][k] != 0}
        for i, a in row.items():
            factor = a / p
            for k, b in row.items():
                A[i][k] -= factor * b
    return positive, negative
