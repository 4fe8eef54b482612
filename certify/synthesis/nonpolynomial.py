"""Global certificates for scalar zero dynamics with exp and sin/cos of a shifted or scaled argument.

For eta' = q(eta, mu_e) = p0 + p1 eta + sum_j c_j g_j(a_j eta + b_j), g_j in {sin, cos, exp}, the
sector (secant) bound

    (q(eta) - q(eta_e)) / (eta - eta_e) <= p1 + sum_j B_j =: -rate   for every eta != eta_e

makes V = (eta - eta_e)^2 decrease globally: V' = 2 (eta - eta_e)(q(eta) - q(eta_e)) <= -2 rate V. Each
term's bound B_j is an upper bound of c_j a_j S_j, S_j the secant slope of g_j at the argument
u_e = a_j eta_e + b_j:

* exp: S > 0 (exp is increasing): B = 0 when c a < 0; c a > 0 is refused (no finite upper bound);
* sin (cos u = sin(u + pi/2)): S(d) = cos(u_e + d/2) sinc(d/2) with d = u - u_e; |S| <= 2/D for
  |d| >= D, and on a partition of [-D, D] into cells the product of interval enclosures of cos
  (Lipschitz 1 around the cell's midpoint) and sinc (monotone on [0, pi], |sinc x| <= 1/|x| beyond)
  bounds S from both sides. The enclosures are widened by the centre's uncertainty CENTER_SLACK
  (so the bound holds for the true equilibrium near eta_e) and by ROUNDING_SLACK.

The equilibrium is numerical: |q(eta_e)| = r, and since q decreases with slope <= -rate, the true
equilibrium lies within r / rate of eta_e (intermediate values); the certificate requires
r / rate <= CENTER_SLACK. ``certify check`` recomputes the bound from the zero dynamics alone
(certify.certificate.sector).
"""

from __future__ import annotations

import math

import numpy as np
import sympy

from certify.analysis.zero_dynamics import MU

TAIL = 40.0
CELLS = 8000
CENTER_SLACK = 1e-6
ROUNDING_SLACK = 1e-9
SMALLEST_RATE = 1e-4


def decompose(q: sympy.Expr, eta: sympy.Symbol):
    """(p0, p1, [(kind, c, a, b), ...]) with q = p0 + p1 eta + sum c g(a eta + b), or None if q has another form."""
    p0, p1, terms = 0.0, 0.0, []
    for term in sympy.Add.make_args(sympy.expand(q)):
        if not term.has(eta):
            p0 += float(term)
            continue
        if term.is_polynomial(eta):
            poly = sympy.Poly(term, eta)
            if poly.degree() != 1:
                return None
            p1 += float(poly.coeff_monomial(eta))
            continue
        coefficient, rest = term.as_independent(eta, as_Add=False)
        if not isinstance(rest, (sympy.sin, sympy.cos, sympy.exp)):
            return None
        argument = rest.args[0]
        if not argument.is_polynomial(eta) or sympy.Poly(argument, eta).degree() != 1:
            return None
        a = float(sympy.Poly(argument, eta).coeff_monomial(eta))
        b = float(argument.subs(eta, 0))
        kind = type(rest).__name__
        if kind == "cos":
            kind, b = "sin", b + math.pi / 2
        terms.append((kind, float(coefficient), a, b))
    return p0, p1, terms


def sin_secant_range(u_e: float, slack: float) -> tuple[float, float]:
    """[lower, upper] of S(d) = (sin(u + d) - sin(u)) / d over d != 0 and |u - u_e| <= slack (module docstring)."""
    edges = np.linspace(-TAIL, TAIL, CELLS + 1)
    lo, hi = edges[:-1], edges[1:]
    half = (hi - lo) / 4 + slack  # |cos(u + d/2) - cos(u_e + mid/2)| <= |d - mid|/2 + |u - u_e|
    middle = np.cos(u_e + (lo + hi) / 4)
    c_lo, c_hi = np.clip(middle - half, -1, 1), np.clip(middle + half, -1, 1)
    x_lo = np.where((lo < 0) & (hi > 0), 0.0, np.minimum(np.abs(lo), np.abs(hi)) / 2)
    x_hi = np.maximum(np.abs(lo), np.abs(hi)) / 2
    with np.errstate(divide="ignore", invalid="ignore"):
        s_hi = np.where(x_lo <= 0, 1.0, np.where(x_lo < math.pi, np.sin(x_lo) / x_lo, 1.0 / x_lo))
        s_hi = np.maximum(s_hi, np.where(x_hi > math.pi, 1.0 / np.maximum(x_lo, math.pi), -np.inf))
        s_lo = np.where(x_hi <= math.pi, np.sin(x_hi) / x_hi, -1.0 / np.maximum(x_lo, math.pi))
    corners = np.stack([c_lo * s_lo, c_lo * s_hi, c_hi * s_lo, c_hi * s_hi])
    tail = 2.0 / TAIL
    upper = max(float(corners.max()), tail) + ROUNDING_SLACK
    lower = min(float(corners.min()), -tail) - ROUNDING_SLACK
    return lower, upper


