"""The circle-criterion pieces of certify/synthesis/sector_lmi.py against hand computations.

Hand truths: the decomposition of a written-out q; for q = [-w1 + w2, -w1 - w2 - (e^w2 - 1)] the hand certificate
V = |w|^2 (P = I) with tau = 2 (then P B + tau l / 2 = 0, so N's p row vanishes) has the w block
-(A + A') - eps I = (2 - eps) I, so it is proved for eps < 2 and not for eps = 2; the sine's secant range against
a dense grid; and a system with two stable equilibria (no global certificate can exist) gets none.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import sympy

from certify.analysis.enclosure import Enclosure
from certify.synthesis.sector_lmi import SectorTerm, circle_form, circle_lmi, proved, sector_of

E1, E2 = sympy.symbols("eta1 eta2", real=True)


def test_circle_form_groups_terms_and_keeps_exact_numbers():
    q = [-2 * E1 + E2 + sympy.cos(E1 - E2) / 2,
         -E1 - 2 * E2 - sympy.cos(E1 - E2) / 2 + 3 * (sympy.exp(-E2 + 1) - 1) + sympy.Rational(1, 3)]
    A, terms = circle_form(q, (E1, E2))
    assert A == sympy.Matrix([[-2, 1], [-1, -2]])
    by_kind = {t.kind: t for t in terms}
    assert len(terms) == 2
    assert by_kind["sin"].l == (1, -1) and by_kind["sin"].b == sympy.pi / 2  # cos u = sin(u + pi/2)
    assert by_kind["sin"].B == (sympy.Rational(1, 2), sympy.Rational(-1, 2))  # one term, both rows
    assert by_kind["exp"].l == (0, -1) and by_kind["exp"].b == 1 and by_kind["exp"].B == (0, 3)


def test_circle_form_refuses_other_forms_and_irrational_gains():
    assert circle_form([-E1 + E2, -E2 + E1 * sympy.sin(E2)], (E1, E2)) is None  # a product with a state
    assert circle_form([-E1 + E2, -E2 + sympy.sin(E1 * E2)], (E1, E2)) is None  # a nonlinear argument
    assert circle_form([-E1 + E2, -E2 + sympy.pi * sympy.sin(E1)], (E1, E2)) is None  # no exact rational LDL'
    assert circle_form([-sympy.pi * E1 + E2, -E2 + sympy.sin(E1)], (E1, E2)) is None
    assert circle_form([-E1 + E2, -E2 + sympy.sin(sympy.pi * E1)], (E1, E2)) is None
    A, (term,) = circle_form([-E1 + E2, -E2 + sympy.Float(0.5) * sympy.sin(E1)], (E1, E2))
    assert term.B == (0, sympy.Rational(1, 2))  # a float is the exact binary number it holds


def _exp_damping():
    A = sympy.Matrix([[-1, 1], [-1, -1]])
    return A, [SectorTerm("exp", (sympy.Integer(0), sympy.Integer(1)), sympy.Integer(0),
                          (sympy.Integer(0), sympy.Integer(-1)))], [(0.0, None)]


def test_the_hand_certificate_of_the_exp_damping_is_proved_exactly_up_to_its_rate():
    A, terms, sectors = _exp_damping()
    P = sympy.eye(2)
    assert proved(A, terms, sectors, P, [sympy.Integer(2)], sympy.Rational(199, 100))[0]
    assert not proved(A, terms, sectors, P, [sympy.Integer(2)], sympy.Integer(2))[0]  # N's w block is 0
    ok, why = proved(A, terms, sectors, P, [sympy.Integer(1)], sympy.Integer(1))
    assert not ok and "not exactly 0" in why  # P B + tau l / 2 = (0, -1/2) != 0


def test_the_lmi_finds_the_best_global_rate_of_the_exp_damping():
    """The secant of e^ reaches 0, where the flow is A w (eigenvalues -1 +- i): no rate above 2 (by hand)."""
    A, terms, sectors = _exp_damping()
    P, tau, eps, alpha1, alpha2 = circle_lmi(A, terms, sectors)
    assert proved(A, terms, sectors, P, tau, eps)[0]
    assert 0 < alpha1 and 1.98 <= float(eps / alpha2) <= 2.0


def test_the_sine_sector_about_a_box_contains_and_nearly_equals_the_true_secant_range():
    term = SectorTerm("sin", (sympy.Integer(1), sympy.Integer(0)), sympy.Integer(-1), (sympy.Integer(0), sympy.Integer(1)))
    box = Enclosure((Fraction(3, 10), Fraction(-2)), Fraction(1, 10**6))
    lower, upper = sector_of(term, box)
    d = np.linspace(-400, 400, 4_000_001)
    d = d[d != 0]
    for centre in (0.3 - 1e-6 - 1, 0.3 - 1, 0.3 + 1e-6 - 1):
        secant = (np.sin(centre + d) - math.sin(centre)) / d
        assert lower <= secant.min() and secant.max() <= upper
    secant = (np.sin(0.3 - 1 + d) - math.sin(0.3 - 1)) / d
    assert secant.min() - lower < 0.01 and upper - secant.max() < 0.01


def test_two_stable_equilibria_get_no_circle_certificate():
    """eta1' = -eta1 + eta2, eta2' = -eta2 + 2 sin(eta1): on eta1 = eta2 = e, -e + 2 sin e = 0 has the roots 0 and
    +-1.8955; the Jacobian at +-1.8955 ([[-1, 1], [2 cos e, -1]], 2 cos e = -0.638) is Hurwitz: two attractors, so
    no global certificate exists, and the LMI must be infeasible."""
    A, terms = circle_form([-E1 + E2, -E2 + 2 * sympy.sin(E1)], (E1, E2))
    root = 1.895494267
    assert abs(-root + 2 * math.sin(root)) < 1e-8 and np.max(np.linalg.eigvals([[-1, 1], [2 * math.cos(root), -1]]).real) < 0
    box = Enclosure((Fraction(root), Fraction(root)), Fraction(1, 10**9))
    assert circle_lmi(A, terms, [sector_of(t, box) for t in terms]) is None


def test_a_finite_sector_certificate_holds_exactly_on_the_hand_interval_of_tau():
    """A = [[-1, 1], [-1, -2]], B = (0, 1), l = (1, 0), sector [-1, 1], P = I, eps = 1 (by hand):
    N = [[1 - tau, 0, 0], [0, 3, -1], [0, -1, tau]] is positive definite iff 1/3 < tau < 1."""
    A = sympy.Matrix([[-1, 1], [-1, -2]])
    terms = [SectorTerm("sin", (sympy.Integer(1), sympy.Integer(0)), sympy.Integer(-1),
                        (sympy.Integer(0), sympy.Integer(1)))]
    sectors = [(-1.0, 1.0)]
    for tau, expected in ((sympy.Rational(1, 2), True), (sympy.Rational(9, 10), True), (sympy.Rational(1, 3), False),
                          (sympy.Integer(1), False), (sympy.Rational(1, 4), False)):
        assert proved(A, terms, sectors, sympy.eye(2), [tau], sympy.Integer(1))[0] is expected
