"""The fast build paths of certify.sos equal the general ones (issue 17: build / solve on large programs).

* ``Polynomial.from_sympy`` reads an already expanded sum term by term; the result must be the one of
  sympy's own ``Poly`` (an independent reading of the same expression), and anything not expanded
  (a product of sums, a power of a sum, a radical, another symbol) must take the general path.
* the diagonal pruning of the Newton basis is vectorised; it must keep exactly the monomials the
  rule (Löfberg 2009) keeps, here re-implemented by hand with Python sets.
"""

import itertools

import numpy as np
import pytest
import sympy

from certify.errors import CertifyError
from certify.sos import Polynomial
from certify.sos.basis import newton_basis
from certify.sos.polynomial import _expanded_terms

X, Y, Z = sympy.symbols("x y z")


def _by_poly(expr, syms):
    """{exponent tuple: float} from sympy.Poly (independent of certify's reader)."""
    poly = sympy.Poly(expr, *syms)
    return {m: float(c) for m, c in poly.terms() if c != 0}


def _by_certify(expr, syms):
    p = Polynomial.from_sympy(expr, syms)
    return {tuple(int(a) for a in e): float(c) for e, c in zip(p.exponents, p.coefficients)}


@pytest.mark.parametrize("seed", range(5))
def test_expanded_sums_read_term_by_term_equal_sympy_poly(seed):
    rng = np.random.default_rng(seed)
    terms = [sympy.Float(rng.normal()) * X**int(a) * Y**int(b) * Z**int(c)
             for a, b, c in rng.integers(0, 5, size=(30, 3))]
    expr = sympy.Add(*terms) + sympy.Rational(3, 7) - 2 * X * Y
    assert _expanded_terms(expr, [X, Y, Z]) is not None  # the fast path ran
    got, want = _by_certify(expr, [X, Y, Z]), _by_poly(expr, [X, Y, Z])
    assert got.keys() == want.keys()
    assert all(abs(got[k] - want[k]) <= 1e-12 * max(1.0, abs(want[k])) for k in want)


@pytest.mark.parametrize("expr", [(X + Y) ** 2, X * (X + 1) - Y, (1 + X**2 + Y**2) ** 3 + 0.5 * X])
def test_unexpanded_input_takes_the_general_path_with_the_same_result(expr):
    assert _expanded_terms(expr, [X, Y]) is None
    got, want = _by_certify(expr, [X, Y]), _by_poly(expr, [X, Y])
    assert got.keys() == want.keys()
    assert all(abs(got[k] - want[k]) <= 1e-12 * max(1.0, abs(want[k])) for k in want)


@pytest.mark.parametrize("expr", [sympy.sqrt(X) + 1, X / Y, sympy.sqrt(2) * X, X + Z, sympy.sin(X)])
def test_non_polynomial_or_foreign_symbols_are_not_read_by_the_fast_path(expr):
    assert _expanded_terms(expr, [X, Y]) is None


def test_numbers_and_zero():
    assert _by_certify(sympy.Float(2.5), [X, Y]) == {(0, 0): 2.5}
    assert Polynomial.from_sympy(sympy.Integer(0), [X, Y]).nterms == 0
    assert Polynomial.from_sympy(X - X, [X, Y]).nterms == 0
    with pytest.raises(CertifyError):
        Polynomial.from_sympy(sympy.sin(X) + X, [X])


def _pruned_by_hand(basis, support):
    """Löfberg's diagonal-inconsistency rule to a fixed point, with Python sets."""
    sup = {tuple(r) for r in support}
    rows = [tuple(r) for r in basis]
    while True:
        cross = {tuple(a + b for a, b in zip(rows[i], rows[j]))
                 for i, j in itertools.combinations(range(len(rows)), 2)}
        keep = [r for r in rows if tuple(2 * a for a in r) in sup or tuple(2 * a for a in r) in cross]
        if len(keep) == len(rows):
            return keep
        rows = keep


