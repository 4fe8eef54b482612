"""Filter feasibility under input bounds: is the CBF condition satisfiable with u in U on the safe set?

The barrier input is affine in u (paper eq. barrier-constraint, the normal form's mu):
mu(x, u) = a(x) + b(x) u. Over the admissible set U (the box of ``[inputs] bounds`` and the rows
A u <= b of ``[inputs] polytope``) its largest value is

    mu_max(x) = a(x) + sigma_U(b(x)),   sigma_U(c) = max over u in U of c'u

(for a box: sum_i max(b_i lo_i, b_i hi_i); certify/model/polytope.py computes sigma_U exactly, by the
vertices of U and the dual multipliers of its rows, one path for boxes and polytopes),

so the safety filter's QP (min |u - u_ref|^2 s.t. mu(x, u) >= 0, u in U) is feasible at x iff
mu_max(x) >= 0. This module decides "mu_max >= 0 on the cascade's safe set S_phi = {phi_1, .., phi_r >= 0}
within the domain box" (phi_1 = h; the set a filter that keeps mu >= 0 never leaves, smaller than
S = {h >= 0}; ``"set": "cascade"``) at the problem's gamma:

* **linear systems, exactly**: a is affine in x and b constant, so mu_max(x) = p'x + p0 + beta
  with beta = sigma_U(b) (a vertex u* of U reaches it), and each phi_i(x) = c_i'x + d_i is affine. For any
  y >= 0, on S_phi mu_max(x) >= mu_max(x) - sum_i y_i phi_i(x) >= L(y) := p0 + beta - y'd + sum_j min
  over the box of (p - C'y)_j x_j (Lagrangian duality for the LP min mu_max over S_phi, the box kept
  as it is). L is concave and piecewise linear in y; its maximum over y >= 0 is at a vertex of the
  arrangement of y_i = 0 and (p - C'y)_j = 0: an exact rational enumeration, no solver.
  L(y*) >= 0 is the certificate (r rational multipliers, re-checked by ``certify check``).
  Otherwise the LP's minimiser (HiGHS, a small margin inside S_phi and the box, rounded to
  rationals) is a witness state where no admissible u meets the CBF condition, re-checked exactly.
  Domain constraints only shrink the set: the certificate ignores them (sound), a witness meets them.
* **other systems**: mu_max(x) = a(x) + Max over the vertices v of U of b(x)'v (exact for a bounded U, every
  polytope and every finite box; a lower bound where a box side is open, sound for a proof); a witness
  search (multi-start SLSQP of mu_max over S_phi), re-checked with exact rational states
  and sympy's certified evaluation (**refuted**); otherwise an interval subdivision proof that
  mu_max >= 0 on every cell of S_phi (certify/analysis/interval_cover.py, outward-rounded interval
  enclosures of the exact expressions: **certified**); otherwise ``inconclusive``.

The result is the certificate's ``input_bounds`` section; certify/certificate/input_bounds.py
re-proves it from the file alone.
"""

from __future__ import annotations

import itertools
import math
from fractions import Fraction
from typing import Any

import numpy as np
import sympy

from certify.analysis.normal_form import NormalForm
from certify.model import polytope as poly
from certify.model.input_bounds import box_json, input_rows, polytope_json

WITNESS_MARGIN = 1e-6
"""How far inside S (in h and in the domain box) a witness is placed before rounding to rationals."""
UNBOUNDED_STATE = 1e6
"""Box half-width the witness LP uses for a state the domain leaves unbounded."""
STARTS = 40
"""Multi-start points of the nonlinear witness search."""
MAX_VERTICES = 20000
"""Most choices of r hyperplanes the exact dual search of a linear system tries (C(n + r, r))."""


def mu_parts(nf: NormalForm) -> tuple[sympy.Expr, tuple[sympy.Expr, ...]]:
    """a(x) and b(x) of mu(x, u) = a(x) + b(x) u (eq. barrier-constraint at the problem's gamma)."""
    inputs = nf.problem.inputs
    a = sympy.expand(nf.mu.subs({u: 0 for u in inputs}))
    b = tuple(sympy.expand(sympy.diff(nf.mu, u)) for u in inputs)
    return a, b


