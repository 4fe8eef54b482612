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
  and sinc (sin x / x, or its Taylor series with remainder near 0) bounds S from both sides, in
  outward-rounded interval arithmetic (mpmath.iv) from the exact coefficients (pi/2 of a cosine as
  an enclosure of pi), for every centre within CENTER_SLACK of eta_e (so the bound holds for the
  true equilibrium near eta_e). The stored rate is that interval bound rounded down: proved.

The equilibrium is numerical: |q(eta_e)| <= r (an interval bound), and since q decreases with slope
<= -rate, the true equilibrium lies within r / rate of eta_e (intermediate values); the certificate
requires r / rate <= CENTER_SLACK. ``certify check`` recomputes the bound from the zero dynamics alone
(certify.certificate.sector).
"""

from __future__ import annotations

import math

import mpmath
import sympy
from mpmath import iv

from certify.analysis.zero_dynamics import MU

TAIL = 40.0
CELLS = 8000
CENTER_SLACK = 1e-6
SMALLEST_RATE = 1e-4


def decompose(q: sympy.Expr, eta: sympy.Symbol):
    """(p0, p1, [(kind, c, a, b), ...]) with q = p0 + p1 eta + sum c g(a eta + b), or None if q has another form.

    The numbers are exact sympy numbers (rationals as parsed, pi/2 for a cosine's shift), so the interval
    bounds below start from the problem's own values, not from their float rounding.
    """
    parts = decompose_row(q, (eta,))
    if parts is None:
        return None
    p0, (p1,), terms = parts
    return p0, p1, [(kind, c, a, b) for kind, c, (a,), b in terms]


def decompose_row(q: sympy.Expr, etas: tuple[sympy.Symbol, ...]):
    """(c0, (a_1, .., a_n), [(kind, c, (l_1, .., l_n), b), ...]) with q = c0 + sum_i a_i eta_i + sum c g(l'eta + b),
    g in {sin, exp} (a cosine is the sine of its argument + pi/2), or None if q has another form.

    Exact sympy numbers throughout; an exponential's argument is kept whole (exp(eta - 1) has l = 1, b = -1).
    """
    c0, linear, terms = sympy.Integer(0), [sympy.Integer(0)] * len(etas), []
    for term in sympy.Add.make_args(sympy.expand(q, power_exp=False)):
        if not term.has(*etas):
            c0 += term
            continue
        if term.is_polynomial(*etas):
            poly = sympy.Poly(term, *etas)
            if poly.total_degree() != 1:
                return None
            linear = [a + poly.coeff_monomial(e) for a, e in zip(linear, etas)]
            continue
        coefficient, rest = term.as_independent(*etas, as_Add=False)
        if not isinstance(rest, (sympy.sin, sympy.cos, sympy.exp)):
            return None
        argument = rest.args[0]
        if not argument.is_polynomial(*etas) or sympy.Poly(argument, *etas).total_degree() != 1:
            return None
        poly = sympy.Poly(argument, *etas)
        l = tuple(poly.coeff_monomial(e) for e in etas)
        b = argument.subs({e: 0 for e in etas})
        kind = type(rest).__name__
        if kind == "cos":
            kind, b = "sin", b + sympy.pi / 2
        terms.append((kind, coefficient, l, b))
    return c0, tuple(linear), terms


def sin_secant_range(u_e, slack) -> tuple:
    """An interval [lower, upper] (mpmath.iv bounds) containing S(d) = (sin(u + d) - sin(u)) / d for every
    d != 0 and every u in [u_e - slack, u_e + slack] (``u_e``, ``slack``: intervals or exact numbers).

    S(d) = cos(u + d/2) sinc(d/2). On each of CELLS cells of [-TAIL, TAIL] the product is evaluated in
    outward-rounded interval arithmetic (mpmath.iv): cos of the interval u + d/2, and sinc of x = d/2 by
    sin(x)/x where the cell avoids |x| <= 1 and by its alternating Taylor series with remainder,
    sinc x in [1 - x^2/6, 1 - x^2/6 + x^4/120], where |x| <= 1. Beyond, |S| <= 2/|d| <= 2/TAIL.
    """
    U = iv.mpf(u_e) + iv.mpf([-1, 1]) * slack
    tail = iv.mpf(2) / TAIL
    lower, upper = -tail.b, tail.b
    step = iv.mpf(2 * TAIL) / CELLS
    for k in range(CELLS):
        D = iv.mpf([(-TAIL + k * step).a, (-TAIL + (k + 1) * step).b])
        X = D / 2
        if X.a >= -1 and X.b <= 1:
            X2 = X ** 2
            sinc = 1 - X2 / 6 + iv.mpf([0, (X2 * X2 / 120).b])
        else:
            sinc = iv.sin(X) / X
        S = iv.cos(U + X) * sinc
        lower, upper = min(lower, S.a), max(upper, S.b)
    return lower, upper


def _interval(number) -> "iv.mpf":
    """An outward-rounded interval containing an exact sympy number (rationals, pi, e, sums, products, powers,
    sin, cos, exp of such) or a float (exact as it is). Anything else raises ValueError."""
    if isinstance(number, (int, float)):
        return iv.mpf(number)
    number = sympy.sympify(number) if not isinstance(number, sympy.Basic) else number
    if isinstance(number, sympy.Integer):
        return iv.mpf(int(number))
    if isinstance(number, sympy.Rational):
        return iv.mpf(int(number.p)) / int(number.q)
    if isinstance(number, sympy.Float):
        return iv.mpf(mpmath.mpf(number._mpf_))
    if number is sympy.pi:
        return iv.pi
    if number is sympy.E:
        return iv.e
    if isinstance(number, sympy.Add):
        return sum((_interval(t) for t in number.args), iv.mpf(0))
    if isinstance(number, sympy.Mul):
        out = iv.mpf(1)
        for t in number.args:
            out = out * _interval(t)
        return out
    if isinstance(number, sympy.Pow) and number.exp.is_Integer:
        return _interval(number.base) ** int(number.exp)
    functions = {sympy.sin: iv.sin, sympy.cos: iv.cos, sympy.exp: iv.exp}
    if type(number) in functions:
        return functions[type(number)](_interval(number.args[0]))
    raise ValueError(f"no interval enclosure for {number}")


def _float_down(x) -> float:
    """The largest float <= the mpf x (a rounded-down copy that stays a valid lower bound)."""
    value = float(x)
    return value if mpmath.mpf(value) <= x else math.nextafter(value, -math.inf)


def _float_up(x) -> float:
    value = float(x)
    return value if mpmath.mpf(value) >= x else math.nextafter(value, math.inf)


def sector_rate(q_fixed: sympy.Expr, eta: sympy.Symbol, eta_e: float) -> tuple[float, list[dict]] | None:
    """rate with (q(eta) - q(eta_e)) / (eta - eta_e) <= -rate globally, and each term's bound; None if not proved.

    Every number is an outward-rounded interval (mpmath.iv) from the exact data, and the centre is every
    point within CENTER_SLACK of eta_e, so the returned float rate (rounded down) is proved, not sampled.
    """
    parts = decompose(q_fixed, eta)
    if parts is None:
        return None
    _, p1, terms = parts
    try:
        total, bounds = _interval(p1), []
        for kind, c, a, b in terms:
            ca = _interval(c) * _interval(a)
            if kind == "exp":
                if not ca.b < 0:
                    return None
                bound = iv.mpf(0)
            else:
                u_e = _interval(a) * iv.mpf(eta_e) + _interval(b)
                lower, upper = sin_secant_range(u_e, (abs(_interval(a)) * CENTER_SLACK).b)
                bound = ca * (upper if ca.a > 0 else lower if ca.b < 0 else iv.mpf([lower, upper]))
                bound = iv.mpf(bound.b)
            bounds.append({"kind": kind, "c": float(c), "a": float(a), "b": float(b), "bound": _float_up(bound.b)})
            total += bound
    except ValueError:
        return None
    return _float_down(-total.b), bounds


def equilibrium_residual(q_fixed: sympy.Expr, eta: sympy.Symbol, eta_e: float) -> float:
    """An upper bound of |q(eta_e)| in outward-rounded interval arithmetic (inf if q has no enclosure)."""
    try:
        value = _interval(q_fixed.subs(eta, sympy.Float(eta_e)))
    except ValueError:
        return math.inf
    return _float_up(max(abs(value.a), abs(value.b)))


def sector_certificate(nf, zd, eq, say, base: dict):
    """The global fixed-input certificate of the module docstring for one equilibrium, or None (several internal
    states: certify.synthesis.sector_lmi)."""
    from certify.model.certificate import Certificate

    if len(zd.eta) != 1 or zd.leftover or zd.manifold:
        return None
    eta = zd.eta[0]
    q_fixed = zd.q[0].subs(MU, sympy.Float(eq.mu_e))
    found = sector_rate(q_fixed, eta, float(eq.eta_e[0]))
    if found is None:
        return None
    rate, bounds = found
    residual = equilibrium_residual(q_fixed, eta, float(eq.eta_e[0]))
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
        kappa=constant_kappa(nf, eq.mu_e),
        V={"kind": "polynomial", "variables": list(names), "z_of_eta": {"w1": str(eta)}, "z_e": [eta_e],
           "shift": {"w1": eta_e}, "expression": "w1**2", "polynomial": V.to_dict(), "degree": 2},
        constants={"alpha1": 1.0, "alpha2": 1.0, "alpha3": 2.0, "alpha4": 2 * rate,
                   "alpha_method": "V = (eta - eta_e)^2 exactly; alpha4 = 2 rate from the sector bound"},
        region={"kind": "global", "rho": None, "description": "all of R"},
        proof={"rate": rate, "terms": bounds, "tail": TAIL, "cells": CELLS, "center_slack": CENTER_SLACK,
               "statement": "(q(eta) - q(eta_e)) / (eta - eta_e) <= -rate for every eta, from the affine part and an "
                            "interval bound of each exp / sin / cos term's secant"},
        **{k: v for k, v in base.items() if k != "problem"})


def constant_kappa(nf, mu_e: float) -> dict:
    """The certificate's kappa for the constant virtual input mu = mu_e."""
    from certify.synthesis.kappa import gamma_scaling

    return {"kind": "constant", "expression": f"{mu_e:.12g}", "mu_e": mu_e, "gamma_scaling": gamma_scaling(nf)}
