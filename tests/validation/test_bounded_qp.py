"""A QP law with [filter] equalities solved with the input box as QP constraints (certify/validation/bounded.py).

Truth by hand, problems/linear-mimo.toml with u1 in [-2, 2], u2 in [-3, 3]: the equality
0.5 u1 + u2 + c(x) = 0 (c = 3 x1 + 2.5 x2 + 2 x3) leaves u1 free and u2 = -c - 0.5 u1, so the QP is the
1-D problem min (u1 - r1)^2 + (u2(u1) - r2)^2 over the interval of u1 where u1 + 6 x1 + 5 x2 >= 0 and
both boxes hold; its minimiser is the unconstrained one clipped to that interval, computed here with
numpy alone. Where the interval is empty the period is infeasible.
"""

import numpy as np
import pytest

from certify.model.problem import problem_from_text
from certify.validation.bounded import bounded_controller
from certify.validation.filters import build_controller
from helpers import PROBLEMS


def hand_solution(x, r):
    x1, x2, x3 = x
    c = 3 * x1 + 2.5 * x2 + 2 * x3
    # u2 = -c - 0.5 u1 in [-3, 3]  <=>  u1 in [-2c - 6, -2c + 6]; the barrier: u1 >= -(6 x1 + 5 x2)
    low = max(-2.0, -(6 * x1 + 5 * x2), -2 * c - 6)
    high = min(2.0, -2 * c + 6)
    # unconstrained minimiser of (u1 - r1)^2 + (-c - 0.5 u1 - r2)^2: u1 (1 + 1/4) = r1 - 0.5 (c + r2)
    u1 = (r[0] - 0.5 * (c + r[1])) / 1.25
    if low > high:
        return None
    u1 = min(max(u1, low), high)
    return np.array([u1, -c - 0.5 * u1])


@pytest.fixture(scope="module")
def controller():
    text = (PROBLEMS / "linear-mimo.toml").read_text().replace(
        "[dynamics]", '[inputs]\nbounds = { u1 = [-2, 2], u2 = [-3, 3] }\n\n[dynamics]')
    problem = problem_from_text(text, source="mimo.toml")
    return problem, bounded_controller(problem, build_controller(problem, "filter"))


def test_the_box_is_part_of_the_qp(controller):
    problem, control = controller
    assert not control.closed_form and "constraints of its QP" in control.description
    reference = build_controller(problem, "reference")
    rng = np.random.default_rng(18)
    solved = infeasible = 0
    for x in rng.uniform([-0.5, -2, -2], [2, 2, 2], size=(200, 3)):
        expected = hand_solution(x, reference(x))
        outcome = control.solve_qp(x)
        if expected is None:
            infeasible += 1
            assert outcome.status == "infeasible"
            continue
        solved += 1
        assert outcome.status == "solved"
        assert np.allclose(outcome.u, expected, atol=1e-6)
    assert solved > 20 and infeasible > 20
