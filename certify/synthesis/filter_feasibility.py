"""Filter feasibility under input bounds: is the CBF condition satisfiable with u in U on the safe set?

The barrier input is affine in u (paper eq. barrier-constraint, the normal form's mu):
mu(x, u) = a(x) + b(x) u. Over a box U = prod_i [lo_i, hi_i] its largest value is

    mu_max(x) = a(x) + sum_i max(b_i(x) lo_i, b_i(x) hi_i),

so the safety filter's QP (min |u - u_ref|^2 s.t. mu(x, u) >= 0, u in U) is feasible at x iff
mu_max(x) >= 0. This module decides "mu_max >= 0 on S = {h >= 0} within the domain box" at the
problem's gamma:

* **linear systems, exactly**: a is affine in x and b constant, so mu_max(x) = p'x + p0 + beta
  with beta = sum_i max(b_i lo_i, b_i hi_i). For h = c'x + d and any t >= 0, on S
  mu_max(x) >= (p - t c)'x + p0 + beta - t d >= L(t) := p0 + beta - t d + sum_j min over the box of
  (p - t c)_j x_j (Lagrangian duality for the LP min mu_max over S, the box kept as it is).
  L is concave and piecewise linear in t with breakpoints t = p_j / c_j, so its maximum over
  t >= 0 is at t = 0 or at a breakpoint: an exact rational search. L(t*) >= 0 is the certificate
  (one rational number, re-checked by ``certify check``). Otherwise the LP's minimiser (with a
  small margin inside S, rounded to rationals) is a witness state where no admissible u meets
  the CBF condition, re-checked exactly.
* **other systems, on the cascade's safe set S_phi = {phi_1, .., phi_r >= 0} within the domain**
  (the set the filter never leaves while it is feasible, smaller than S; ``"set": "cascade"``): a
  witness search (multi-start SLSQP of mu_max over S_phi), re-checked with exact rational states
  and sympy's certified evaluation (**refuted**); otherwise an interval subdivision proof that
  mu_max >= 0 on every cell of S_phi (certify/analysis/interval_cover.py, outward-rounded interval
  enclosures of the exact expressions: **certified**); otherwise ``inconclusive``.

The result is the certificate's ``input_bounds`` section; certify/certificate/input_bounds.py
re-proves it from the file alone.
"""

from __future__ import annotations

from fractions import Fraction
from typing import Any

import numpy as np
import sympy

from certify.analysis.normal_form import NormalForm
from certify.model.input_bounds import box_json, mu_max_terms

WITNESS_MARGIN = 1e-6
"""How far inside S (in h and in the domain box) a witness is placed before rounding to rationals."""
UNBOUNDED_STATE = 1e6
"""Box half-width the witness LP uses for a state the domain leaves unbounded."""
STARTS = 40
"""Multi-start points of the nonlinear witness search."""


def mu_parts(nf: NormalForm) -> tuple[sympy.Expr, tuple[sympy.Expr, ...]]:
    """a(x) and b(x) of mu(x, u) = a(x) + b(x) u (eq. barrier-constraint at the problem's gamma)."""
    inputs = nf.problem.inputs
    a = sympy.expand(nf.mu.subs({u: 0 for u in inputs}))
    b = tuple(sympy.expand(sympy.diff(nf.mu, u)) for u in inputs)
    return a, b


def mu_max_expression(nf: NormalForm) -> sympy.Expr:
    """mu_max(x) = a(x) + sum_i max(b_i lo_i, b_i hi_i): the largest barrier input some u in U gives."""
    a, b = mu_parts(nf)
    box = nf.problem.input_bounds
    total = a
    for b_i, u in zip(b, nf.problem.inputs):
        low, high = box.get(u, (-sympy.oo, sympy.oo))
        if b_i == 0:
            continue
        total += sympy.Max(b_i * low, b_i * high) if b_i.free_symbols else max(b_i * low, b_i * high)
    return total


def state_box(nf: NormalForm) -> list[tuple[sympy.Expr, sympy.Expr]]:
    """The domain box [lo_j, hi_j] per state (-oo/oo where [domain] bounds leave a state free)."""
    bounds = nf.problem.bounds
    return [tuple(bounds.get(x, (-sympy.oo, sympy.oo))) for x in nf.problem.states]