def sector_rate(q_fixed: sympy.Expr, eta: sympy.Symbol, eta_e: float) -> tuple[float, list[dict]] | None:
    """rate with (q(eta) - q(eta_e)) / (eta - eta_e) <= -rate globally, and each term's bound; None if not proved."""
    parts = decompose(q_fixed, eta)
    if parts is None:
        return None
    _, p1, terms = parts
    total, bounds = p1, []
    for kind, c, a, b in terms:
        if kind == "exp":
            if c * a >= 0:
                return None
            bound = 0.0
        else:
            lower, upper = sin_secant_range(a * eta_e + b, abs(a) * CENTER_SLACK)
            bound = c * a * (upper if c * a > 0 else lower)
        bounds.append({"kind": kind, "c": c, "a": a, "b": b, "bound": bound})
        total += bound
    return -total, bounds


def sector_certificate(nf, zd, eq, say, base: dict):
    """The global fixed-input certificate of the module docstring for one equilibrium, or None."""
    from certify.model.certificate import Certificate
    from certify.synthesis.kappa import gamma_scaling

    if len(zd.eta) != 1 or zd.leftover or zd.manifold:
        return None
    eta = zd.eta[0]
    q_fixed = zd.q[0].subs(MU, sympy.Float(eq.mu_e))
    found = sector_rate(q_fixed, eta, float(eq.eta_e[0]))
    if found is None:
        return None
    rate, bounds = found
    residual = abs(float(q_fixed.subs(eta, sympy.Float(eq.eta_e[0]))))
    if rate < SMALLEST_RATE or residual / rate > CENTER_SLACK:
        return None
    say(f"{nf.problem.name}: sector bound: the secant slope of q is <= {-rate:.4g} everywhere (global)")
    eta_e = float(eq.eta_e[0])
    names = ("w1",)
    from certify.sos import Polynomial

    w1 = Polynomial.variables_of(names)[0]
    V = w1 * w1
    text = "; ".join(f"{b['c']:.4g} {b['kind']}({b['a']:.4g} eta + {b['b']:.4g}): secant <= {b['bound']:.4g}"
                     for b in bounds)
    return Certificate(
        problem=nf.problem.name, verdict="certified", condition="fixed-input", method="sector-fixed-input",
        reason=(f"with the constant virtual input mu_e = {eq.mu_e:.6g} the zero dynamics {eta}' = {sympy.sstr(zd.q[0])} "
                f"have the equilibrium eta_e = {eta_e:.6g} (within {residual / rate:.1e} of the true one), and the "
                f"secant slope of q is <= {-rate:.4g} for every eta ({text}; interval enclosures of the secants, "
                f"re-computed by certify check), so V = (eta - eta_e)^2 decreases at rate {2 * rate:.4g} V from every "
                "internal state (Def. 3, global)"),
        mu_e=eq.mu_e, eta_e=[eta_e],
        kappa={"kind": "constant", "expression": f"{eq.mu_e:.12g}", "mu_e": eq.mu_e, "gamma_scaling": gamma_scaling(nf)},
        V={"kind": "polynomial", "variables": list(names), "z_of_eta": {"w1": str(eta)}, "z_e": [eta_e],
           "shift": {"w1": eta_e}, "expression": "w1**2", "polynomial": V.to_dict(), "degree": 2},
        constants={"alpha1": 1.0, "alpha2": 1.0, "alpha3": 2.0, "alpha4": 2 * rate,
                   "alpha_method": "V = (eta - eta_e)^2 exactly; alpha4 = 2 rate from the sector bound"},
        region={"kind": "global", "rho": None, "description": "all of R"},
        proof={"rate": rate, "terms": bounds, "tail": TAIL, "cells": CELLS, "center_slack": CENTER_SLACK,
               "statement": "(q(eta) - q(eta_e)) / (eta - eta_e) <= -rate for every eta, from the affine part and an "
                            "interval bound of each exp / sin / cos term's secant"},
        **{k: v for k, v in base.items() if k != "problem"})