def mu_max_expression(nf: NormalForm) -> sympy.Expr:
    """mu_max(x) = a(x) + sigma_U(b(x)): the largest barrier input some u in U gives (module docstring).

    Constant b: the exact support value (oo where U is open in a direction b uses). State-dependent b:
    Max over the vertices v of U of b(x)'v, exact for a bounded U, a lower bound otherwise."""
    a, b = mu_parts(nf)
    rows = input_rows(nf.problem)
    if not any(b_i.free_symbols for b_i in b):
        return a + poly.support(rows, b).value
    terms = [sympy.expand(sum((b_i * v_i for b_i, v_i in zip(b, v)), sympy.Integer(0)))
             for v in poly.basic_points(rows, len(b))]
    return a + (sympy.Max(*terms) if len(terms) > 1 else terms[0])


def state_box(nf: NormalForm) -> list[tuple[sympy.Expr, sympy.Expr]]:
    """The domain box [lo_j, hi_j] per state (-oo/oo where [domain] bounds leave a state free)."""
    bounds = nf.problem.bounds
    return [tuple(bounds.get(x, (-sympy.oo, sympy.oo))) for x in nf.problem.states]


def lagrangian_bound(p, p0, beta, rows, box, y) -> sympy.Expr:
    """L(y) = p0 + beta - sum_i y_i d_i + sum_j min over [lo_j, hi_j] of (p - sum_i y_i c_i)_j x_j.

    rows are the (c_i, d_i) of phi_i(x) = c_i'x + d_i. For y >= 0, mu_max(x) >= mu_max(x) - sum_i y_i phi_i(x)
    >= L(y) on S_phi within the box (exact; -oo when a nonzero coefficient meets an open side)."""
    total = p0 + beta - sum((y_i * d_i for y_i, (_, d_i) in zip(y, rows)), sympy.Integer(0))
    for j, (p_j, (low, high)) in enumerate(zip(p, box)):
        coefficient = p_j - sum((y_i * c_i[j] for y_i, (c_i, _) in zip(y, rows)), sympy.Integer(0))
        if coefficient != 0:
            total += min(coefficient * low, coefficient * high)
    return total


def best_multipliers(p, p0, beta, rows, box) -> tuple[sympy.Expr, list[sympy.Expr]] | None:
    """max over y >= 0 of L(y), exactly, with its maximiser (None if there are too many vertices to try).

    L is concave and piecewise linear; its pieces are cut by the hyperplanes y_i = 0 and
    (p - C'y)_j = 0, and y >= 0 is pointed, so a finite maximum is attained at a vertex of that
    arrangement: every choice of r independent hyperplanes is solved in rationals (no solver; r = 1
    is the breakpoint search t = p_j / c_j). By LP duality the maximum is the LP's minimum of mu_max
    over S_phi within the box whenever that set is not empty."""
    r = len(rows)
    planes = [([sympy.Integer(int(i == k)) for k in range(r)], sympy.Integer(0)) for i in range(r)]
    planes += [([c_i[j] for c_i, _ in rows], p_j) for j, p_j in enumerate(p)]
    if math.comb(len(planes), r) > MAX_VERTICES:
        return None
    best = None
    for chosen in itertools.combinations(planes, r):
        matrix = sympy.Matrix([normal for normal, _ in chosen])
        if matrix.det() == 0:
            continue
        y = list(matrix.LUsolve(sympy.Matrix([offset for _, offset in chosen])))
        if any(y_i < 0 for y_i in y):
            continue
        bound = lagrangian_bound(p, p0, beta, rows, box, y)
        if best is None or bound > best[0]:
            best = (bound, y)
    return best


def affine_coefficients(expr: sympy.Expr, states) -> tuple[list[sympy.Expr], sympy.Expr]:
    """(gradient, constant) of an expression affine in the states."""
    return [sympy.diff(expr, x) for x in states], expr.subs({x: 0 for x in states})


def feasibility_section(nf: NormalForm) -> dict[str, Any] | None:
    """The certificate's ``input_bounds`` section, or None when the problem has no input bounds."""
    problem = nf.problem
    if not problem.has_input_bounds:
        return None
    section: dict[str, Any] = {"box": box_json(problem.input_bounds), "domain": box_json(problem.bounds),
                               "gamma": _gamma_text(nf)}
    if problem.input_polytope:
        section["polytope"] = polytope_json(problem.input_polytope, problem.inputs)
    if problem.is_linear:
        section.update(_linear_feasibility(nf))
    else:
        section.update(_nonlinear_feasibility(nf))
    return section


def _gamma_text(nf: NormalForm) -> list[str]:
    """The gamma profile the section is about (mu depends on k, so feasibility does too)."""
    return [sympy.sstr(g) for g in nf.cascade.gamma]


