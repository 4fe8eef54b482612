"""Exact counts of real solutions (certify/analysis/real_roots.py), against counts established by hand.

Each system is solved on paper in its comment: the distinct real zeros and the distinct complex zeros
(real ones included). The count must be exact, so multiplicities must not be counted twice and a complex
pair must never be counted as real.
"""

import pytest
import sympy

import numpy as np

from certify.analysis.real_roots import numerical_zeros, real_root_count

a, b, c = sympy.symbols("a b c", real=True)

CASES = [
    # b = a^2 in a^2 + b^2 = 2: b^2 + b - 2 = 0, b = 1 (a = +-1, real) or b = -2 (a = +-i sqrt 2)
    ([b - a**2, a**2 + b**2 - 2], [a, b], 2, 4),
    # circle radius 2 and the hyperbola ab = 1: a^4 - 4 a^2 + 1 = 0, a^2 = 2 +- sqrt 3 > 0: four real
    ([a**2 + b**2 - 4, a * b - 1], [a, b], 4, 4),
    # a = b, 2 a^2 = -1: a = +-i / sqrt 2, no real zero
    ([a**2 + b**2 + 1, a - b], [a, b], 0, 2),
    # a^2 = b^2 = 0: the one zero (0, 0) of multiplicity 4
    ([a**2, b**2], [a, b], 1, 1),
    # a^3 = a, b^2 = a - 1: a = 1 gives b = 0 (double); a = 0 gives b = +-i; a = -1 gives b = +-i sqrt 2
    ([a**3 - a, b**2 + 1 - a], [a, b], 1, 5),
    # a = b = c on the unit sphere: +-(1, 1, 1) / sqrt 3
    ([a**2 + b**2 + c**2 - 1, a - b, b - c], [a, b, c], 2, 2),
    # a = 2 b and a + a^3 = b: a (1/2 + a^2) = 0, a = 0 or a = +-i / sqrt 2
    ([a + a**3 - b, a - 2 * b], [a, b], 1, 3),
    # a float coefficient is read exactly: 0.1 a^2 = 1 has two real roots
    ([sympy.Float(0.1) * a**2 - b, b - 1], [a, b], 2, 2),
    # one unknown (Sturm): (a - 1)^2 (a^2 + 1) has the one real root 1 and the pair +-i
    ([(a - 1) ** 2 * (a**2 + 1)], [a], 1, 3),
]


@pytest.mark.parametrize("q, eta, real, complex_", CASES)
def test_counts_match_the_hand_solutions(q, eta, real, complex_):
    count = real_root_count(q, eta)
    assert count is not None
    assert (count.real, count.complex) == (real, complex_)
    assert count.method == ("sturm" if len(eta) == 1 else "hermite")


def test_a_curve_of_zeros_has_no_count():
    # a^2 + b^2 = 1 twice: a circle of zeros, not finitely many
    assert real_root_count([a**2 + b**2 - 1, 2 * a**2 + 2 * b**2 - 2], [a, b]) is None
    # no zeros at all (1 is in the ideal)
    count = real_root_count([a * b - 1, a], [a, b])
    assert (count.real, count.complex) == (0, 0)


def test_numerical_zeros_list_every_zero_where_sympy_solve_lists_two():
    """a^5 + b^5 = a b + 1, a^3 = b^2 + 2: at most 5 * 3 = 15 zeros (Bezout); sympy.solve returned 2 of them."""
    q = [a**5 + b**5 - a * b - 1, a**3 - b**2 - 2]
    count = real_root_count(q, [a, b])
    zeros = numerical_zeros(q, [a, b])
    assert count.complex == 15 and len(zeros) == 15  # the Bezout bound, attained with distinct zeros
    for za, zb in zeros:  # residuals in the test's own complex arithmetic
        assert abs(za**5 + zb**5 - za * zb - 1) < 1e-9 and abs(za**3 - zb**2 - 2) < 1e-9
    assert len({(round(za.real, 6), round(za.imag, 6), round(zb.real, 6), round(zb.imag, 6))
                for za, zb in zeros}) == 15
    real = [z for z in zeros if max(abs(np.imag(v)) for v in z) < 1e-6]
    assert len(real) == count.real