def lagrangian_bound(p, p0, beta, c, d, box, t) -> sympy.Expr:
    """L(t) = p0 + beta - t d + sum_j min over [lo_j, hi_j] of (p_j - t c_j) x_j (exact; -oo if unbounded)."""
    total = p0 + beta - t * d
    for p_j, c_j, (low, high) in zip(p, c, box):
        coefficient = p_j - t * c_j
        if coefficient != 0:
            total += min(coefficient * low, coefficient * high)
    return total


def affine_coefficients(expr: sympy.Expr, states) -> tuple[list[sympy.Expr], sympy.Expr]:
    """(gradient, constant) of an expression affine in the states."""
    return [sympy.diff(expr, x) for x in states], expr.subs({x: 0 for x in states})


def feasibility_section(nf: NormalForm) -> dict[str, Any] | None:
    """The certificate's ``input_bounds`` section, or None when the problem has no input bounds."""
    problem = nf.problem
    if not problem.input_bounds:
        return None
    section: dict[str, Any] = {"box": box_json(problem.input_bounds), "domain": box_json(problem.bounds),
                               "gamma": _gamma_text(nf)}
    if problem.is_linear:
        section.update(_linear_feasibility(nf))
    else:
        section.update(_nonlinear_feasibility(nf))
    return section


def _gamma_text(nf: NormalForm) -> list[str]:
    """The gamma profile the section is about (mu depends on k, so feasibility does too)."""
    return [sympy.sstr(g) for g in nf.cascade.gamma]


def _linear_feasibility(nf: NormalForm) -> dict[str, Any]:
    """The exact decision for linear systems (module docstring): a multiplier t or a witness state."""
    states = nf.problem.states
    a, b = mu_parts(nf)
    beta = mu_max_terms(b, nf.problem.input_bounds, nf.problem.inputs)
    p, p0 = affine_coefficients(a, states)
    c, d = affine_coefficients(sympy.expand(nf.problem.h), states)
    box = state_box(nf)
    candidates = [sympy.Integer(0)] + sorted({p_j / c_j for p_j, c_j in zip(p, c) if c_j != 0 and p_j / c_j > 0})
    bound, t = max(((lagrangian_bound(p, p0, beta, c, d, box, t), t) for t in candidates), key=lambda pair: pair[0])
    if bound >= 0:
        return {"verdict": "certified", "method": "linear-lagrangian", "multiplier": sympy.sstr(t),
                "lower_bound": sympy.sstr(bound),
                "reason": f"mu_max(x) >= L(t) = {sympy.sstr(bound)} >= 0 on S with the multiplier t = {t} of h"}
    witness = _linear_witness(p, c, d, box)
    return _witness_outcome(nf, witness, f"the LP bound is L(t) = {sympy.sstr(bound)} < 0 at best (t = {t})")


def _linear_witness(p, c, d, box) -> np.ndarray | None:
    """The minimiser of p'x over {c'x + d >= margin} within the (margin-shrunk) box, by an LP."""
    from scipy.optimize import linprog

    bounds = []
    for low, high in box:
        lo = -UNBOUNDED_STATE if low == -sympy.oo else float(low) + WITNESS_MARGIN
        hi = UNBOUNDED_STATE if high == sympy.oo else float(high) - WITNESS_MARGIN
        bounds.append((lo, hi))
    result = linprog(np.array(p, dtype=float), A_ub=-np.array([c], dtype=float),
                     b_ub=np.array([float(d) - WITNESS_MARGIN]), bounds=bounds, method="highs")
    return result.x if result.status == 0 else None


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

    Membership: h >= 0 (phi_1 .. phi_r >= 0 for nonlinear systems: S_phi), the domain box, every domain
    constraint >= 0, each decided by sympy on the exact rational point (``is_nonnegative``; undecidable counts
    as outside).
    """
    point = {x: sympy.Rational(v.numerator, v.denominator) for x, v in zip(nf.problem.states, witness)}
    for x, (low, high) in zip(nf.problem.states, state_box(nf)):
        if not (low <= point[x] <= high):
            return None
    for g in (cascade_set(nf) if not nf.problem.is_linear else (nf.problem.h, *nf.problem.constraints)):
        if sympy.sympify(g.subs(point)).is_nonnegative is not True:
            return None
    value = sympy.simplify(mu_max_expression(nf).subs(point))
    return value if value.is_real else None
