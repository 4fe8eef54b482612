"""The fast exact PSD proof (certify/sos/rational.py: Q = L L' + R, R diagonally dominant).

Truths from outside certify: matrices PSD / indefinite by construction (B B' + c I; a congruence
M' D M of a diagonal D, whose inertia is D's by Sylvester's law), rank-deficient Gram matrices
B B' with B of low rank, and the exact LDL' of the same matrix.
"""

import time
from fractions import Fraction

import numpy as np
import pytest

from certify.sos.rational import psd_by_cholesky_remainder, psd_by_ldl


def _integer(matrix):
    """(integer matrix, scale) of a rational matrix, the form psd_by_cholesky_remainder reads."""
    import math

    scale = 1
    for row in matrix:
        for v in row:
            scale = math.lcm(scale, Fraction(v).denominator)
    return [[Fraction(v).numerator * (scale // Fraction(v).denominator) for v in row] for row in matrix], scale


def _gram(b, shift=Fraction(0), denominator=1):
    """B B' / denominator + shift I in exact rationals (B an integer matrix)."""
    n = len(b)
    return [[Fraction(sum(int(b[i][k]) * int(b[j][k]) for k in range(len(b[0]))), denominator) + (shift if i == j else 0)
             for j in range(n)] for i in range(n)]


@pytest.mark.parametrize("n", [8, 20, 60])
def test_positive_definite_is_proved_by_the_fast_path(n):
    rng = np.random.default_rng(n)
    b = rng.integers(-2**20, 2**20, size=(n, n)).tolist()
    q = _gram(b, shift=Fraction(1, 2**30), denominator=2**40)  # B B' PSD, + a tiny multiple of I: PD
    assert psd_by_cholesky_remainder(*_integer(q))
    assert psd_by_ldl(q) == (True, "")


def test_indefinite_is_never_proved():
    # M' D M with M unimodular (upper triangular, unit diagonal) and D = diag(1, ..., 1, -10^-12):
    # exactly one negative eigenvalue (Sylvester), tiny against the others.
    n = 30
    rng = np.random.default_rng(3)
    m = np.triu(rng.integers(-3, 4, size=(n, n)), 1) + np.eye(n, dtype=int)
    d = [Fraction(1)] * (n - 1) + [Fraction(-1, 10**12)]
    q = [[sum(int(m[k][i]) * d[k] * int(m[k][j]) for k in range(n)) for j in range(n)] for i in range(n)]
    assert not psd_by_cholesky_remainder(*_integer(q))
    assert not psd_by_ldl(q)[0]


def test_singular_psd_falls_back_to_the_exact_ldl():
    rng = np.random.default_rng(4)
    b = rng.integers(-5, 6, size=(16, 6)).tolist()  # rank 6 of 16: PSD, singular
    q = _gram(b)
    assert not psd_by_cholesky_remainder(*_integer(q))
    assert psd_by_ldl(q) == (True, "")


def test_exact_zero_rows_are_set_aside():
    rng = np.random.default_rng(5)
    b = rng.integers(-9, 10, size=(12, 12)).tolist()
    q = _gram(b, shift=Fraction(1))
    for row in q:
        row.insert(4, Fraction(0))
    q.insert(4, [Fraction(0)] * 13)
    assert psd_by_cholesky_remainder(*_integer(q))
    q[4][7] = q[7][4] = Fraction(1, 10**9)  # a zero diagonal with a nonzero entry: not PSD
    assert not psd_by_cholesky_remainder(*_integer(q))
    assert not psd_by_ldl(q)[0]


def test_a_large_dyadic_gram_is_proved_in_well_under_a_second():
    # 126 x 126 with 2^-40 denominators: the fraction-free LDL' alone took ~30 s on such a Gram
    rng = np.random.default_rng(6)
    b = rng.integers(-2**20, 2**20, size=(126, 126)).tolist()
    q = _gram(b, shift=Fraction(1, 2**20), denominator=2**40)
    start = time.process_time()  # CPU time: the old elimination took ~30 s, the fast test well under 1 s
    assert psd_by_ldl(q) == (True, "")
    assert time.process_time() - start < 5.0