@pytest.mark.parametrize("seed", range(6))
def test_vectorised_diagonal_pruning_equals_the_rule(seed):
    rng = np.random.default_rng(seed)
    support = np.unique(rng.integers(0, 7, size=(25, 3)), axis=0)
    support = support[support.sum(axis=1) <= 8]
    full = newton_basis(support, diagonal_pruning=False)
    pruned = newton_basis(support)
    assert sorted(tuple(int(a) for a in r) for r in pruned) == sorted(_pruned_by_hand(full.tolist(), support.tolist()))


def test_pruning_drops_the_diagonally_inconsistent_monomial():
    # x^4 y^2 + x^2 y^4 + 1 (Motzkin without the cross term): the basis monomial x y has square
    # x^2 y^2, not in the support, and x y is the only way to reach it from {1, x y, x^2 y, x y^2}
    # except 1 * x^2 y^2 (not in the basis): so x y goes
    support = np.array([[4, 2], [2, 4], [0, 0]])
    pruned = {tuple(int(a) for a in r) for r in newton_basis(support)}
    assert (1, 1) not in pruned
    assert {(2, 1), (1, 2), (0, 0)} <= pruned


def _random_program_polynomial(seed):
    """A polynomial with numeric, decision and parameter coefficients (entries in every combination)."""
    from certify.sos import SOSProgram

    rng = np.random.default_rng(seed)
    names = ("x", "y", "z")
    prog = SOSProgram(names)
    theta = prog.parameter("theta", 1.0)
    free = prog.free_poly(3)
    data = Polynomial.from_terms(rng.integers(0, 4, size=(12, 3)), rng.normal(size=12), names)
    return free * data + theta * data + data * data, names


@pytest.mark.parametrize("seed", range(4))
def test_derivative_without_resorting_equals_the_canonicalised_one(seed):
    p, names = _random_program_polynomial(seed)
    for var in names:
        fast = p.diff(var)
        i = names.index(var)
        a = p.exponents[p._r, i]  # the derivative entry by entry, canonicalised from scratch
        keep = a > 0
        exps = p.exponents[p._r[keep]].copy()
        exps[:, i] -= 1
        slow = Polynomial._from_entries(names, exps, p._p[keep], p._v[keep], p._c[keep] * a[keep], p._owner)
        for got, want in zip((fast.exponents, fast._r, fast._p, fast._v, fast._c),
                             (slow.exponents, slow._r, slow._p, slow._v, slow._c)):
            assert np.array_equal(got, want)
        assert fast._owner is slow._owner


def test_constants_and_variables_are_canonical():
    names = ("x", "y")
    assert Polynomial.constant(0.0, names).nterms == 0
    c = Polynomial.constant(2.5, names)
    assert c.exponents.tolist() == [[0, 0]] and c.coefficients.tolist() == [2.5]
    y = Polynomial.variable("y", names)
    assert y.exponents.tolist() == [[0, 1]] and y.coefficients.tolist() == [1.0]
    assert ((c + y) - y - c).nterms == 0
    assert (y * y).diff("y").diff("y").coefficients.tolist() == [2.0]


def test_newton_basis_of_known_polynomials():
    # Motzkin's polynomial x^4 y^2 + x^2 y^4 - 3 x^2 y^2 + 1: half its Newton polytope is the triangle
    # conv{(0,0), (2,1), (1,2)}, whose lattice points are 1, x y, x^2 y, x y^2 (hand count)
    motzkin = np.array([[4, 2], [2, 4], [2, 2], [0, 0]])
    assert {tuple(int(a) for a in r) for r in newton_basis(motzkin)} == {(0, 0), (1, 1), (2, 1), (1, 2)}
    # (1 + x^2 + y^2)^2: support 1, x^2, y^2, x^4, y^4, x^2 y^2; half its Newton polytope is the simplex
    # conv{(0,0), (2,0), (0,2)}: every monomial of degree <= 2, each square in the support (none pruned)
    square = np.array([[0, 0], [2, 0], [0, 2], [4, 0], [0, 4], [2, 2]])
    assert {tuple(int(a) for a in r) for r in newton_basis(square)} == {(0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2)}


