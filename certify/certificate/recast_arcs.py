"""A recast composite's arc constraints proved to lie inside the domain's bounds on their angles (issue 14).

A domain bound lo <= theta <= hi (hi - lo < 2 pi) of an angle the composite recasts as (s, c - 1) = (sin e,
cos e - 1), e = theta - a0 (a0 the loop's exact shift: a rational, or 2 atan(t) with t rational), enters the
S-procedure as the arc constraint g = A s + B c - K >= 0 (certify.gamma.recast_loop.rational_arc: A, B, K rational,
rounded from sin(m), cos(m) and cos(w) + a margin, m = (lo + hi) / 2 - a0, w = (hi - lo) / 2). The identities and
the region-in-domain test use that g exactly; here {g >= 0} is tied to the domain's arc. On the circle, the
half-plane {A s + B c >= K} meets it in one connected arc (or nothing, or all of it). If g < 0 at both ends
e = lo - a0 and e = hi - a0 and g > 0 at the middle e = m, that arc contains the middle and neither end, so it
lies in the open arc (lo - a0, hi - a0) that holds the middle: every state of {g >= 0} has its angle in
(lo, hi) modulo 2 pi. sin and cos of the ends are outward-rounded intervals (mpmath.iv) of the exact rationals lo,
hi and of sin a0, cos a0 (rational for 2 atan(t): 2t / (1 + t^2), (1 - t^2) / (1 + t^2)).
"""

from __future__ import annotations

from fractions import Fraction
from typing import Any

import mpmath
import sympy

from certify.analysis.enclosure import PRECISION_BITS, interval_precision
from certify.certificate.robust_equilibrium import point_interval
from certify.sos import RationalPolynomial

LINE = ("composite (recast): each arc constraint g >= 0 lies inside its domain bound lo <= angle <= hi on the circle "
        "(g < 0 at both ends and > 0 at the middle, outward-rounded intervals; a half-plane meets the circle in one "
        "arc)")


def _sin_cos(a0: sympy.Expr):
    """(sin a0, cos a0) as intervals: point intervals of the rationals for a0 = 2 atan(t), iv's for a rational a0."""
    if a0.is_Rational:
        x = point_interval(Fraction(int(a0.p), int(a0.q)))
        return mpmath.iv.sin(x), mpmath.iv.cos(x)
    t = a0 / 2
    if isinstance(t, sympy.atan) and t.args[0].is_Rational:
        t = Fraction(int(t.args[0].p), int(t.args[0].q))
        return point_interval(2 * t / (1 + t * t)), point_interval((1 - t * t) / (1 + t * t))
    raise ValueError(f"the shift {sympy.sstr(a0)} is neither rational nor 2 atan(t) with t rational")


def from_shifted_angle(a0: sympy.Expr):
    """The composite's (s, c - 1) = (sin(theta - a0), cos(theta - a0) - 1) of an angle theta (an interval)."""
    def values(x):
        sin0, cos0 = _sin_cos(a0)
        return (mpmath.iv.sin(x) * cos0 - mpmath.iv.cos(x) * sin0,
                mpmath.iv.cos(x) * cos0 + mpmath.iv.sin(x) * sin0 - 1)
    return values


def from_stored_shift(z_s: Fraction, z_c: Fraction):
    """A zero-dynamics proof's (sin theta - z_s, cos theta - z_c) of an angle theta (z_e read exactly)."""
    return lambda x: (mpmath.iv.sin(x) - point_interval(z_s), mpmath.iv.cos(x) - point_interval(z_c))


def arc_within(g: RationalPolynomial, names: list[str], s_name: str, c_name: str, lo: Fraction, hi: Fraction,
               coordinates) -> str:
    """'' when {g >= 0} on the circle lies in lo < theta < hi (module docstring), else why not; ``coordinates`` maps
    an angle theta (an interval) to the values of the variables ``s_name``, ``c_name`` (affine in sin, cos theta)."""
    i, j = names.index(s_name), names.index(c_name)
    allowed = {(0,) * len(names), tuple(int(k == i) for k in range(len(names))),
               tuple(int(k == j) for k in range(len(names)))}
    if any(m not in allowed for m, c in g.terms.items() if c):
        return f"the arc constraint of {s_name} has a term other than 1, {s_name}, {c_name}"
    with interval_precision(PRECISION_BITS):
        def at(theta: Fraction):
            s, c = coordinates(point_interval(theta))
            value = mpmath.iv.mpf(0)
            for m, coefficient in g.terms.items():
                value += point_interval(coefficient) * (s if m[i] else c if m[j] else 1)
            return value

        ends, middle = [at(lo), at(hi)], at((lo + hi) / 2)
        if not all(v.b < 0 for v in ends):
            return f"g >= 0 may reach an end of [{lo}, {hi}] (g <= {float(max(v.b for v in ends)):.3g} there)"
        if not middle.a > 0:
            return "g > 0 is not proved at the middle of the bound"
    return ""


def check_recast_arcs(data: dict[str, Any], loop, link, report) -> None:
    """The module docstring's proof for every arc constraint of the exactly rebuilt recast loop (``link.box``, the
    one the identities use); nothing is added where the loop is not rebuilt exactly (its line says so)."""
    composite = (data.get("gamma") or {}).get("composite") or {}
    if not composite.get("recast") or link is None or not link.box or loop is None or loop.exact_flows is None:
        return
    built = loop.exact_flows(require_rest=False)
    if isinstance(built, str) or len(built) < 6 or not built[5]:
        return
    names = list(composite["variables"])
    failures = []
    for k, state, lo, hi, a0, s_name, c_name in built[5]:
        try:
            why = arc_within(link.box[k], names, s_name, c_name, Fraction(int(lo.p), int(lo.q)),
                             Fraction(int(hi.p), int(hi.q)), from_shifted_angle(a0))
        except (ValueError, IndexError) as error:
            why = str(error)
        if why:
            failures.append(f"{state}: {why}")
    report.add(LINE, not failures, "; ".join(failures) if failures else
               ", ".join(f"{state} in [{sympy.sstr(lo)}, {sympy.sstr(hi)}]" for _, state, lo, hi, *_ in built[5]))
