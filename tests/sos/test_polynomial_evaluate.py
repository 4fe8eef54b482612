"""Polynomial.evaluate (a table of powers by repeated multiplication) against exact rational arithmetic."""
from fractions import Fraction

import numpy as np

from certify.sos.polynomial import Polynomial


def test_evaluate_matches_exact_values_at_high_degree_and_zero_exponents():
    x, y, z = Polynomial.variables_of(("x", "y", "z"))
    p = x ** 7 * y - 3 * y ** 5 + 0.5 * x * z ** 3 - 2.0 + z ** 2 * x ** 2 * y ** 2
    terms = [((7, 1, 0), 1), ((0, 5, 0), -3), ((1, 0, 3), Fraction(1, 2)), ((0, 0, 0), -2), ((2, 2, 2), 1)]
    points = np.random.default_rng(3).uniform(-1.5, 1.5, (50, 3))
    values = p.evaluate(points)
    for point, value in zip(points, values):
        exact = sum(c * np.prod([Fraction(float(v)) ** e for v, e in zip(point, m)]) for m, c in terms)
        assert abs(value - float(exact)) <= 1e-13 * (1 + abs(float(exact)))
    assert p.evaluate(points[0]) == values[0]  # one point gives the same float as a batch
