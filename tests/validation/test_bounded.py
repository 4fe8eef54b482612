"""The bounded filter: saturation to [inputs] bounds, against the box QP and a hand analysis.

problems/linear-siso-bounded.toml: x1'' = u, h = x1. From x0 = (1, -2, 20) full braking at
u = u_max stops x1 after 2 / u_max, so at u_max = 1.5 no admissible input keeps h >= 0 and the
lowest x1 is 1 - 2/1.5 = -1/3; without bounds the filter keeps h >= 0.
"""

from dataclasses import replace

import clarabel
import numpy as np
import pytest
import scipy.sparse

from certify.model.problem import load_problem
from certify.validation.bounded import bounded_controller
from certify.validation.filters import build_controller, compile_system
from certify.validation.simulate import simulate
from helpers import PROBLEMS

FILE = PROBLEMS / "linear-siso-bounded.toml"


def box_qp(u_ref: float, a0: float, b: float, low: float, high: float) -> float | None:
    """min (u - u_ref)^2 s.t. a0 + b u >= 0, low <= u <= high, solved by Clarabel (None if infeasible)."""
    P = scipy.sparse.csc_matrix([[2.0]])
    A = scipy.sparse.csc_matrix([[-b], [1.0], [-1.0]])
    rhs = np.array([a0, high, -low])
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    solution = clarabel.DefaultSolver(P, np.array([-2.0 * u_ref]), A, rhs, [clarabel.NonnegativeConeT(3)],
                                      settings).solve()
    return float(solution.x[0]) if str(solution.status) == "Solved" else None


def test_saturated_filter_is_the_box_qp():
    problem = load_problem(FILE, {"u_max": 3.0})
    control = bounded_controller(problem, build_controller(problem, "filter"))
    reference = build_controller(problem, "reference")
    system = compile_system(problem)
    rng = np.random.default_rng(0)
    checked = 0
    for x in rng.uniform([0, -2, -10], [2, 2, 30], size=(200, 3)):
        u = float(control(x)[0])
        u_ref = float(reference(x)[0])
        a0 = float(system.mu(x, [0.0]))
        b = float(system.mu(x, [1.0])) - a0
        expected = box_qp(u_ref, a0, b, -3.0, 3.0)
        assert -3.0 <= u <= 3.0
        if expected is None:  # infeasible: the saturated law gives the u that maximises mu
            assert u == pytest.approx(3.0 if b > 0 else -3.0)
        else:
            assert u == pytest.approx(expected, abs=1e-6)
            checked += 1
    assert checked > 100


def test_bound_breaks_safety_from_x0_by_hand():
    problem = load_problem(FILE)  # u_max = 1.5
    bounded = simulate(problem, "filter", t_final=6.0)
    unbounded = simulate(replace(problem, input_bounds={}), "filter", t_final=6.0)
    assert np.max(np.abs(bounded.u)) <= 1.5 + 1e-12
    assert bounded.min_h == pytest.approx(-1.0 / 3.0, abs=5e-3)
    assert not bounded.safe and unbounded.safe and unbounded.min_h > 0.1
    assert np.nanmin(bounded.mu) < 0  # the barrier constraint was not met while braking


def test_at_u_max_above_two_safety_holds_from_x0():
    # full braking at u_max = 2.5 stops at 1 - 2/2.5 = 0.2 > 0: the saturated filter stays safe
    run = simulate(load_problem(FILE, {"u_max": 2.5}), "filter", t_final=6.0)
    assert run.safe and run.min_h > 0


def test_no_bounds_leaves_the_controller_alone():
    problem = load_problem(PROBLEMS / "linear-siso-minphase.toml")
    control = build_controller(problem, "filter")
    assert bounded_controller(problem, control) is control


TWO_INPUTS = """
[problem]
name = "two-inputs"
[system]
states = ["x1", "x2"]
inputs = ["u1", "u2"]
[dynamics]
f = ["0", "x1 - x2"]
g = [["1", "1"], ["0", "0"]]
[cbf]
h = "1 - x1"
gamma = [1]
[inputs]
bounds = { u1 = [-1, 1], u2 = [-0.3, 0.3] }
[reference]
u = ["2", "2"]
[simulation]
x0 = [0.5, 0]
"""


def test_two_input_box_qp_by_hand():
    # mu = -(u1 + u2) + (1 - x1). At x1 = 0.5 and u_ref = (2, 2) the barrier asks u1 + u2 <= 0.5: the
    # projection of (2, 2) onto that half-plane is (0.25, 0.25), inside the box |u2| <= 0.3.
    # At x1 = -1 it asks u1 + u2 <= 2: the projection (1, 1) leaves the box, the box QP's solution is
    # (1, 0.3) (both at their upper limits: u1 + u2 = 1.3 <= 2). At x1 = 0.9: u1 + u2 <= 0.1, the
    # projection (0.05, 0.05) is inside the box (saturating (2, 2) input by input would give (1, 0.3)).
    from certify.model.problem import problem_from_text

    problem = problem_from_text(TWO_INPUTS, source="t.toml")
    control = bounded_controller(problem, build_controller(problem, "filter"))
    assert "QP with the input box" in control.description and not control.closed_form
    for x1, expected in ((0.5, (0.25, 0.25)), (-1.0, (1.0, 0.3)), (0.9, (0.05, 0.05))):
        outcome = control.solve_qp(np.array([x1, 0.0]))
        assert outcome.status == "solved"
        assert outcome.u == pytest.approx(expected, abs=1e-5)
    # at x1 = 3 the barrier asks u1 + u2 <= -2, beyond the box's -1.3: infeasible, the vertex (-1, -0.3)
    outcome = control.solve_qp(np.array([3.0, 0.0]))
    assert outcome.status == "infeasible" and outcome.u == pytest.approx((-1.0, -0.3))
    run = simulate(problem, control, t_final=1.0, dt=0.01)
    assert run.safe and np.all(np.abs(run.u[:, 1]) <= 0.3 + 1e-9)
