"""Exact polynomial recasting of trigonometric and rational dynamics (never a Taylor model).

* sin/cos of an angle theta (a coordinate of the zero dynamics) become new variables (s, c)
  on the circle s^2 + c^2 = 1, with s' = c theta', c' = -s theta'; multiple angles are
  expanded first (sin(2 theta) = 2 s c). Domain bounds lo <= theta <= hi (hi - lo < 2 pi) become
  the arc constraint sin(m) s + cos(m) c >= cos(w) + ARC_MARGIN, m = (lo + hi)/2, w = (hi - lo)/2.
* Where theta also appears bare (a joint limit, theta' = -theta + ...), theta stays a
  variable and is tied to (s, c) on its bounds by sound enclosures: |s - T_s(theta)| <= R_s and
  |c - T_c(theta)| <= R_c with Taylor polynomials T and Lagrange remainder bounds
  R = max|theta|^(k+1) / (k+1)!, written as R^2 - (s - T)^2 >= 0 (S-procedure constraints). The
  true (theta, sin theta, cos theta) satisfies them, so a certificate on the enlarged set holds
  for the true system.
* Rational terms: each expression is written N/D; the consumer multiplies through by D after
  D > 0 has been proved on the region (``Recast.denominators`` lists them; see nonlinear.py).
* Anything else non-polynomial (exp, log, sqrt, asin, abs, min/max, trig of a non-coordinate)
  is refused with a message naming the term.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import sympy

from certify.errors import CertifyError

TAYLOR_ORDER = 7
"""Degree of the Taylor polynomials of sin and cos used for a bare angle."""
ARC_MARGIN = 2.0**-40
"""cos(w) of an arc constraint is raised by this (~9e-13), so the float arc lies strictly inside the bound whatever its
rounding (certify check proves it with outward-rounded intervals, certify.certificate.recast_arcs)."""


@dataclass(frozen=True)
class Recast:
    """The polynomial form of a set of expressions in the coordinates ``original``.

    ``variables``: the new polynomial variables, in order; ``of``: each new variable as an
    expression of the original coordinates (s = sin(theta), ...); ``equalities`` (== 0) and
    ``inequalities`` (>= 0) hold for every true state in the domain; ``angles`` maps each
    recast angle to its (s, c) pair; ``bare`` lists angles kept as variables as well.
    """

    original: tuple[sympy.Symbol, ...]
    variables: tuple[sympy.Symbol, ...]
    of: dict[sympy.Symbol, sympy.Expr]
    angles: dict[sympy.Symbol, tuple[sympy.Symbol, sympy.Symbol]]
    bare: tuple[sympy.Symbol, ...]
    equalities: tuple[sympy.Expr, ...]
    inequalities: tuple[sympy.Expr, ...]
    notes: tuple[str, ...] = field(default=())

    def rewrite(self, expr: sympy.Expr) -> tuple[sympy.Expr, sympy.Expr]:
        """(N, D), polynomials in ``variables`` with expr = N / D on the domain."""
        replaced = _replace_trig(sympy.expand_trig(expr), self.angles)
        numerator, denominator = sympy.fraction(sympy.together(replaced))
        for part in (numerator, denominator):
            _require_polynomial(part, self.variables, expr)
        return sympy.expand(numerator), sympy.expand(denominator)

    def time_derivatives(self, dynamics: Mapping[sympy.Symbol, sympy.Expr]) -> dict[sympy.Symbol, sympy.Expr]:
        """d/dt of every new variable, given d/dt of the original coordinates (still unrecast)."""
        result: dict[sympy.Symbol, sympy.Expr] = {}
        for x in self.original:
            if x in self.angles:
                s, c = self.angles[x]
                result[s] = sympy.cos(x) * dynamics[x]
                result[c] = -sympy.sin(x) * dynamics[x]
                if x in self.bare:
                    result[x] = dynamics[x]
            else:
                result[x] = dynamics[x]
        return result


def recast(exprs: Sequence[sympy.Expr], coordinates: Sequence[sympy.Symbol],
           bounds: Mapping[sympy.Symbol, tuple[float, float]]) -> Recast:
    """Recast ``exprs`` (over ``coordinates``) to polynomials, as described in the module docstring."""
    coordinates = tuple(coordinates)
    expanded = [sympy.expand_trig(e) for e in exprs]
    trig_args = set()
    for e in expanded:
        for f in e.atoms(sympy.sin, sympy.cos, sympy.tan):
            trig_args.add(f.args[0])
    for arg in trig_args:
        if arg not in coordinates:
            raise CertifyError(f"cannot recast {sympy.sstr(arg)} inside sin/cos/tan exactly: only sin/cos of a single "
                               "coordinate are supported")
    _refuse_other_functions(expanded)
    angles: dict[sympy.Symbol, tuple[sympy.Symbol, sympy.Symbol]] = {}
    variables: list[sympy.Symbol] = []
    of: dict[sympy.Symbol, sympy.Expr] = {}
    equalities, inequalities, bare, notes = [], [], [], []
    for x in coordinates:
        if x not in trig_args:
            variables.append(x)
            of[x] = x
            continue
        s, c = sympy.Symbol(f"s_{x}", real=True), sympy.Symbol(f"c_{x}", real=True)
        angles[x] = (s, c)
        variables += [s, c]
        of[s], of[c] = sympy.sin(x), sympy.cos(x)
        equalities.append(s**2 + c**2 - 1)
        appears_bare = any(_bare(e, x) for e in expanded)
        if x in bounds:
            lo, hi = (float(v) for v in bounds[x])
            if hi - lo < 2 * math.pi:
                m, w = (lo + hi) / 2, (hi - lo) / 2
                inequalities.append(sympy.Float(math.sin(m)) * s + sympy.Float(math.cos(m)) * c
                                    - sympy.Float(math.cos(w) + ARC_MARGIN))
                notes.append(f"{x} in [{lo:.6g}, {hi:.6g}]: arc constraint sin(m) s + cos(m) c >= cos(w) on the circle")
        if appears_bare:
            if x not in bounds:
                raise CertifyError(f"{x} appears both inside sin/cos and on its own: give [domain] bounds for it so "
                                   "sound Taylor enclosures can tie it to (sin, cos)")
            variables.append(x)
            of[x] = x
            bare.append(x)
            radius = max(abs(float(v)) for v in bounds[x])
            for name, truth, symbol in (("sin", sympy.sin(x), s), ("cos", sympy.cos(x), c)):
                taylor = sympy.series(truth, x, 0, TAYLOR_ORDER + 1).removeO()
                remainder = radius ** (TAYLOR_ORDER + 1) / math.factorial(TAYLOR_ORDER + 1)
                inequalities.append(sympy.Float(remainder) ** 2 - (symbol - taylor) ** 2)
                notes.append(f"|{name}({x}) - T{TAYLOR_ORDER}| <= {remainder:.3g} on |{x}| <= {radius:.4g} "
                             "(Lagrange remainder): tie between the bare angle and its recast")
    return Recast(coordinates, tuple(variables), of, angles, tuple(bare), tuple(equalities), tuple(inequalities),
                  tuple(notes))


def _replace_trig(expr: sympy.Expr, angles) -> sympy.Expr:
    mapping = {}
    for x, (s, c) in angles.items():
        mapping[sympy.sin(x)] = s
        mapping[sympy.cos(x)] = c
        mapping[sympy.tan(x)] = s / c
    return expr.xreplace(mapping)


def _bare(expr: sympy.Expr, x: sympy.Symbol) -> bool:
    """Whether x occurs outside sin/cos/tan in expr."""
    stripped = expr.replace(lambda e: isinstance(e, (sympy.sin, sympy.cos, sympy.tan)), lambda e: sympy.Integer(1))
    return x in stripped.free_symbols


def _refuse_other_functions(exprs: Sequence[sympy.Expr]) -> None:
    for e in exprs:
        for f in e.atoms(sympy.Min, sympy.Max, sympy.Piecewise):
            raise CertifyError(f"cannot recast {sympy.sstr(f)} exactly as a polynomial (a piecewise term): certify "
                               "recasts sin/cos of a coordinate and rational terms only")
        for f in e.atoms(sympy.Function):
            if not isinstance(f, (sympy.sin, sympy.cos, sympy.tan)):
                raise CertifyError(f"cannot recast {sympy.sstr(f)} exactly as a polynomial: certify recasts sin/cos "
                                   "of a coordinate and rational terms only, and never Taylor-expands silently")
        for p in e.atoms(sympy.Pow):
            if p.exp.is_number and not p.exp.is_integer and p.base.free_symbols:  # sqrt(3) is a constant
                raise CertifyError(f"cannot recast {sympy.sstr(p)} (a fractional power) exactly as a polynomial")


def _require_polynomial(expr: sympy.Expr, variables, original: sympy.Expr) -> None:
    try:
        sympy.Poly(expr, *variables)
    except sympy.PolynomialError:
        raise CertifyError(f"{sympy.sstr(original)} is not polynomial after recasting") from None
    stray = expr.free_symbols - set(variables)
    if stray:
        raise CertifyError(f"{sympy.sstr(original)} depends on {', '.join(sorted(map(str, stray)))} after recasting")