@pytest.mark.parametrize("expr", [X + Y * (X**2 - 1), (X + Y) ** 3 - sympy.Rational(1, 3) * X * (Y - 2) ** 2,
                                  sympy.Rational(2, 7) * (1 + X**2 + Y**2) ** 3 + 0.5 * X, (X - Y) * (X + Y) - X**2 + Y**2])
def test_products_of_sums_are_multiplied_out_exactly_as_sympy_expands_them(expr):
    """The middle reader (no sympy expand): every coefficient equals the float of sympy.Poly's exact one,
    cancelled terms vanish."""
    from certify.sos.sympy_terms import product_terms

    assert _expanded_terms(expr, [X, Y]) is None and product_terms(expr, [X, Y]) is not None
    got = _by_certify(expr, [X, Y])
    want = {m: float(c) for m, c in sympy.Poly(expr, X, Y).terms() if c != 0}
    assert got == want  # bit for bit: Integer and Rational products are exact, then rounded once


@pytest.mark.parametrize("expr", [X * sympy.sqrt(Y + 1), (X + 1) ** -1 * X, sympy.sin(X) * (X + 1), (X + Z) * Y])
def test_the_product_reader_refuses_what_is_not_a_polynomial_in_the_variables(expr):
    from certify.sos.sympy_terms import product_terms

    assert product_terms(expr, [X, Y]) is None


def test_rational_coefficients_convert_as_sympy_converts_them():
    from certify.sos.sympy_terms import number_to_float

    for c in (sympy.Rational(1, 3), sympy.Rational(-22, 7), sympy.Integer(10) ** 30 + 1, sympy.Rational(10**400, 3)):
        assert number_to_float(c) == float(c)  # p / q overflows for the last: sympy's own conversion then


@pytest.mark.parametrize("seed", range(20))
def test_sign_symmetries_are_the_null_space_of_the_support_mod_2(seed):
    """_gf2_nullspace (bit-mask elimination) against brute force over every s in GF(2)^n: its rows are
    independent, solve a s = 0 (mod 2), and span all 2^k solutions."""
    from certify.sos.basis import _gf2_nullspace

    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 8))
    a = rng.integers(0, 5, size=(int(rng.integers(0, 9)), n))
    basis = _gf2_nullspace(a % 2, n)
    solutions = {s for s in itertools.product((0, 1), repeat=n) if not np.any((a @ np.array(s)) % 2)}
    spanned = {tuple(np.array(c) @ basis % 2) if basis.shape[0] else (0,) * n
               for c in itertools.product((0, 1), repeat=basis.shape[0])}
    assert spanned == solutions and len(spanned) == 2 ** basis.shape[0]


def _gf2_rank(rows) -> int:
    """Rank over GF(2) of 0/1 rows, by elimination on a list of Python sets of column indices."""
    rows, rank = [frozenset(np.flatnonzero(np.asarray(r) % 2).tolist()) for r in rows], 0
    while rows:
        pivot = rows.pop()
        if pivot:
            rank += 1
            c = min(pivot)
            rows = [r ^ pivot if c in r else r for r in rows]
    return rank


def test_sign_symmetries_beyond_62_variables_use_the_row_by_row_masks():
    from certify.sos.basis import _gf2_nullspace

    a = np.random.default_rng(3).integers(0, 3, size=(12, 70))
    basis = _gf2_nullspace(a % 2, 70)
    assert basis.shape == (70 - _gf2_rank(a), 70) and _gf2_rank(basis) == basis.shape[0]
    assert not np.any((a % 2) @ basis.T % 2)
