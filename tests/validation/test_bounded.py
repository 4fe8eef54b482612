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
