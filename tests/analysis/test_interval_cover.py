"""Interval enclosures contain every value, and a subdivision proof fails when it is wrong anywhere.

Truths by hand: 1 + x^2 - 2x = (x - 1)^2 >= 0 everywhere, but its natural enclosure on [0, 2] is
[-3, 5], so a proof needs subdivision; x^2 - 1/100 >= 0 fails near 0 (no proof on [-1, 1]) but holds
on {x^2 >= 1/4} (there it is >= 6/25).
"""

from __future__ import annotations

import numpy as np
import sympy
from mpmath import iv

from certify.analysis.interval_cover import search, walk
from certify.analysis.interval_eval import enclosure

x, y = sympy.symbols("x y", real=True)


def test_enclosures_contain_sampled_values():
    expr = sympy.sin(x) * sympy.cos(y) / (1 + x**2) + sympy.Max(x, -y) - sympy.pi * y**3
    f = enclosure(expr, [x, y])
    g = sympy.lambdify([x, y], expr, modules=["numpy"])
    rng = np.random.default_rng(3)
    for _ in range(50):
        lo = rng.uniform(-2, 2, 2)
        hi = lo + rng.uniform(0, 1, 2)
        value = f(iv.mpf([lo[0], hi[0]]), iv.mpf([lo[1], hi[1]]))
        for p in rng.uniform(lo, hi, size=(20, 2)):
            assert value.a <= g(*p) <= value.b


def test_a_square_needs_subdivision_and_the_proof_rechecks():
    f = 1 + x**2 - 2 * x
    box = [(sympy.Integer(0), sympy.Integer(2))]
    assert enclosure(f, [x])(iv.mpf([0, 2])).a < 0
    proof = search(f + sympy.Rational(1, 100), [], [x], box)
    assert proof is not None and proof.count("S") > 0
    assert walk(proof, f + sympy.Rational(1, 100), [], [x], box)[0]


def test_outside_cells_and_tampering():
    f, inside = x**2 - sympy.Rational(1, 100) + 0 * y, [x**2 - sympy.Rational(1, 4)]
    box = [(sympy.Integer(-1), sympy.Integer(1))] * 2
    assert search(x**2 - sympy.Rational(1, 100), [], [x], box[:1]) is None  # fails at x = 0
    proof = search(f, inside, [x, y], box)
    assert proof is not None and "O" in proof
    assert walk(proof, f, inside, [x, y], box)[0]
    i = proof.index("O")
    assert not walk(proof[:i] + "F" + proof[i + 1:], f, inside, [x, y], box)[0]  # an outside cell claimed feasible
    assert not walk(proof[:-1], f, inside, [x, y], box)[0]  # a cell left uncovered
    assert not walk(proof + "F", f, inside, [x, y], box)[0]  # a letter too many
    assert not walk(proof, f - 1, inside, [x, y], box)[0]  # another function
