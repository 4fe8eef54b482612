"""``make_problem(input_bounds=...)`` is the [inputs] bounds table from Python, validated the same way.

Truth by hand: x1' = x2, x2' = u, x3' = x1 - x3 with h = x1, k = [6, 5] (gamma = (2, 3)) has mu = u + 6 x1 + 5 x2;
on the cascade's safe set {x1 >= 0, phi_2 = 2 x1 + x2 >= 0} with x1 in [0, 2], x2 in [-2, 2],
mu_max - 3 phi_2 = u_max + 2 x2 >= u_max - 4 (equality at (1, -2)), so |u| <= 12 is feasible with bound 8.
"""

from __future__ import annotations

import pytest
import sympy

from certify.certificate.check import check_certificate
from certify.errors import ProblemError
from certify.model.problem import make_problem
from certify.pipeline.run import run_problem


def _problem(bounds):
    return make_problem(name="double-integrator", states=["x1", "x2", "x3"], inputs=["u"], f=["x2", "0", "x1 - x3"],
                        g=[["0"], ["1"], ["0"]], h="x1", k=[6, 5], domain={"bounds": {"x1": [0, 2], "x2": [-2, 2]}},
                        reference={"u": ["0"]}, input_bounds=bounds)


def test_bounds_reach_the_problem_and_the_feasibility_proof():
    problem = _problem({"u": [-12, 12]})
    (u,) = problem.inputs
    assert problem.input_bounds == {u: (sympy.Integer(-12), sympy.Integer(12))}
    data = run_problem(problem, validation=False).certificate.to_json()
    assert data["input_bounds"]["verdict"] == "certified" and data["input_bounds"]["lower_bound"] == "8"
    assert check_certificate(data).passed  # certify check re-derives the bounds from the stored problem text


def test_an_open_side_and_a_bad_bound():
    problem = _problem({"u": [0, float("inf")]})
    assert problem.input_bounds[problem.inputs[0]] == (0, sympy.oo)
    with pytest.raises(ProblemError, match="inputs.bounds.u"):
        _problem({"u": [3, 1]})
    with pytest.raises(ProblemError, match="inputs.bounds.u"):
        _problem({"u": 5})
