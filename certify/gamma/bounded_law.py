"""The min-phase law's input in the composite loop's coordinates, exactly (shared by the bounded full states).

Under mu = kappa_gamma(eta) (Theorem 2's closed loop, eq. error-dynamics) the input is u = N(z) / b(z) with
N = kappa_gamma - a(x(z)) and b = L_g L_f^(r-1) h (x(z)) (mu = a(x) + b(x) u). certify/gamma/bounded.py uses it
for linear systems (u affine in z), certify/gamma/bounded_nonlinear.py for polynomial ones.
"""

from __future__ import annotations

from fractions import Fraction

import sympy

from certify.analysis.normal_form import NormalForm, cascade
from certify.gamma.exact_point import exact_shift
from certify.gamma.loop import ClosedLoop
from certify.synthesis.bounded_polynomial import kappa_polynomial

U_MARGIN = 0.98
"""The steering SOS constraints ask for {W <= 1} inside the slab shrunk by this factor (room for rounding)."""


def rational(value: float) -> sympy.Rational:
    """A float as the exact rational it is."""
    return sympy.Rational(Fraction(float(value)))


def _frame(nf: NormalForm, loop: ClosedLoop, gamma: float, kappa_eta: sympy.Expr | None):
    """(s, cascade, D, the exact shift eta_point, kappa(eta) exact) of the loop at gamma (see ``law_in_z``)."""
    r = nf.relative_degree
    s = rational(gamma) / rational(loop.gamma_ref)
    cas = cascade([rational(c) * rational(loop.gamma_ref) * s for c in loop.ratios])
    D = sympy.diag(*[s**i for i in range(r)])
    eta_point, mu_value, _ = exact_shift(nf, loop.eta_e, loop.mu_e)
    eta_point = [rational(v) if isinstance(v, sympy.Float) else v for v in eta_point]
    if kappa_eta is None:
        kappa_eta = rational(mu_value) if isinstance(mu_value, sympy.Float) else mu_value
    kappa_eta = sympy.sympify(kappa_eta).xreplace({f: rational(f) for f in sympy.sympify(kappa_eta).atoms(sympy.Float)})
    return s, cas, D, eta_point, kappa_eta


def x0_in_z(nf: NormalForm, loop: ClosedLoop, gamma: float, kappa_eta: sympy.Expr | None = None,
            eta_point: list | None = None) -> list | None:
    """x0's coordinates z0 = (D^-1 (T xi(x0) - Gamma kappa_gamma(eta(x0))), eta(x0) - eta_e) at gamma, exactly (eq.
    error-dynamics; ``kappa_eta`` as in ``law_in_z``, which may be a Max of a saturated kappa); None: no x0.
    ``eta_point``: the exact shift eta_e the loop was rebuilt at (a recast loop's circle point 2 atan(t)), in place
    of ``exact_shift``'s."""
    if nf.problem.x0 is None:
        return None
    s, cas, D, shift, kappa = _frame(nf, loop, gamma, kappa_eta)
    return _z0(nf, loop, s, cas, D, shift if eta_point is None else list(eta_point), kappa)


def _z0(nf: NormalForm, loop: ClosedLoop, s, cas, D, eta_point, kappa_eta) -> list | None:
    if nf.problem.x0 is None:
        return None
    x0 = {state: rational(v) for state, v in zip(nf.problem.states, nf.problem.x0)}
    xi0 = sympy.Matrix([sympy.expand(v.subs(x0)) for v in nf.xi])
    eta0 = [sympy.expand(v.subs(x0)) for v in nf.eta]
    kappa0 = s**loop.kappa_power * kappa_eta.subs(dict(zip(nf.eta_symbols, eta0)))
    w0 = D.inv() * (cas.T * xi0 - cas.Gamma * kappa0)
    return [*[sympy.expand(v) for v in w0], *[v - p for v, p in zip(eta0, eta_point)]]