def _linear_feasibility(nf: NormalForm) -> dict[str, Any]:
    """The exact decision for linear systems on S_phi within the box (module docstring): multipliers
    y >= 0 of phi_1 .. phi_r with L(y) >= 0, or a witness state."""
    states = nf.problem.states
    a, b = mu_parts(nf)
    support = poly.support(input_rows(nf.problem), b)
    beta = support.value
    p, p0 = affine_coefficients(a, states)
    rows = [affine_coefficients(sympy.expand(phi), states) for phi in nf.phi]
    box = state_box(nf)
    best = best_multipliers(p, p0, beta, rows, box)
    if best is None:
        return {"set": "cascade", "verdict": "inconclusive", "method": "witness-search",
                "reason": f"more than {MAX_VERTICES} vertices of the dual arrangement to try"}
    bound, y = best
    shown = ", ".join(sympy.sstr(y_i) for y_i in y)
    if bound >= 0:
        reached = {} if support.point is None else {"input_point": [sympy.sstr(v) for v in support.point]}
        return {"set": "cascade", "verdict": "certified", "method": "linear-lagrangian", **reached,
                "multipliers": [sympy.sstr(y_i) for y_i in y], "lower_bound": sympy.sstr(bound),
                "reason": f"mu_max(x) >= L(y) = {sympy.sstr(bound)} >= 0 on S_phi with the multipliers y = ({shown}) "
                          "of phi_1 .. phi_r"}
    witness = _linear_witness(p, rows, box)
    return {"set": "cascade"} | _witness_outcome(
        nf, witness, f"the LP bound is L(y) = {sympy.sstr(bound)} < 0 at best (y = ({shown}))")


def _linear_witness(p, rows, box) -> np.ndarray | None:
    """The minimiser of p'x over {phi_i(x) >= margin} within the (margin-shrunk) box, by an LP.

    A side the domain leaves open is cut at UNBOUNDED_STATE: if mu_max is unbounded below there, the
    witness lies far out, still a state of S_phi in the domain (the exact re-check decides)."""
    from scipy.optimize import linprog

    bounds = []
    for low, high in box:
        lo = -UNBOUNDED_STATE if low == -sympy.oo else float(low) + WITNESS_MARGIN
        hi = UNBOUNDED_STATE if high == sympy.oo else float(high) - WITNESS_MARGIN
        bounds.append((lo, hi))
    result = linprog(np.array(p, dtype=float), A_ub=-np.array([c for c, _ in rows], dtype=float),
                     b_ub=np.array([float(d) - WITNESS_MARGIN for _, d in rows]), bounds=bounds, method="highs")
    if result.status != 0:
        return None
    for j, (lo, hi) in enumerate(bounds):  # a state neither mu_max nor S_phi involves: the simplest value
        if p[j] == 0 and all(c[j] == 0 for c, _ in rows):
            result.x[j] = min(max(0.0, lo), hi)
    return result.x


def cascade_set(nf: NormalForm) -> list[sympy.Expr]:
    """The inequalities of the cascade's safe set S_phi = {phi_1 >= 0, .., phi_r >= 0} and the domain's
    constraints (phi_1 = h): the set a filter that keeps mu >= 0 never leaves (paper, cascading form)."""
    return [*nf.phi, *nf.problem.constraints]


def _nonlinear_feasibility(nf: NormalForm) -> dict[str, Any]:
    """On S_phi within the domain box: a witness (multi-start SLSQP), else an interval subdivision proof."""
    from scipy.optimize import minimize

    states = nf.problem.states
    mu_max = sympy.lambdify([states], mu_max_expression(nf), modules=["numpy"])
    cascade = sympy.lambdify([states], cascade_set(nf), modules=["numpy"])
    box = [(-10.0 if lo == -sympy.oo else float(lo), 10.0 if hi == sympy.oo else float(hi)) for lo, hi in state_box(nf)]
    rng = np.random.default_rng(18)
    best = None
    for start in rng.uniform([lo for lo, _ in box], [hi for _, hi in box], size=(STARTS, len(box))):
        shrunk = [(lo + WITNESS_MARGIN, hi - WITNESS_MARGIN) for lo, hi in box]
        result = minimize(lambda x: float(mu_max(x)), start, method="SLSQP", bounds=shrunk,
                          constraints=[{"type": "ineq", "fun": lambda x: np.array(cascade(x), dtype=float).ravel()
                                        - WITNESS_MARGIN}])
        if min(cascade(result.x)) > 0 and (best is None or mu_max(result.x) < mu_max(best)):
            best = result.x
    if best is not None and float(mu_max(best)) < 0:
        return {"set": "cascade"} | _witness_outcome(nf, best, "a multi-start search found a state of S_phi where "
                                                               "mu_max < 0")
    return {"set": "cascade"} | _interval_cover(nf)


