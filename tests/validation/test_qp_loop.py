"""The compiled QP closed loop (certify/validation/qp_loop.py) is the loop that solves Clarabel every period.

Reference: the same sampled-data loop stepped from Python with Clarabel's solution of each period's
QP (the active set switched off), as certify ran it before. Both must give the same trajectory to
round-off and the same events: on linear-mimo's equality filter (every period solved), and with
an input box that makes the QP infeasible for stretches (the controller's fallbacks then run
from Python). Also: the normal form does not read the [inputs] box, so the cache may share it.
"""

from dataclasses import replace

import numpy as np
import pytest

import certify.validation.filters as filters
import certify.validation.simulate as simulate_module
from certify.analysis.normal_form import normal_form
from certify.model.problem import load_problem, problem_from_text
from certify.validation.filters import build_controller, cached_normal_form
from certify.validation.simulate import compare, simulate
from helpers import PROBLEMS


def clarabel_every_period(monkeypatch, problem, controller, **options):
    """The run as before the active set: Python steps, Clarabel at every period."""
    with monkeypatch.context() as patch:
        patch.setattr(filters, "_solve_filter_qp", filters._clarabel_filter_qp)
        patch.setattr(simulate_module, "compiled_qp_step", lambda *_: None)
        return simulate(problem, controller, **options)


def test_equality_filter_matches_clarabel_every_period(monkeypatch):
    problem = load_problem(PROBLEMS / "linear-mimo.toml")
    control = build_controller(problem, "filter")
    fast = simulate(problem, control, t_final=3.0)
    reference = clarabel_every_period(monkeypatch, problem, control, t_final=3.0)
    agreement = compare(fast, reference)
    assert agreement["samples"] == 3001 and agreement["max_rel"] < 1e-8
    assert fast.events == reference.events == ()
    assert np.max(np.abs(fast.mu)) < 1e3 and np.min(fast.mu) > -1e-8  # the barrier constraint held


def test_infeasible_stretches_take_the_controllers_fallbacks(monkeypatch):
    text = (PROBLEMS / "linear-mimo.toml").read_text().replace(
        "[dynamics]", '[inputs]\nbounds = { u1 = [-2, 2], u2 = [-3, 3] }\n\n[dynamics]')
    problem = problem_from_text(text, source="mimo.toml")
    fast = simulate(problem, "filter", t_final=3.0)
    reference = clarabel_every_period(monkeypatch, problem, "filter", t_final=3.0)
    assert reference.qp_infeasible > 100  # the box makes the QP infeasible for a while
    assert fast.qp_infeasible == reference.qp_infeasible and fast.events == reference.events
    assert compare(fast, reference)["max_rel"] < 1e-8


def test_normal_form_does_not_read_the_input_box():
    problem = load_problem(PROBLEMS / "linear-siso-bounded.toml")
    assert problem.input_bounds
    unbounded = replace(problem, input_bounds={})
    derived, shared = normal_form(unbounded), cached_normal_form(unbounded)
    for name in ("lie_derivatives", "LgLf", "xi", "phi", "mu", "eta", "internal", "internal_x", "linear", "warnings"):
        assert getattr(derived, name) == getattr(shared, name), name
    assert shared.problem is unbounded
    assert cached_normal_form(problem).mu == derived.mu


@pytest.mark.parametrize("controller", ["designed", "clf-cbf-qp"])
def test_cartpole_mimo_qps_match_clarabel_every_period(monkeypatch, controller):
    problem = load_problem(PROBLEMS / "cartpole-mimo.toml")
    control = build_controller(problem, controller)
    fast = simulate(problem, control, t_final=1.0)
    reference = clarabel_every_period(monkeypatch, problem, control, t_final=1.0)
    assert compare(fast, reference)["max_rel"] < 1e-8 and fast.events == reference.events
