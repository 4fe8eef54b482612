"""Admissible gammas on whole intervals (certify/gamma/bounded_interval.py), against the hand threshold.

Truth by hand (tests/gamma/test_bounded_full_state.py): on linear-siso-bounded the law mu = kappa_gamma from
x0 = (1, -2, 20) needs |u| = 0.375 g^2 + 5 g at its start (its largest magnitude), so no gamma above
g* = (-5 + sqrt(25 + 1.5 u_max)) / 0.75 can be admissible (x0 in {W <= rho_u} implies |u(x0)| <= u_max):
g* = 0.2936 at u_max = 1.5, 2.077 at u_max = 12. The continuum claim must end below g*, and the RK4
integrator written in that test must keep |u| <= u_max at gammas between the grid points it covers.
"""

from __future__ import annotations

import pytest
import sympy

from certify.analysis.normal_form import normal_form
from certify.gamma.bounded import bounded_full_state
from certify.gamma.bounded_interval import S, positive_on
from certify.model.problem import load_problem
from certify.synthesis.verdict import certify_problem
from gamma.test_bounded_full_state import largest_input, threshold
from helpers import PROBLEMS


def _entry(u_max: float) -> dict:
    problem = load_problem(PROBLEMS / "linear-siso-bounded.toml", {"u_max": u_max})
    nf = normal_form(problem)
    return bounded_full_state(nf, certify_problem(problem, nf=nf))


@pytest.mark.parametrize("u_max", [1.5, 12.0])
def test_the_continuum_ends_below_the_hand_threshold_and_close_to_it(u_max):
    entry = _entry(u_max)
    whole = entry["continuum"]
    low, high = (sympy.Rational(v) for v in whole["interval"])
    assert low == sympy.Rational(entry["gamma_interval"][0])  # from the smallest claimed grid gamma
    assert entry["gamma_interval"][1] < high < threshold(u_max)  # beyond the grid, never beyond the hand bound
    assert high > 0.9 * threshold(u_max)
    ends = [[sympy.Rational(v) for v in piece["gamma"]] for piece in whole["pieces"]]
    assert all(a[1] == b[0] for a, b in zip(ends, ends[1:])) and ends[-1][1] == high
    for lo, hi in ends:  # between grid points too, the law's input stays in U (own RK4)
        assert largest_input(float((lo + hi) / 2), t_final=60.0) <= u_max


def test_positive_on_is_exact_on_hand_polynomials():
    quadratic = (S - 1) * (S - 2)  # > 0 below 1, < 0 on (1, 2)
    half, tenth = sympy.Rational(1, 2), sympy.Rational(1, 10)
    assert positive_on(quadratic, tenth, 1 - tenth)
    assert not positive_on(quadratic, half, 3 * half)  # a root inside
    assert not positive_on(quadratic, tenth, 1)  # a root at the end: not > 0 on the closed interval
    assert not positive_on(-quadratic, tenth, half)
    assert positive_on((S**2 + 1) / (S + 3), tenth, 10)
    assert not positive_on(1 / (S - 1), half, 3 * half)  # a pole inside
    assert not positive_on(sympy.Integer(0) * S, tenth, half)
