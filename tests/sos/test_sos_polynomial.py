"""Sparse polynomial type: arithmetic, calculus, substitution, evaluation, sympy round trip."""

import numpy as np
import pytest
import sympy

from certify.errors import CertifyError
from certify.sos import Polynomial, SOSProgram
from certify.sos.basis import monomials, newton_basis, sign_symmetry_classes

V = ("x", "y", "z")
X, Y, Z = sympy.symbols("x y z")


def P(expr):
    return Polynomial.from_sympy(expr, [X, Y, Z])


def same(p, expr):
    return sympy.expand(p.to_sympy([X, Y, Z]) - expr) == 0


def test_arithmetic_matches_sympy():
    a, b = X**2 * Y - 3 * Z + 1, (X - Y) ** 2 + Z**3
    pa, pb = P(a), P(b)
    assert same(pa + pb, a + b)
    assert same(pa - pb, a - b)
    assert same(pa * pb, sympy.expand(a * b))
    assert same(pa**3, sympy.expand(a**3))
    assert same(2 - pa / 4, 2 - a / 4)
    assert same(pa * 0, sympy.Integer(0))
    assert (pa - pa).nterms == 0


def test_diff_gradient_subs_evaluate():
    a = X**3 * Y + 2 * X * Z**2 - Y
    pa = P(a)
    assert same(pa.diff("x"), sympy.diff(a, X))
    grad = pa.gradient()
    assert all(same(g, sympy.diff(a, s)) for g, s in zip(grad, (X, Y, Z)))
    x, y, z = Polynomial.variables_of(V)
    sub = pa.subs({"x": y + 1, "z": 2.0})
    assert same(sub, sympy.expand(a.subs({X: Y + 1, Z: 2})))
    pts = np.random.default_rng(0).normal(size=(50, 3))
    f = sympy.lambdify((X, Y, Z), a)
    assert np.allclose(pa.evaluate(pts), f(*pts.T))
    assert pa.evaluate(pts[0]) == pytest.approx(f(*pts[0]))
    assert pa.degree == 4


def test_subs_into_other_variables():
    p = P(X**2 + Y * Z)
    u, v = Polynomial.variables_of(("u", "v"))
    q = p.subs({"x": u + v, "y": u, "z": v})
    assert q.variables == ("u", "v")
    U, W = sympy.symbols("u v")
    assert sympy.expand(q.to_sympy([U, W]) - ((U + W) ** 2 + U * W)) == 0


def test_decision_rules_and_errors():
    prog = SOSProgram(("x", "y"))
    x, y = Polynomial.variables_of(("x", "y"))
    c = prog.free_poly(2)
    t = prog.scalar("t")
    th = prog.parameter("theta", 1.0)
    (c * (x + y) + t * x).nterms  # data x decision is fine
    th * c  # parameter x decision is fine (DPP)
    with pytest.raises(CertifyError, match="decision x decision"):
        c * t
    with pytest.raises(CertifyError, match="not affine"):
        c**2
    with pytest.raises(CertifyError, match="parameter"):
        th * th
    with pytest.raises(CertifyError, match="decision-variable"):
        c.evaluate(np.zeros((1, 2)))
    with pytest.raises(CertifyError, match="different variables"):
        x + Polynomial.variable("x", ("x",))
    other = SOSProgram(("x", "y")).free_poly(1)
    with pytest.raises(CertifyError, match="two different SOS programs"):
        c + other


def test_sympy_rejects_non_polynomial():
    with pytest.raises(CertifyError):
        Polynomial.from_sympy(sympy.sin(X), [X])


def test_newton_basis_and_symmetry():
    motzkin = np.array([[4, 2], [2, 4], [2, 2], [0, 0]])
    basis = newton_basis(motzkin)
    assert sorted(map(tuple, basis.tolist())) == [(0, 0), (1, 1), (1, 2), (2, 1)]
    quartic = np.array([[4, 0], [2, 2], [0, 4]])
    b = newton_basis(quartic)
    assert sorted(map(tuple, b.tolist())) == [(0, 2), (1, 1), (2, 0)]
    classes = sign_symmetry_classes(quartic, b)
    assert sorted(len(c) for c in classes) == [1, 2]
    assert monomials(3, 2).shape == (10, 3)


def test_dict_round_trip_and_decision_substitution():
    p = P(X**3 - 2 * X * Y + 0.5)
    assert same(Polynomial.from_dict(p.to_dict()), X**3 - 2 * X * Y + 0.5)
    prog = SOSProgram(V)
    c = prog.free_poly(2)
    x, y, z = Polynomial.variables_of(V)
    shifted = c.subs({"x": x + 1})  # decision coefficients survive a data substitution
    assert shifted.has_decision and shifted.degree == 2


