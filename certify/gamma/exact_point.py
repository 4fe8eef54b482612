"""The equilibrium the gamma stage shifts by: exact when the zero dynamics have an exact one there.

The zero-dynamics certificate stores eta_e and mu_e as floats. Shifting the closed loop by those floats
(sympy.Float) leaves constant terms of the order of their rounding in the flow (the "dropped constant
terms" of issue 14) whenever the true equilibrium is not a dyadic number (acc's 12501/500 is not).
Here the exact point behind the floats is recovered: q(eta, mu_e) = 0 solved exactly at mu_e read as
the exact rational it is (a rational solution within 1e-9 of eta_e), or the point on a rational curve
of equilibria that the synthesis stage chose (certify.synthesis.exact_equilibrium: rational
coordinates and mu_e, angles as 2 atan(t) with t rational, so sin and cos of the shift are exact
rationals) whose floats are exactly the stored ones. An algebraic (radical) solution that is not on
such a curve is not used: its Cardano form would have to be simplified symbolically through every
product of the flow; the float point is kept then (docs/limitations.md).
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import sympy

from certify.analysis.normal_form import NormalForm
from certify.errors import CertifyError

_CACHE: dict[tuple, tuple[tuple[sympy.Expr, ...], sympy.Expr] | None] = {}


def exact_shift(nf: NormalForm, eta_e: np.ndarray, mu_e: float) -> tuple[list[sympy.Expr], sympy.Expr, bool]:
    """(eta_e, mu_e, exact?) as sympy numbers: the rational equilibrium at the exact mu_e, else the floats."""
    key = (nf.problem.name, str(getattr(nf, "internal_xi", None)), str(getattr(nf, "internal_x", None)),
           tuple(float(v) for v in eta_e), float(mu_e))
    if key not in _CACHE:
        _CACHE[key] = _rational_point(nf, eta_e, mu_e)
    found = _CACHE[key]
    if found is None:
        return [sympy.Float(float(v)) for v in eta_e], sympy.Float(float(mu_e)), False
    return list(found[0]), found[1], True


def _rational_point(nf: NormalForm, eta_e: np.ndarray, mu_e: float):
    from certify.analysis.zero_dynamics import zero_dynamics
    from certify.synthesis.exact_equilibrium import rational_equilibrium
    from certify.synthesis.nonlinear import _exact_equilibria

    if not len(eta_e):
        return None
    try:
        zd = zero_dynamics(nf)
    except CertifyError:
        return None
    if len(zd.eta) != len(eta_e) or zd.leftover or zd.manifold:
        return None
    mu = sympy.Rational(float(mu_e))
    scale = max(1.0, float(np.abs(np.asarray(eta_e, dtype=float)).max()))
    for point in _exact_equilibria(zd, mu):
        if all(isinstance(v, sympy.Rational) for v in point) and \
                max(abs(float(v) - float(x)) for v, x in zip(point, eta_e)) <= 1e-9 * scale:
            return tuple(point), mu
    on_curve = rational_equilibrium(zd, [float(v) for v in eta_e], float(mu_e), same_floats=True)
    if on_curve is not None:
        return on_curve.eta, on_curve.mu
    return None


def circle_point(nf: NormalForm, eta_e) -> list[sympy.Expr]:
    """A point near the float eta_e at which a recast loop has exact rational coefficients (issue 14): each angle
    (an eta coordinate inside a sin or cos of the internal dynamics) as 2 atan(t), t the 64-bit rational nearest
    tan(eta_e / 2) (so sin and cos of it, 2t / (1 + t^2) and (1 - t^2) / (1 + t^2), are rational: a rational
    point on the circle), every other coordinate the exact rational its float is. It is no rest point: the
    loop rebuilt there keeps its offset F(0) apart (certify.certificate.robust_composite)."""
    import mpmath

    from certify.analysis.enclosure import exact_of

    solved = {state: value for state, value in nf.inversion.solved.items() if value in nf.eta_symbols}
    angles: set = set()
    for expr in [*(nf.internal_xi or ()), *(nf.internal_x or ())]:
        expr = sympy.sympify(expr)
        for atom in expr.atoms(sympy.sin, sympy.cos, sympy.tan):
            angles |= {solved.get(v, v) for v in atom.args[0].free_symbols}
    out = []
    for symbol, value in zip(nf.eta_symbols, eta_e):
        exact = sympy.Rational(float(value))
        if symbol in angles:
            with mpmath.workprec(64):
                t = exact_of(mpmath.tan(mpmath.mpf(float(value)) / 2))
            exact = 2 * sympy.atan(sympy.Rational(t.numerator, t.denominator))
        out.append(exact)
    return out


SIMPLE_DENOMINATOR = 10**6
"""The largest denominator of the simple rationals tried by ``rest_circle_point``."""


def rest_circle_point(nf: NormalForm, eta_e) -> list[sympy.Expr]:
    """A candidate exact rest point behind the float eta_e of a recast loop (issue 14): each angle as 2 atan(t), t the
    rational of denominator <= 10^6 nearest tan(eta_e / 2), every other coordinate the rational of denominator
    <= 10^6 nearest its float, each kept only within 1e-9 of the stored float (else the angle's 64-bit t of
    ``circle_point`` or the float read exactly; a Newton solution is not correctly rounded). A user kappa's
    equilibrium atan(3/4) = 2 atan(1/3) is found so; the caller keeps the point only if the loop rebuilt exactly
    there vanishes exactly (a proof, not a guess)."""
    import mpmath

    from certify.analysis.enclosure import exact_of

    near = circle_point(nf, eta_e)
    out = []
    for exact, value in zip(near, eta_e):
        value = float(value)
        if exact.has(sympy.atan):
            with mpmath.workdps(40):
                t = exact_of(mpmath.tan(mpmath.mpf(value) / 2)).limit_denominator(SIMPLE_DENOMINATOR)
                candidate = 2 * sympy.atan(sympy.Rational(t.numerator, t.denominator))
                same = _near(2 * mpmath.atan(mpmath.mpf(t.numerator) / t.denominator), value)
        else:
            q = Fraction(value).limit_denominator(SIMPLE_DENOMINATOR)
            candidate, same = sympy.Rational(q.numerator, q.denominator), _near(float(q), value)
        out.append(candidate if same else exact)
    return out


def _near(candidate, value: float) -> bool:
    """Whether a candidate is within 1e-9 (relative, as ``exact_shift``'s rational solutions) of a stored float."""
    return abs(float(candidate) - value) <= 1e-9 * max(1.0, abs(value))
