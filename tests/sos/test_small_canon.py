"""The plain-Python canonicalisation of small polynomials (certify/sos/small_canon.py).

It must give the numpy path's result to the last bit (same monomial order, entry order and sums),
so switching paths at SMALL_ENTRIES never changes a solver input; and the hand-expanded products
below must come out right through the public API.
"""

import numpy as np
import pytest

from certify.sos import Polynomial
from certify.sos.polynomial import _canonicalize_by_key
from certify.sos.small_canon import SMALL_ENTRIES, canonicalize_small


@pytest.mark.parametrize("seed", range(4))
def test_small_path_is_bit_identical_to_the_numpy_path(seed):
    rng = np.random.default_rng(seed)
    for trial in range(2000):
        entries, nvars = int(rng.integers(1, SMALL_ENTRIES + 1)), int(rng.integers(1, 4))
        top = 1 if trial % 3 == 0 else 4  # few distinct keys: many duplicates (9+ exercises numpy's 8-way sum)
        exps = rng.integers(0, top + 1, (entries, nvars))
        params, dvars = rng.integers(0, 2, entries), rng.integers(0, top + 1, entries)
        values = rng.choice([1.0, -1.0, 0.5, -0.5, 2.0], entries) if trial % 2 else rng.normal(size=entries)
        expected = _canonicalize_by_key(exps, params, dvars, values)
        got = canonicalize_small(exps, params, dvars, values)
        for want, have in zip(expected, got):
            assert have.dtype == want.dtype and have.shape == want.shape
            assert np.array_equal(have, want)


def test_hand_expanded_products():
    x, y = Polynomial.variables_of(("x", "y"))
    p = (x + y) * (x - y)  # x^2 - y^2: the cross terms x*y - y*x cancel and are dropped
    assert p.nterms == 2
    assert {tuple(e): c for e, c in zip(p.exponents.tolist(), p.coefficients)} == {(2, 0): 1.0, (0, 2): -1.0}
    q = (x + 1) * (x + 1) * (y + 2)  # (x^2 + 2x + 1)(y + 2)
    want = {(2, 1): 1.0, (1, 1): 2.0, (0, 1): 1.0, (2, 0): 2.0, (1, 0): 4.0, (0, 0): 2.0}
    assert {tuple(e): c for e, c in zip(q.exponents.tolist(), q.coefficients)} == want
    keys = [e[0] + 10 * e[1] for e in q.exponents.tolist()]  # monomials in increasing mixed-radix key order
    assert keys == sorted(keys)


def test_all_cancelling_entries_give_the_zero_polynomial():
    x, _ = Polynomial.variables_of(("x", "y"))
    zero = x * 3.0 - x - x - x
    assert zero.nterms == 0 and zero.exponents.shape == (0, 2)