def _interval_cover(nf: NormalForm) -> dict[str, Any]:
    """mu_max >= 0 on S_phi within the domain box by interval subdivision (certify.analysis.interval_cover)."""
    from certify.analysis.interval_cover import search

    expressions = [mu_max_expression(nf), *cascade_set(nf)]
    used = [x for x in nf.problem.states if any(x in e.free_symbols for e in expressions)]
    box = [b for x, b in zip(nf.problem.states, state_box(nf)) if x in used]
    why = f"no state with mu_max < 0 found by {STARTS} SLSQP starts on S_phi within the domain"
    if any(not (lo.is_finite and hi.is_finite) for lo, hi in box):
        return {"verdict": "inconclusive", "method": "witness-search",
                "reason": f"{why}; the interval proof needs finite domain bounds on {', '.join(map(str, used))}"}
    try:
        proof = search(expressions[0], expressions[1:], used, box)
    except ValueError as error:
        proof, why = None, f"{why}; no interval enclosure ({error})"
    if proof is None:
        return {"verdict": "inconclusive", "method": "witness-search",
                "reason": f"{why}, and no interval subdivision proof of mu_max >= 0 was found"}
    return {"verdict": "certified", "method": "interval-cover", "variables": [str(x) for x in used], "proof": proof,
            "leaves": proof.count("O") + proof.count("F"),
            "reason": f"mu_max >= 0 on every cell of S_phi of an interval subdivision ({proof.count('F')} cells "
                      f"proved feasible, {proof.count('O')} outside S_phi)"}


def _witness_outcome(nf: NormalForm, witness: np.ndarray | None, why: str) -> dict[str, Any]:
    """Round a candidate witness to rationals and keep it only if it passes the exact test."""
    if witness is None:
        return {"verdict": "inconclusive", "method": "witness-search",
                "reason": f"{why}, but no witness state was found (is S within the domain empty?)"}
    for denominator in (10**3, 10**6, 10**9):  # the simplest rounding that passes the exact test
        exact = [Fraction(float(v)).limit_denominator(denominator) for v in witness]
        value = exact_witness_value(nf, exact)
        if value is not None and value.is_negative is True:
            break
    if value is None or value.is_negative is not True:
        return {"verdict": "inconclusive", "method": "witness-search",
                "reason": f"{why}, but the rounded witness failed the exact re-check (outside S, the "
                          "domain or its constraints, or mu_max >= 0 there)"}
    claimed = value if value.is_Rational else sympy.Rational(float(value) / 2)  # a rational bound above it
    if not bool(value <= claimed < 0):
        return {"verdict": "inconclusive", "method": "witness-search", "reason": f"{why}, but no rational bound "
                "on mu_max at the rounded witness was found"}
    return {"verdict": "refuted", "method": "witness-state", "witness": [str(v) for v in exact],
            "mu_max_at_witness": sympy.sstr(claimed),
            "reason": f"{why}; at the witness state mu_max = {float(value):.6g} < 0: no u in U meets the "
                      "CBF condition there"}


def exact_witness_value(nf: NormalForm, witness: list[Fraction]) -> sympy.Expr | None:
    """mu_max at a rational state, exactly, or None if the state is not in S within the domain.

    Membership: phi_1 .. phi_r >= 0 (S_phi; phi_1 = h), the domain box, every domain
    constraint >= 0, each decided by sympy on the exact rational point (``is_nonnegative``; undecidable counts
    as outside).
    """
    point = {x: sympy.Rational(v.numerator, v.denominator) for x, v in zip(nf.problem.states, witness)}
    for x, (low, high) in zip(nf.problem.states, state_box(nf)):
        if not (low <= point[x] <= high):
            return None
    for g in cascade_set(nf):
        if sympy.sympify(g.subs(point)).is_nonnegative is not True:
            return None
    a, b = mu_parts(nf)
    try:  # the exact support value at the point (not the vertex Max: a lower bound where U is open)
        value = sympy.simplify(a.subs(point) + poly.support(input_rows(nf.problem),
                                                            [sympy.simplify(b_i.subs(point)) for b_i in b]).value)
    except ValueError:  # a sign sympy cannot decide: no witness
        return None
    return value if value.is_real else None
