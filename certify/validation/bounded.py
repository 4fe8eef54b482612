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
* QP laws ([filter] equalities, a CLF): the box is added to their QP as constraints
  (``SaturatedController``); where the box makes it infeasible the CLF is dropped first, then the
  unbounded solution is saturated and the period counts as infeasible.
* a polytope ([inputs] polytope): ``PolytopeController``: the min-norm filter solves its QP with every row
  of U (infeasible: U's vertex where mu is largest); every other law is projected onto U.
* several inputs: ``filter`` / ``plain`` without [filter] terms solve the box QP with Clarabel at
  each control period (``BoxQPController``; when it is infeasible the vertex of U that maximises
  mu is applied and the period is counted as infeasible); every other law is saturated input by
  input (an actuator's behaviour, not a QP's solution), and the description says so.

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
from certify.validation.filters import Controller, QPOutcome, build_controller


@dataclass(frozen=True)
class SaturatedController(Controller):
    """A QP law ([filter] equalities, a CLF) solved with the input box as constraints of the QP.

    When the box makes it infeasible: a CLF is dropped first (safety kept, as without bounds); if the
    barrier constraint, the equalities and the box still conflict, the unbounded QP's solution is
    saturated to the box (the least an actuator can do) and the period counts as infeasible.
    """

    low: tuple[float, ...] = ()
    high: tuple[float, ...] = ()

    def solve_qp(self, x: np.ndarray) -> QPOutcome:
        from certify.validation.filters import QPData, _solve_filter_qp

        data = self.unpack(np.asarray(self.qp_data(x)).ravel())
        box = (np.array(self.low, dtype=float), np.array(self.high, dtype=float))
        outcome = _solve_filter_qp(data, self.clf_rate, self.clf_relaxed, self.slack_weight, box)
        if outcome.status == "infeasible" and data.V is not None:
            relaxed = QPData(data.u_ref, data.mu0, data.a, data.E, data.e0, None, None, None)
            outcome = _solve_filter_qp(relaxed, self.clf_rate, True, self.slack_weight, box)
            if outcome.status == "solved":
                return QPOutcome(outcome.u, "infeasible")
        if outcome.status == "solved":
            return outcome
        unbounded = super().solve_qp(x)
        return QPOutcome(np.clip(unbounded.u, self.low, self.high), "infeasible", unbounded.slack)


@dataclass(frozen=True)
class BoxQPController(Controller):
    """The min-norm CBF filter with the input box: min |u - u_ref|^2 s.t. mu(x, u) >= 0, low <= u <= high.

    ``parts`` (casadi, x -> [u_ref; mu(x, 0); L_g L_f^(r-1) h(x)']) gives the QP data, mu being affine in u.
    """

    low: tuple[float, ...] = ()
    high: tuple[float, ...] = ()
    parts: casadi.Function | None = None

    def solve_qp(self, x: np.ndarray) -> QPOutcome:
        m = len(self.low)
        values = np.asarray(self.parts(x), dtype=float).ravel()
        u_ref, mu0, a = values[:m], values[m], values[m + 1:]
        solution = box_qp(u_ref, mu0, a, np.array(self.low), np.array(self.high))
        if solution is not None:
            return QPOutcome(solution, "solved")
        best = np.where(a > 0, self.high, self.low)  # the vertex of U where mu is largest
        return QPOutcome(np.where(np.isfinite(best), best, u_ref), "infeasible")


def box_qp(u_ref: np.ndarray, mu0: float, a: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray | None:
    """Clarabel's solution of min |u - u_ref|^2 s.t. mu0 + a u >= 0, low <= u <= high (None if infeasible)."""
    m = len(u_ref)
    rows, rhs = [], []
    for i in range(m):
        unit = np.eye(m)[i]
        if np.isfinite(high[i]):
            rows.append(unit)
            rhs.append(high[i])
        if np.isfinite(low[i]):
            rows.append(-unit)
            rhs.append(-low[i])
    return polytope_qp(u_ref, mu0, a, np.array(rows).reshape(-1, m), np.array(rhs, dtype=float))


def polytope_qp(u_ref: np.ndarray, mu0: float | None, a: np.ndarray | None, rows: np.ndarray,
                sides: np.ndarray) -> np.ndarray | None:
    """Clarabel's solution of min |u - u_ref|^2 s.t. mu0 + a u >= 0 (left out when a is None), rows u <= sides
    (None if infeasible). Without the barrier row it is the projection of u_ref onto U."""
    import clarabel
    import scipy.sparse

    m = len(u_ref)
    matrix = np.vstack([[-np.asarray(a, dtype=float)], rows]) if a is not None else rows
    rhs = np.concatenate([[mu0], sides]) if a is not None else sides
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-10  # as the filter QPs (filters.py)
    solver = clarabel.DefaultSolver(scipy.sparse.csc_matrix(2.0 * np.eye(m)), -2.0 * np.asarray(u_ref, dtype=float),
                                    scipy.sparse.csc_matrix(matrix), np.asarray(rhs, dtype=float),
                                    [clarabel.NonnegativeConeT(len(rhs))], settings)
    solution = solver.solve()
    return np.array(solution.x[:m], dtype=float) if str(solution.status) in ("Solved", "AlmostSolved") else None


@dataclass(frozen=True)
class PolytopeController(Controller):
    """A law under a polytope U = {A u <= b} ([inputs] polytope with the box's sides as rows).

    ``parts`` given (the min-norm ``filter`` / ``plain``): the QP min |u - u_ref|^2 s.t. mu(x, u) >= 0, u in U;
    infeasible: the vertex of U where mu is largest (the period counts as infeasible). Otherwise ``inner``'s u
    projected onto U (the coupled actuator limit's least change), reported as saturated when it moved."""

    rows: tuple[tuple[float, ...], ...] = ()
    sides: tuple[float, ...] = ()
    vertices: tuple[tuple[float, ...], ...] = ()
    parts: casadi.Function | None = None
    inner: Controller | None = None

    def solve_qp(self, x: np.ndarray) -> QPOutcome:
        m = self.system.problem.m
        rows, sides = np.array(self.rows, dtype=float), np.array(self.sides, dtype=float)
        if self.parts is not None:
            values = np.asarray(self.parts(x), dtype=float).ravel()
            u_ref, mu0, a = values[:m], values[m], values[m + 1:]
            solution = polytope_qp(u_ref, mu0, a, rows, sides)
            if solution is not None:
                return QPOutcome(solution, "solved")
            vertices = np.array(self.vertices, dtype=float)
            return QPOutcome(vertices[int(np.argmax(vertices @ a))], "infeasible")
        u = self.inner(x)
        if np.all(rows @ u <= sides + 1e-12):
            return QPOutcome(u, "solved")
        projected = polytope_qp(u, None, None, rows, sides)
        return QPOutcome(projected if projected is not None else u, "solved" if projected is not None else "failed")


def _polytope_controller(problem: Problem, control: Controller) -> PolytopeController:
    """``control`` under the problem's polytope U (``PolytopeController``)."""
    from certify.model import polytope as poly
    from certify.model.input_bounds import input_rows

    exact = input_rows(problem)
    fields = {name: getattr(control, name) for name in Controller.__dataclass_fields__}
    fields.update(law=None, law_numpy=None, law_expr=None, qp_data=None)
    parts = None
    if control.name in ("filter", "plain") and control.closed_form:
        parts = _filter_parts(problem, control)
        fields["description"] = control.description.replace("(closed form)", "") + " as the QP with the input polytope"
    else:
        fields["description"] = control.description + ", projected onto the input polytope U (coupled limits)"
    return PolytopeController(**fields, rows=tuple(tuple(float(v) for v in a) for a, _ in exact),
                              sides=tuple(float(b) for _, b in exact), parts=parts, inner=None if parts else control,
                              vertices=tuple(tuple(float(v) for v in p) for p in poly.basic_points(exact, problem.m)))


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
    if not problem.has_input_bounds:
        return control
    if problem.input_polytope:
        return _polytope_controller(problem, control)
    low, high = input_limits(problem)
    note = (", saturated to the input bounds (for one input: the box QP's solution)" if problem.m == 1
            else ", each input saturated to its bounds (not the box QP's solution for several inputs)")
    if not control.closed_form:
        note = ", solved with the input bounds as constraints of its QP (saturated where that QP is infeasible)"
    description = control.description + note
    if problem.m > 1 and control.name in ("filter", "plain") and control.closed_form:
        return _box_qp_controller(problem, control, low, high)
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


def _box_qp_controller(problem: Problem, control: Controller, low, high) -> BoxQPController:
    """The min-norm filter of several inputs as the box QP (module docstring)."""
    fields = {name: getattr(control, name) for name in Controller.__dataclass_fields__}
    fields.update(description=control.description.replace("(closed form)", "") + " as the QP with the input box",
                  law=None, law_numpy=None, law_expr=None)
    return BoxQPController(**fields, low=low, high=high, parts=_filter_parts(problem, control))


def _filter_parts(problem: Problem, control: Controller) -> casadi.Function:
    """x -> [u_ref; mu(x, 0); L_g L_f^(r-1) h(x)'], the min-norm filter QP's data (mu is affine in u)."""
    system = control.system
    reference = build_controller(problem, "reference", system=system)
    x = system.x_sx
    return casadi.Function("filter_qp_parts", [x], [casadi.vertcat(
        reference.law(x), system.mu(x, casadi.DM.zeros(problem.m)), system.LgLf(x).T)])
