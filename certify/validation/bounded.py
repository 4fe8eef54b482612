"""Controllers under input bounds: the actuator saturates every law to the box U ([inputs] bounds).

When the problem has input bounds, every controller of certify/validation/filters.py is applied
through the saturation u_i -> min(hi_i, max(lo_i, u_i)), as a real actuator would apply it:

* ``filter`` / ``plain`` (single input, no [filter] terms): the saturated min-norm filter is exactly
  the box QP min |u - u_ref|^2 s.t. mu(x, u) = a + b u >= 0, lo <= u <= hi. The admissible set
  is the interval {u >= -a/b} ∩ [lo, hi] (b > 0; mirrored for b < 0); projecting u_ref onto it
  is clipping max(u_ref, -a/b) to [lo, hi], and when the interval is empty (the QP is infeasible,
  mu_max(x) < 0) the clip gives the endpoint that maximises mu: the least violation.
  tests/validation/test_bounded.py checks this against Clarabel's solution of the box QP.
* ``minphase``: the bounded min-phase law. For one input the saturated u gives
  mu = min(kappa(eta), mu_max(x)) whenever kappa(eta) >= mu_min(x): the barrier input kappa is
  capped at the largest mu that some u in U achieves (issue 18, item 3).
* ``reference``, ``baseline``: the same saturation.
* several inputs: each input is saturated (an actuator's behaviour); this is not the box QP's
  solution, and the description says so.

The barrier constraint is then no longer guaranteed: the run's mu (the applied mu(x, u)) is
negative where the filter was infeasible, and h may go negative (a safety event).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import casadi
import numpy as np
import sympy

from certify.analysis.casadi_lowering import to_casadi
from certify.model.problem import Problem
from certify.validation.filters import Controller, QPOutcome


@dataclass(frozen=True)
class SaturatedController(Controller):
    """A controller whose every input is saturated to [low_i, high_i] (QP laws are clipped after the solve)."""

    low: tuple[float, ...] = ()
    high: tuple[float, ...] = ()

    def solve_qp(self, x: np.ndarray) -> QPOutcome:
        outcome = super().solve_qp(x)
        return QPOutcome(np.clip(outcome.u, self.low, self.high), outcome.status, outcome.slack)


def input_limits(problem: Problem) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(low, high) per input as floats (-inf/inf where a side, or the whole input, is unbounded)."""
    box = problem.input_bounds
    pairs = [box.get(u, (-sympy.oo, sympy.oo)) for u in problem.inputs]
    return tuple(float(lo) for lo, _ in pairs), tuple(float(hi) for _, hi in pairs)


def saturate_expression(expr: sympy.Expr, low: sympy.Expr, high: sympy.Expr) -> sympy.Expr:
    """min(high, max(low, expr)), leaving out an infinite side."""
    if low != -sympy.oo:
        expr = sympy.Max(low, expr)
    if high != sympy.oo:
        expr = sympy.Min(high, expr)
    return expr


def bounded_controller(problem: Problem, control: Controller) -> Controller:
    """``control`` applied through the input saturation of the problem's box (module docstring)."""
    if not problem.input_bounds:
        return control
    low, high = input_limits(problem)
    note = (", saturated to the input bounds (for one input: the box QP's solution)" if problem.m == 1
            else ", each input saturated to its bounds (not the box QP's solution for several inputs)")
    description = control.description + note
    if not control.closed_form:
        return _saturated_qp(control, low, high, description)
    box = [problem.input_bounds.get(u, (-sympy.oo, sympy.oo)) for u in problem.inputs]
    law = tuple(saturate_expression(e, lo, hi) for e, (lo, hi) in zip(control.law_expr, box))
    system = control.system
    mapping = system.state_map(system.x_sx)
    law_sx = casadi.vertcat(*[to_casadi(e, mapping) for e in law])
    numpy_law = sympy.lambdify([problem.states], list(law), modules=["numpy"])
    return replace(control, description=description, law_expr=law,
                   law=casadi.Function(f"pi_{control.name.replace('-', '_')}_bounded", [system.x_sx], [law_sx]),
                   law_numpy=lambda x: np.asarray(numpy_law(np.asarray(x, dtype=float)), dtype=float).ravel())


def _saturated_qp(control: Controller, low, high, description: str) -> SaturatedController:
    fields = {name: getattr(control, name) for name in Controller.__dataclass_fields__}
    fields["description"] = description
    return SaturatedController(**fields, low=low, high=high)
