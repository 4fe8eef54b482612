"""``_positive_on`` (D > 0 on the recast region) tries D's own degree first.

Truth by hand: on the circle s^2 + c^2 = 1 with the arc constraint c >= cos(1.2) = 0.3624 (an angle
in [-1.2, 1.2]), D = c is >= 0.3624 > 0, proved with the multiplier 1 on the arc constraint; D = c - 1/2
is negative at c = 0.3624 (angle 1.2), so no proof may exist. A degree-14 constraint (a Taylor tie) in
the list made the old program 330 x 330 (too large); it is left out of the low-degree attempt, which
only enlarges the set D > 0 is proved on (sound).
"""

from __future__ import annotations

import math

import sympy

from certify.sos import Polynomial
from certify.synthesis.lyapunov import _positive_on

NAMES = ("w1", "w2", "w3", "w4")
W = sympy.symbols("w1:5")


def _poly(expr) -> Polynomial:
    return Polynomial.from_sympy(sympy.expand(expr), list(W))


def _region():
    w1, s, c, x = W
    arc = _poly(c - math.cos(1.2))
    tie = _poly(sympy.Rational(1, 10**10) - (s - (x - x**3 / 6 + x**5 / 120 - x**7 / 5040)) ** 2)
    box = [_poly(25 - w1**2), _poly(1.44 - x**2)]
    circle = [_poly(s**2 + c**2 - 1)]
    return [arc, tie, *box], circle


def test_a_denominator_kept_positive_by_the_arc_constraint_is_proved_at_low_degree():
    inequalities, equalities = _region()
    assert _positive_on(_poly(W[2]), inequalities, equalities, NAMES)


def test_a_denominator_negative_on_the_arc_is_not_proved():
    inequalities, equalities = _region()
    assert not _positive_on(_poly(W[2] - sympy.Rational(1, 2)), inequalities[:1] + inequalities[2:], equalities,
                            NAMES)
