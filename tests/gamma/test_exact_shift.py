"""The gamma stage shifts the closed loop by the exact equilibrium when it is rational (issue 14, item 3).

acc (problems/acc.toml): eta_e = T_h v0 + mu_e / gamma = 1.8 * 13.89 = 12501/500 at mu_e = 0, by hand.
The float 25.002 is not that number (it is not dyadic), so a shift by it leaves a rounding constant in
the flow; the exact shift leaves none.
"""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import numpy as np
import sympy

from certify.analysis.normal_form import normal_form
from certify.gamma.exact_point import exact_shift
from certify.model.problem import load_problem

ACC = Path(__file__).parents[2] / "problems" / "acc.toml"


def test_acc_equilibrium_by_hand_is_not_its_float():
    by_hand = Fraction(18, 10) * Fraction(1389, 100)
    assert by_hand == Fraction(12501, 500)
    assert Fraction(25.002) != by_hand


def test_acc_gamma_shift_is_the_exact_rational_equilibrium():
    nf = normal_form(load_problem(ACC))
    point, mu, exact = exact_shift(nf, np.array([25.002]), 0.0)
    assert exact and point == [sympy.Rational(12501, 500)] and mu == 0


def test_a_point_that_is_not_an_equilibrium_keeps_the_floats():
    nf = normal_form(load_problem(ACC))
    point, mu, exact = exact_shift(nf, np.array([25.5]), 0.0)
    assert not exact and float(point[0]) == 25.5
