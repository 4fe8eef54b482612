"""Krawczyk enclosures of equilibria and interval Routh-Hurwitz counts (issue 14, items 1 and 2).

Hand truths: x^2 - 2 has the one zero sqrt(2) = 1.41421356237309504880... near 1.4; sin(x) has pi near 3;
x - cos(x) has the Dottie number 0.73908513321516064165531208767387340401...; x^2 - 1/4 has two zeros
+-1/2, so no box around 0 of radius 1 can hold exactly one. Eigenvalues: [[1, 0], [0, -1]] a saddle (one
with Re > 0), [[1/5, 1], [-1, 1/5]] 1/5 +- i (two), -I none, the companion of s^3 + s^2/10 + s/10 + 1
(Routh column 1, 1/10, -99/10, 1: two sign changes, so two roots with Re > 0).
"""

from __future__ import annotations

from fractions import Fraction

import sympy

from certify.analysis.enclosure import Enclosure, enclose, krawczyk, right_half_plane_count

x, y, z = sympy.symbols("x y z", real=True)
SQRT2 = Fraction(141421356237309504880, 10**20)
DOTTIE = Fraction(73908513321516064165531208767387340401, 10**38)
PI = Fraction(314159265358979323846264338327950288419, 10**38)


def test_sqrt2_box_is_proved_and_a_box_that_misses_it_is_not():
    box = enclose([x**2 - 2], [x], [1.4])
    assert box is not None and abs(box.midpoint[0] - SQRT2) <= box.radius + Fraction(1, 10**20)
    assert box.radius <= Fraction(1, 10**20)
    assert krawczyk([x**2 - 2], [x], Enclosure((SQRT2,), Fraction(1, 10**19)))
    assert not krawczyk([x**2 - 2], [x], Enclosure((SQRT2 + Fraction(1, 10**10),), Fraction(1, 10**12)))


def test_negative_zeros_keep_their_sign():
    # -sqrt(2) near -1.4, and (-1, 1) of b = a^2, a^2 + b^2 = 2 (whose mirror (1, 1) is also a zero)
    box = enclose([x**2 - 2], [x], [-1.4])
    assert box is not None and abs(box.midpoint[0] + SQRT2) <= box.radius + Fraction(1, 10**20)
    box = enclose([y - x**2, x**2 + y**2 - 2], [x, y], [-1.0, 1.0])
    assert box is not None and box.midpoint == (Fraction(-1), Fraction(1))


def test_transcendental_zeros_are_enclosed():
    box = enclose([sympy.sin(x)], [x], [3.0])
    assert abs(box.midpoint[0] - PI) <= box.radius + Fraction(1, 10**38)
    box = enclose([x - sympy.cos(x)], [x], [0.7])
    assert abs(box.midpoint[0] - DOTTIE) <= box.radius + Fraction(1, 10**38)
    shifted = Enclosure((DOTTIE + Fraction(1, 10**6),), Fraction(1, 10**9))
    assert not krawczyk([x - sympy.cos(x)], [x], shifted)


def test_a_box_with_two_zeros_is_not_proved():
    assert not krawczyk([x**2 - Fraction(1, 4)], [x], Enclosure((Fraction(0),), Fraction(1)))
    assert krawczyk([x**2 - Fraction(1, 4)], [x], Enclosure((Fraction(1, 2),), Fraction(1, 10)))


def test_two_dimensional_algebraic_equilibrium():
    # x = y^2, y + x y = 1/3: y^3 + y - 1/3 = 0 (one real root, Cardano), x = y^2
    q = [-x + y**2, -y - x * y + sympy.Rational(1, 3)]
    box = enclose(q, [x, y], [0.1, 0.3])
    root = sympy.nsolve(sympy.Symbol("t") ** 3 + sympy.Symbol("t") - sympy.Rational(1, 3), 0.3, prec=40)
    ym = Fraction(str(root))
    assert abs(box.midpoint[1] - ym) <= box.radius + Fraction(1, 10**35)
    assert abs(box.midpoint[0] - ym * ym) <= box.radius + Fraction(1, 10**35)


def _count(q, eta):
    return right_half_plane_count(q, eta, enclose(q, eta, [0.0] * len(eta)))[0]


def test_routh_counts_match_hand_eigenvalues():
    assert _count([x, -y], [x, y]) == 1
    assert _count([x / 5 + y, -x + y / 5], [x, y]) == 2
    assert _count([-x, -y], [x, y]) == 0
    assert _count([y, z, -x - y / 10 - z / 10], [x, y, z]) == 2
    assert _count([y, z, -x - 2 * y - 3 * z], [x, y, z]) == 0  # s^3 + 3 s^2 + 2 s + 1: Routh 1, 3, 5/3, 1
