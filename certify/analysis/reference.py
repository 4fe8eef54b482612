"""The reference policy pi_ref(x) of [reference]: user expressions, or an LQR design about x_e."""

from __future__ import annotations

import numpy as np
import scipy.linalg
import sympy

from certify.errors import ProblemError
from certify.model.problem import Problem


def lqr_gain(problem: Problem) -> np.ndarray:
    """K of u = -K (x - x_e) from the continuous Riccati equation (scipy solve_continuous_are)."""
    spec = problem.reference_lqr
    if spec is None:
        raise ProblemError("no [reference] lqr table", where=problem.source, key="reference.lqr")
    if not problem.is_linear:
        raise ProblemError("an LQR reference needs linear dynamics (f affine in x, g constant)",
                           where=problem.source, key="reference.lqr")
    A = np.array(sympy.Matrix(problem.f).jacobian(problem.states), dtype=float)
    B = np.array(problem.g, dtype=float)
    Q, R = np.array(spec.Q, dtype=float), np.array(spec.R, dtype=float)
    try:
        P = scipy.linalg.solve_continuous_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as error:
        raise ProblemError(f"the LQR Riccati equation has no stabilising solution ({error}): check that (A, B) "
                           "is stabilisable and Q, R", where=problem.source, key="reference.lqr") from None
    return np.linalg.solve(R, B.T @ P)


def reference_expressions(problem: Problem) -> tuple[tuple[sympy.Expr, ...], tuple[float, ...] | None]:
    """pi_ref(x) as sympy expressions of x, and the equilibrium x_e it targets (LQR) if known."""
    if problem.reference_lqr is not None:
        K = lqr_gain(problem)
        x_e = np.array([float(v) for v in problem.reference_lqr.x_e])
        exprs = tuple(sympy.Add(*[sympy.Float(-K[j, i]) * (s - sympy.Float(x_e[i]))
                                  for i, s in enumerate(problem.states)]) for j in range(problem.m))
        return exprs, tuple(x_e)
    if problem.reference_u is not None:
        return tuple(problem.reference_u), None
    return tuple(sympy.Integer(0) for _ in problem.inputs), None
