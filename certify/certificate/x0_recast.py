"""x0 in the region {W(y) <= rho} of a recast (sin, cos) closed loop, decided by interval arithmetic (issue 14).

A recast loop's composite (Theorem 2, eq. lyapunov-total) is W = y' P_exact y in the recast coordinates y: the
loop's z = (w, e) (eq. error-dynamics) with each angle e_j replaced by (sin e_j, cos e_j - 1). Here, from the file
alone: x0 is read exactly (rationals), z0 = z(x0) exactly (certify.gamma.bounded_law.x0_in_z at gamma_min, kappa
from its stored data read exactly) about the shift the loop was rebuilt at (the exact equilibrium, or an exact
circle point 2 atan(t) of certify.gamma.exact_point; the stored float eta_e read exactly where there is none),
so an angle's e0 = theta0 - a0 is kept symbolic and sin e0, cos e0 - 1 are expanded (sin and cos of 2 atan(t) are
rational) and bounded by outward-rounded intervals (certify.analysis.enclosure.interval_value). At a
Krawczyk-boxed rest point y* (the claim's W is centred there, certify.certificate.robust_composite) the value is
W(y0 - y*) for every y* in the box. W's interval and each domain / arc inequality g(y0) >= 0 of the decrease proof
(the exact ones, certify.certificate.exact_composite) decide it: inside when W's upper end is <= rho and every g's
lower end is >= 0; outside when W's lower end is > rho or some g's upper end is < 0; otherwise undecided (None,
no proved membership).
"""

from __future__ import annotations

from fractions import Fraction
from typing import Any

import mpmath
import sympy

from certify.analysis.enclosure import PRECISION_BITS, box_intervals, exact_of, interval_precision, interval_value
from certify.certificate.robust_composite import rest_point_box
from certify.gamma.bounded_law import exact_kappa, x0_in_z
from certify.sos.rational import fraction


def recast_point(data: dict[str, Any], loop) -> tuple[list, str]:
    """(the exact eta shift of the recast loop's y coordinates, how): the point its exact rebuild used (as
    certify.certificate.exact_composite picks it), else the stored float eta_e read exactly."""
    boxed = ((data.get("proof") or {}).get("equilibrium") or {}).get("kind") == "enclosure"
    built = "no exact rebuild" if loop.exact_flows is None else loop.exact_flows(require_rest=not boxed)
    if not isinstance(built, str) and len(built) > 6:
        return list(built[6]), f"eta_e = ({', '.join(map(sympy.sstr, built[6]))}) of the exact rebuild"
    return [sympy.Rational(Fraction(float(v))) for v in loop.eta_e], "the stored float eta_e read exactly"


def recast_y0(data: dict[str, Any], nf, loop) -> tuple[list[sympy.Expr], str] | str:
    """(y0 as exact sympy numbers (sin/cos of rationals kept symbolic), how), or why not (a str)."""
    composite = data["gamma"]["composite"]
    kappa = exact_kappa(nf, loop, data.get("kappa") or {})
    if isinstance(kappa, str):
        return kappa
    point, how = recast_point(data, loop)
    z0 = x0_in_z(nf, loop, float(composite["gamma"]), kappa, eta_point=point)
    recast = loop.recast
    column = dict(zip(recast.coordinates, z0))
    for x, sv, cv in recast.angles:
        column[sv] = sympy.expand_trig(sympy.sin(column[x]))
        column[cv] = sympy.expand_trig(sympy.cos(column[x])) - 1
    missing = [name for name in loop.variables if name not in column]
    if missing:
        return f"the recast variables {missing} are not rebuilt from x0"
    return [sympy.sympify(column[name]) for name in loop.variables], how


def recast_membership(data: dict[str, Any], nf, loop, link) -> tuple[bool | None, str]:
    """(inside, how) for a recast loop's composite (module docstring); how starts with "float:" when y0 or the
    domain inequalities cannot be rebuilt (the caller then decides in floats)."""
    composite = data["gamma"]["composite"]
    if loop.box and (link is None or len(link.box) != len(loop.box)):
        return None, "float: the domain and arc inequalities are not rebuilt exactly"
    found = recast_y0(data, nf, loop)
    if isinstance(found, str):
        return None, f"float: {found}"
    y0, where = found
    star = None
    if link is not None and link.offsets is not None:
        boxed = rest_point_box(data, link)
        if isinstance(boxed, str):
            return None, f"the rest point is not boxed: {boxed}"
        star = boxed
    P = [[fraction(v) for v in row] for row in composite["P_exact"]]
    rho = None if composite.get("rho") is None else Fraction(float(composite["rho"]))
    with interval_precision(PRECISION_BITS):
        y = [interval_value(v, {}) for v in y0]
        g_low = min((exact_of(_interval_at(g, y).a) for g in (link.box if loop.box else ())), default=None)
        g_high = [exact_of(_interval_at(g, y).b) for g in (link.box if loop.box else ())]
        if star is not None:
            centre = box_intervals(*star)
            y = [v - centre[s] for v, s in zip(y, star[1])]
        value = sum((mpmath.iv.mpf(P[i][j].numerator) / P[i][j].denominator * y[i] * y[j]
                     for i in range(len(y)) for j in range(len(y))), mpmath.iv.mpf(0))
        low, high = exact_of(value.a), exact_of(value.b)
    in_g = g_low is None or g_low >= 0
    if (rho is None or high <= rho) and in_g:
        inside: bool | None = True
    elif (rho is not None and low > rho) or any(h < 0 for h in g_high):
        inside = False
    else:
        inside = None
    rho_text = "none (global)" if rho is None else f"{float(rho):.9g}"
    centred = "W(y0 - y*) for every y* in the rest point box" if star is not None else "W(y0)"
    at_g = "" if g_low is None else f"; the {len(g_high)} domain/arc inequalities' least lower end {float(g_low):.9g}"
    return inside, (f"{centred} in [{float(low):.17g}, {float(high):.17g}] against rho = {rho_text}{at_g} "
                    f"(y0 = y(x0) about {where})")


def _interval_at(p, y: list):
    """A rational polynomial at an interval point (outward rounded)."""
    total = mpmath.iv.mpf(0)
    for monomial, c in p.terms.items():
        term = mpmath.iv.mpf(c.numerator) / c.denominator
        for v, e in zip(y, monomial):
            for _ in range(e):
                term = term * v
        total += term
    return total
