"""The recast composite's region-in-domain bound is decided in exact rational arithmetic (issue 14, item 2).

Hand truths: for P = diag(1, 4) the ellipsoid {y1^2 + 4 y2^2 <= rho} reaches y1 = sqrt(rho) and
y2 = sqrt(rho)/2. So 1 - y1 >= 0 holds on it exactly when rho <= 1, and 1/4 - y2^2 >= 0 (the product
(1/2 - y2)(y2 + 1/2) of a box bound) exactly when rho <= 1; 1/4 - (y1 + y2)^2 + 0 (a rank-one quadratic
in t = y1 + y2, reach rho (1 + 1/4)) exactly when rho (5/4) <= 1/4. Rational rho one part in 2^60 above
each limit must fail; a float test with a relative margin cannot tell these apart.
"""

from __future__ import annotations

import copy
import json
from fractions import Fraction

from certify.certificate.check import check_certificate
from certify.gamma.exact_checks import recast_sublevel_in_box

from helpers import bundled_run

P = [["1", "0"], ["0", "4"]]
TINY = Fraction(1, 2**60)


def _poly(terms: dict) -> dict:
    return {"variables": ["y1", "y2"], "exponents": [list(e) for e in terms],
            "coefficients": [str(c) for c in terms.values()]}


def test_affine_bound_holds_up_to_its_exact_limit():
    g = _poly({(0, 0): 1, (1, 0): -1})
    assert recast_sublevel_in_box(P, Fraction(1), [g], 2)[0]
    assert not recast_sublevel_in_box(P, 1 + TINY, [g], 2)[0]


def test_box_product_holds_up_to_its_exact_limit():
    g = _poly({(0, 0): Fraction(1, 4), (0, 2): -1})
    assert recast_sublevel_in_box(P, Fraction(1), [g], 2)[0]
    assert not recast_sublevel_in_box(P, 1 + TINY, [g], 2)[0]


def test_rank_one_quadratic_in_a_combination_and_with_an_offset():
    # 1/4 - (y1 + y2)^2: t = y1 + y2 reaches sqrt(rho * (1 + 1/4)), so the limit is rho = 1/5
    g = _poly({(0, 0): Fraction(1, 4), (2, 0): -1, (1, 1): -2, (0, 2): -1})
    assert recast_sublevel_in_box(P, Fraction(1, 5), [g], 2)[0]
    assert not recast_sublevel_in_box(P, Fraction(1, 5) + TINY, [g], 2)[0]
    # (y1 + 1)(1/2 - y1) = 1/2 - y1/2 - y1^2: y1 in [-1, 1/2], so the limit is rho = 1/4
    g = _poly({(0, 0): Fraction(1, 2), (1, 0): Fraction(-1, 2), (2, 0): -1})
    assert recast_sublevel_in_box(P, Fraction(1, 4), [g], 2)[0]
    assert not recast_sublevel_in_box(P, Fraction(1, 4) + TINY, [g], 2)[0]


def test_a_quadratic_that_is_not_a_box_bound_is_refused():
    g = _poly({(0, 0): 1, (2, 0): -1, (0, 2): -1})  # a disc: rank two
    passed, detail = recast_sublevel_in_box(P, Fraction(1, 2), [g], 2)
    assert not passed and "not of the form" in detail


def test_pendulum_region_edited_beyond_the_box_fails_check():
    out, _, failures = bundled_run()
    assert not [f for f in failures if "pendulum-internal" in f]
    data = json.loads((out / "pendulum-internal" / "certificate.json").read_text())
    assert check_certificate(copy.deepcopy(data)).passed
    bad = copy.deepcopy(data)
    bad["gamma"]["composite"]["rho"] = data["gamma"]["composite"]["rho"] * 1.001
    failed = [name for name, ok, _ in check_certificate(bad).checks if not ok]
    assert any("lies in the domain inequalities" in name for name in failed), failed
