"""Filter feasibility and the filter's QP under a polytope of two inputs, against truths derived by hand.

p' = v, v' = u1 + 2 u2, w' = p - w, h = 1 - p, gamma = [1, 2] (k = (2, 3)):
mu(x, u) = 2 (1 - p) - 3 v - u1 - 2 u2. U = {|u1| + |u2| <= c} (the diamond, four rows) with the box |u2| <= 1.

sigma_U(-1, -2) = max over U of -u1 - 2 u2: for c <= 1 the diamond lies inside |u2| <= 1 and the maximum of a
linear function over the l1 ball is c times the largest |coefficient|: 2 c, at (0, -c). For c >= 1 the box cuts:
u2 = -1 leaves |u1| <= c - 1, so c - 1 + 2 = c + 1, at (-(c - 1), -1) (the box alone, |u1| <= c, would give c + 2).
The rest of mu on the cascade's safe set S_phi = {1 - p >= 0, 1 - p - v >= 0} with p, v in [-1, 1] has minimum -1
at (p, v) = (0, 1): 2 (1 - p) - 3 v - 2 phi_2 = -v >= -1 (multipliers y = (0, 2)). So the filter is feasible on
S_phi iff sigma_U >= 1, i.e. iff c >= 1/2, with the exact bound L = sigma_U - 1: 1 at c = 1, 0 at c = 1/2, and at
c = 0.45 the state (0, 1, 0) is a witness with mu_max = 0.9 - 1 = -1/10.

The QP at x = (0, 1, 0) with u_ref = 0: mu >= 0 is u1 + 2 u2 <= -1; its least-norm point (-1, -2)/5 has
|u1| + |u2| = 3/5, inside U at c = 1; at c = 1/2 the half-plane touches U only at (0, -1/2); at c = 0.45 it misses
U and the vertex (0, -0.45), where mu is largest, is applied. The reference law u = (3, 0) is projected onto the
diamond's vertex (c, 0) (for c = 1: (1, 0); no other point of U is as close: |u - (3, 0)| >= 3 - u1 >= 2).
"""

import numpy as np
import pytest
import sympy

from certify.analysis.normal_form import normal_form
from certify.model.problem import problem_from_text
from certify.synthesis.filter_feasibility import feasibility_section
from certify.validation.bounded import bounded_controller
from certify.validation.filters import build_controller
from helpers import TESTS

TWO_INPUTS = (TESTS / "certificate" / "problems" / "two-input-polytope.toml").read_text()


def _problem(c: float, reference: str = ""):
    return problem_from_text(TWO_INPUTS + reference, source="t.toml", overrides={"c": c})


@pytest.mark.parametrize("c, bound, point", [(1.0, 1, (0, -1)), (2.0, 2, (-1, -1)), (0.5, 0, (0, sympy.Rational(-1, 2))),
                                             (0.25, None, None)])
def test_bound_is_the_hand_support_value_minus_one(c, bound, point):
    section = feasibility_section(normal_form(_problem(c)))
    assert section["polytope"]["b"] == [sympy.sstr(sympy.Rational(c))] * 4
    if bound is None:  # 2 c - 1 = -1/2 < 0
        assert section["verdict"] == "refuted"
        return
    assert section["verdict"] == "certified" and sympy.Rational(section["lower_bound"]) == bound
    assert [sympy.Rational(y) for y in section["multipliers"]] == [0, 2]
    reached = tuple(sympy.Rational(v) for v in section["input_point"])
    assert -reached[0] - 2 * reached[1] == bound + 1 and abs(reached[0]) + abs(reached[1]) <= c
    assert reached == point  # the unique maximiser: (0, -c) for c <= 1, (-(c - 1), -1) for c >= 1


def test_below_the_threshold_the_witness_is_the_hand_state():
    section = feasibility_section(normal_form(_problem(0.45)))
    assert section["verdict"] == "refuted"
    p, v, w = (sympy.Rational(x) for x in section["witness"])
    assert (1 - p >= 0) and (1 - p - v >= 0) and -1 <= p <= 1 and -1 <= v <= 1
    # mu_max at the witness by hand: 2 (1 - p) - 3 v + 2 c, and the stored bound is at least that
    assert sympy.Rational(section["mu_max_at_witness"]) >= 2 * (1 - p) - 3 * v + sympy.Rational(9, 10)
    assert 2 * (1 - p) - 3 * v + sympy.Rational(9, 10) < 0


@pytest.mark.parametrize("c, expected, status", [(1.0, (-0.2, -0.4), "solved"), (0.5, (0.0, -0.5), "solved"),
                                                 (0.45, (0.0, -0.45), "infeasible")])
def test_filter_qp_with_the_polytope_is_the_hand_solution(c, expected, status):
    problem = _problem(c)
    control = bounded_controller(problem, build_controller(problem, "filter"))
    outcome = control.solve_qp(np.array([0.0, 1.0, 0.0]))
    assert outcome.status == status
    assert np.allclose(outcome.u, expected, atol=1e-6)
    assert abs(outcome.u[0]) + abs(outcome.u[1]) <= c + 1e-7


def test_other_laws_are_projected_onto_the_polytope():
    problem = _problem(1.0, '[reference]\nu = ["3", "0"]\n')
    control = bounded_controller(problem, build_controller(problem, "reference"))
    assert np.allclose(control(np.array([0.0, 0.0, 0.0])), (1.0, 0.0), atol=1e-6)
    inside = _problem(1.0, '[reference]\nu = ["0.25", "-0.5"]\n')
    law = bounded_controller(inside, build_controller(inside, "reference"))
    assert np.allclose(law(np.zeros(3)), (0.25, -0.5))  # already in U: unchanged


NONLINEAR = (TESTS / "certificate" / "problems" / "two-input-polytope-nonlinear.toml").read_text()


def test_a_state_dependent_input_direction_uses_the_vertices_of_the_polytope():
    """v' = u1 + p u2 (b(x) = -(1, p)) under the diamond |u1| + |u2| <= c, p in [-2, 1], v in [-1, 1]. The diamond's
    vertices (+-c, 0), (0, +-c) give sigma_U(-(1, p)) = c max(1, |p|), so mu_max = c max(1, |p|) + 2 (1 - p) - 3 v.
    On S_phi (v <= 1 - p): for p in [0, 1] at v = 1 - p it is c - 1 + p, for p in [-1, 0] at v = 1 it is c - 1 - 2 p,
    for p < -1 it is c |p| - 1 - 2 p > 0; the minimum is c - 1 at (0, 1): feasible iff c >= 1."""
    certified = feasibility_section(normal_form(problem_from_text(NONLINEAR, source="t.toml", overrides={"c": 1.5})))
    assert certified["verdict"] == "certified" and certified["method"] == "interval-cover"
    refuted = feasibility_section(normal_form(problem_from_text(NONLINEAR, source="t.toml", overrides={"c": 0.9})))
    assert refuted["verdict"] == "refuted"
    p, v, _ = (sympy.Rational(x) for x in refuted["witness"])
    hand = sympy.Rational(9, 10) * max(1, abs(p)) + 2 * (1 - p) - 3 * v
    assert 1 - p >= 0 and 1 - p - v >= 0 and hand < 0
    assert sympy.Rational(refuted["mu_max_at_witness"]) >= hand
