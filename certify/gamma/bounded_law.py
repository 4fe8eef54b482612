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

U_MARGIN = 0.98
"""The steering SOS constraints ask for {W <= 1} inside the slab shrunk by this factor (room for rounding)."""


def rational(value: float) -> sympy.Rational:
    """A float as the exact rational it is."""
    return sympy.Rational(Fraction(float(value)))


def law_in_z(nf: NormalForm, loop: ClosedLoop, gamma: float, kappa_eta: sympy.Expr | None = None):
    """(N, b, z, z0) exactly: the law's input u = N(z) / b(z) at gamma, the loop's symbols z and x0's z0 (None: no x0).

    z = (w, e): phi = Gamma kappa_gamma(eta) + D w, eta = eta_e + e (eq. error-dynamics, the loop's
    coordinates), kappa_gamma = s^power kappa(eta), s = gamma / gamma_ref, all in rationals (every float read as
    the exact rational it is); kappa(eta) is ``kappa_eta`` (over the problem's eta symbols; None: the constant
    mu_e of the loop). mu = L_f^r h + L_g L_f^(r-1) h u + k(gamma)' xi = a(x) + b(x) u, so mu = kappa_gamma needs
    N = kappa_gamma - a(x(z)) and b = L_g L_f^(r-1) h (x(z)).
    """
    r = nf.relative_degree
    s = rational(gamma) / rational(loop.gamma_ref)
    cas = cascade([rational(c) * rational(loop.gamma_ref) * s for c in loop.ratios])
    D = sympy.diag(*[s**i for i in range(r)])
    eta_point, mu_value, _ = exact_shift(nf, loop.eta_e, loop.mu_e)
    eta_point = [rational(v) if isinstance(v, sympy.Float) else v for v in eta_point]
    if kappa_eta is None:
        kappa_eta = rational(mu_value) if isinstance(mu_value, sympy.Float) else mu_value
    kappa_eta = sympy.sympify(kappa_eta).xreplace({f: rational(f) for f in sympy.sympify(kappa_eta).atoms(sympy.Float)})
    z = [sympy.Symbol(name, real=True) for name in loop.variables]
    w, e = sympy.Matrix(z[:r]), z[r:]
    eta_sub = dict(zip(nf.eta_symbols, [p + ej for p, ej in zip(eta_point, e)]))
    kappa = s**loop.kappa_power * sympy.expand(kappa_eta.subs(eta_sub))
    xi = dict(zip(nf.xi_symbols, cas.T.inv() * (cas.Gamma * kappa + D * w)))
    eta = {symbol: p + ej for symbol, p, ej in zip(nf.eta_symbols, eta_point, e)}
    x = {state: expr.subs(xi).subs(eta) for state, expr in nf.inversion.solved.items()}
    a = nf.lie_derivatives[r] + sum((k * xi_x for k, xi_x in zip(cas.k, nf.xi)), sympy.Integer(0))
    numerator, denominator = sympy.expand(kappa - a.subs(x)), sympy.expand(nf.LgLf[0].subs(x))
    z0 = None
    if nf.problem.x0 is not None:
        x0 = {state: rational(v) for state, v in zip(nf.problem.states, nf.problem.x0)}
        xi0 = sympy.Matrix([sympy.expand(v.subs(x0)) for v in nf.xi])
        eta0 = [sympy.expand(v.subs(x0)) for v in nf.eta]
        kappa0 = s**loop.kappa_power * kappa_eta.subs(dict(zip(nf.eta_symbols, eta0)))
        w0 = D.inv() * (cas.T * xi0 - cas.Gamma * kappa0)
        z0 = [*[sympy.expand(v) for v in w0], *[v - p for v, p in zip(eta0, eta_point)]]
    return numerator, denominator, z, z0, x