def test_single_sort_canonicalisation_equals_the_general_path():
    from certify.sos import polynomial as poly_module

    rng = np.random.default_rng(7)
    for _ in range(200):
        m = int(rng.integers(1, 60))
        exps = rng.integers(0, 4, size=(m, 3))
        params = rng.integers(0, 3, size=m)
        dvars = rng.integers(0, 5, size=m)
        values = rng.choice([0.0, 1.0, -1.0, 0.5], size=m)
        fast = poly_module._canonicalize_by_key(exps[values != 0], params[values != 0], dvars[values != 0], values[values != 0]) \
            if np.any(values) else None
        general = poly_module._canonicalize(exps, params, dvars, values)
        if fast is None:
            assert general[4].size == 0 or not np.any(values)
            continue
        for a, b in zip(fast, general):
            assert np.array_equal(a, b)


def test_numeric_subs_matches_the_general_substitution():
    # numbers only take a one-canonicalisation path; the general path multiplies monomial images
    names = ("x", "y")
    prog = SOSProgram(names)
    s, _ = prog.sos_poly(4)
    px, py = Polynomial.variables_of(names)
    p = s * (px**2 - 3 * py) + px**3 * py - 2.0
    fast = p.subs({"x": 0.5, "y": -2.0})
    general = p.subs({"x": Polynomial.constant(0.5, names), "y": Polynomial.constant(-2.0, names)})
    z = np.random.default_rng(3).normal(size=prog.num_decision_variables)
    assert fast.variables == general.variables == names
    assert np.array_equal(fast.exponents, general.exponents)
    assert np.allclose(fast.numeric(z).coefficients, general.numeric(z).coefficients, rtol=1e-14, atol=1e-14)
    assert np.allclose(p.subs({"y": 3.0}).numeric(z).evaluate(np.array([[0.7, 0.0]])),
                       p.numeric(z).evaluate(np.array([[0.7, 3.0]])))


def test_numeric_values_sum_each_monomials_entries_and_stay_canonical():
    """p.numeric(z, theta) (a run-sum over the sorted entries, no re-sort): every coefficient is the hand sum
    of value * z_var * theta_param over that monomial's entries, zero sums are gone, monomials stay in
    increasing key order (lexicographic on the reversed exponent row) with one entry each."""
    rng = np.random.default_rng(11)
    for _ in range(200):
        names = ("x", "y")
        prog = SOSProgram(names)
        s, _ = prog.sos_poly(int(rng.integers(0, 3)) * 2)
        th = prog.parameter("th", 1.0)
        q = Polynomial.from_terms(rng.integers(0, 3, size=(3, 2)), rng.normal(size=3), names)
        p = s * q + th * q
        z = rng.choice([0.0, 1.0, -1.0, 0.25], size=prog.num_decision_variables)
        theta = np.array([rng.choice([0.0, 2.0])])
        want: dict = {}
        for row, par, var, val in zip(*p.entries()):
            zv = 1.0 if var == 0 else z[var - 1]
            tv = 1.0 if par == 0 else theta[par - 1]
            key = tuple(int(e) for e in p.exponents[row])
            want[key] = want.get(key, 0.0) + val * zv * tv
        got = p.numeric(z, theta)
        got_terms = {tuple(int(e) for e in ex): c for ex, c in zip(got.exponents, got.coefficients)}
        assert got_terms.keys() == {k for k, c in want.items() if c != 0.0}
        assert all(abs(got_terms[k] - want[k]) <= 1e-12 * max(1.0, abs(want[k])) for k in got_terms)
        rev = [tuple(e[::-1]) for e in got.exponents.tolist()]
        assert rev == sorted(set(rev)) and np.array_equal(got._r, np.arange(got.nterms)) and np.all(got._c != 0)
        exps, coefficients = p.numeric_terms(z, theta)  # the certificate's arrays: the same hand sums, no Polynomial
        assert exps.shape == (len(want_nz := {k for k, c in want.items() if c != 0.0}), 2) and coefficients.dtype == float
        terms = {tuple(int(e) for e in ex): c for ex, c in zip(exps, coefficients)}
        assert terms.keys() == want_nz and all(abs(terms[k] - want[k]) <= 1e-12 * max(1.0, abs(want[k])) for k in terms)