def law_in_z(nf: NormalForm, loop: ClosedLoop, gamma: float, kappa_eta: sympy.Expr | None = None):
    """(N, b, z, z0, x) exactly: the law's input u = N(z) / b(z) at gamma, the loop's symbols z, x0's z0 (None: no
    x0) and the states x(z).

    z = (w, e): phi = Gamma kappa_gamma(eta) + D w, eta = eta_e + e (eq. error-dynamics, the loop's
    coordinates), kappa_gamma = s^power kappa(eta), s = gamma / gamma_ref, all in rationals (every float read as
    the exact rational it is); kappa(eta) is ``kappa_eta`` (over the problem's eta symbols; None: the constant
    mu_e of the loop). mu = L_f^r h + L_g L_f^(r-1) h u + k(gamma)' xi = a(x) + b(x) u, so mu = kappa_gamma needs
    N = kappa_gamma - a(x(z)) and b = L_g L_f^(r-1) h (x(z)).
    """
    r = nf.relative_degree
    frame = _frame(nf, loop, gamma, kappa_eta)
    s, cas, D, eta_point, kappa_eta = frame
    z = [sympy.Symbol(name, real=True) for name in loop.variables]
    w, e = sympy.Matrix(z[:r]), z[r:]
    eta_sub = dict(zip(nf.eta_symbols, [p + ej for p, ej in zip(eta_point, e)]))
    kappa = s**loop.kappa_power * sympy.expand(kappa_eta.subs(eta_sub))
    xi = dict(zip(nf.xi_symbols, cas.T.inv() * (cas.Gamma * kappa + D * w)))
    eta = {symbol: p + ej for symbol, p, ej in zip(nf.eta_symbols, eta_point, e)}
    x = {state: expr.subs(xi).subs(eta) for state, expr in nf.inversion.solved.items()}
    a = nf.lie_derivatives[r] + sum((k * xi_x for k, xi_x in zip(cas.k, nf.xi)), sympy.Integer(0))
    numerator, denominator = sympy.expand(kappa - a.subs(x)), sympy.expand(nf.LgLf[0].subs(x))
    return numerator, denominator, z, _z0(nf, loop, *frame), x


def exact_kappa(nf: NormalForm, loop: ClosedLoop, kappa: dict) -> sympy.Expr | None | str:
    """kappa(eta) at the problem's gamma exactly, for ``x0_in_z`` (None: the loop's constant mu_e), or why not (a
    str): a polynomial, user or max(0, p) kappa from its data (every float read exactly), a saturated linear one as
    max(0, mu_e - K (eta - eta_e)) at the exact shift."""
    kind = kappa.get("kind")
    if kind == "constant":
        return None
    if kind in ("polynomial", "user"):
        return kappa_polynomial(kappa, nf.eta_symbols)
    if kind == "saturated-polynomial":  # max(0, p(eta)), as the loop's z uses it (certify.gamma.closed_loop)
        expr = kappa_polynomial(kappa, nf.eta_symbols)
        return expr if isinstance(expr, sympy.Max) else f"the saturated kappa {sympy.sstr(expr)} is not max(0, p)"
    if kind == "saturated-linear" and loop.K is not None:
        eta_point, mu_value, _ = exact_shift(nf, loop.eta_e, loop.mu_e)
        exact = [rational(v) if isinstance(v, sympy.Float) else v for v in eta_point]
        mu = rational(mu_value) if isinstance(mu_value, sympy.Float) else mu_value
        deviation = sum((rational(k) * (s - p) for k, s, p in zip(loop.K, nf.eta_symbols, exact)), sympy.Integer(0))
        return sympy.Max(0, mu - deviation)
    return f"a kappa of kind {kind!r} is not rebuilt exactly here"


def x0_in_sublevel(nf: NormalForm, loop: ClosedLoop, composite: dict, kappa_eta: sympy.Expr | None) -> bool:
    """x0 in {W(z) <= rho} (and in the domain box when the loop has one), exactly at the loop's shift: W(z0) =
    z0' P_exact z0 with z0 = ``x0_in_z`` at the composite's gamma, rho read exactly; the box inequalities
    (x - lo)(hi - x) >= 0 at z0 are x0's own bounds (x(z0) = x0). certify/certificate/x0_region.py re-decides it
    from the file (about the true rest point where that is a Krawczyk box)."""
    z0 = x0_in_z(nf, loop, float(composite["gamma"]), kappa_eta)
    P = sympy.Matrix([[sympy.Rational(v) for v in row] for row in composite["P_exact"]])
    Z0 = sympy.Matrix(z0)
    rho = composite.get("rho")
    inside = rho is None or bool((Z0.T * P * Z0)[0, 0] <= rational(rho))
    if loop.box:
        x0 = dict(zip(nf.problem.states, (rational(v) for v in nf.problem.x0)))
        inside = inside and all(bool(lo <= x0[state] <= hi) for state, (lo, hi) in nf.problem.bounds.items())
    return inside
