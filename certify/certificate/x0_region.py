"""x0 in the full-state region {x : W(z(x)) <= rho} (and the domain box), decided exactly (issue 14).

The gamma stage's ``x0_in_region`` says whether the problem's x0 lies in the composite certificate's region
(Theorem 2's sublevel set of W, eq. lyapunov-total). It is decided here in rational arithmetic, from the file
alone: z0 = z(x0) = (D^-1 (T xi(x0) - Gamma kappa_gamma(eta(x0))), eta(x0) - eta_e) at gamma_min read exactly
(certify.gamma.bounded_law.x0_in_z: the exact shift of the zero dynamics, or the stored float eta_e read exactly;
kappa from its stored data read exactly), W(z0) = z0' P_exact z0 against rho read exactly, and each domain box
inequality g(z0) >= 0 with g the exact polynomial the decrease proof used (certify.certificate.exact_composite).
At a Krawczyk-boxed rest point z* (the claim's W is centred there, certify.certificate.robust_composite) the
value W(z0 - z*) is bounded by interval arithmetic over the box: inside when its upper end is <= rho, outside when
its lower end is > rho, otherwise undecided (which is no membership). A recast loop (sin, cos coordinates) is
decided by interval arithmetic at y(x0) (certify.certificate.x0_recast); a kappa this module cannot rebuild
exactly is decided in floats, and the caller's line says so.
"""

from __future__ import annotations

from fractions import Fraction
from typing import Any

import mpmath
import sympy

from certify.analysis.enclosure import PRECISION_BITS, box_intervals, exact_of, interval_precision
from certify.certificate.robust_composite import rest_point_box
from certify.certificate.robust_equilibrium import point_interval
from certify.certificate.x0_recast import recast_membership
from certify.gamma.bounded_law import exact_kappa, x0_in_z
from certify.sos.rational import fraction


def x0_membership(data: dict[str, Any], nf, loop, link) -> tuple[bool | None, str]:
    """(inside, how) for the gamma section's composite (module docstring); inside is None when undecided, and how
    starts with "float:" when the exact decision is not available (the caller then decides in floats)."""
    composite = data["gamma"]["composite"]
    if loop.is_recast:
        return recast_membership(data, nf, loop, link)
    kappa = exact_kappa(nf, loop, data.get("kappa") or {})
    if isinstance(kappa, str):
        return None, f"float: {kappa}"
    if loop.box and (link is None or len(link.box) != len(loop.box)):
        return None, "float: the domain box is not rebuilt exactly"
    z0 = [sympy.Rational(v) for v in x0_in_z(nf, loop, float(composite["gamma"]), kappa)]
    z0 = [Fraction(int(v.p), int(v.q)) for v in z0]
    box = link.box if loop.box else ()
    in_box = all(_value(g, z0) >= 0 for g in box)
    P = [[fraction(v) for v in row] for row in composite["P_exact"]]
    rho = None if composite.get("rho") is None else Fraction(float(composite["rho"]))
    rho_text = "none (global)" if rho is None else f"{float(rho):.9g}"
    boxed = link is not None and link.offsets is not None
    if not boxed:
        value = sum((P[i][j] * z0[i] * z0[j] for i in range(len(z0)) for j in range(len(z0))), Fraction(0))
        inside = in_box and (rho is None or value <= rho)
        at_box = "; box inequalities exact at z0" if box else ""
        return inside, f"W(z0) = {float(value):.17g} (exact) against rho = {rho_text}{at_box}"
    found = rest_point_box(data, link)
    if isinstance(found, str):
        return None, f"the rest point is not boxed: {found}"
    enclosure, z = found
    with interval_precision(PRECISION_BITS):
        star = box_intervals(enclosure, z)
        u = [point_interval(c) - star[s] for c, s in zip(z0, z)]
        value = sum((point_interval(P[i][j]) * u[i] * u[j] for i in range(len(u)) for j in range(len(u))),
                    mpmath.iv.mpf(0))
        low, high = exact_of(value.a), exact_of(value.b)
    if rho is None or (high <= rho and in_box):
        inside: bool | None = in_box
    elif low > rho or not in_box:
        inside = False
    else:
        inside = None
    return inside, (f"W(z0 - z*) in [{float(low):.9g}, {float(high):.9g}] for every z* in the rest point box "
                    f"(interval arithmetic) against rho = {rho_text}")


def _value(p, point: list[Fraction]) -> Fraction:
    """A rational polynomial at a rational point, exactly."""
    total = Fraction(0)
    for monomial, c in p.terms.items():
        term = c
        for v, e in zip(point, monomial):
            term *= v**e
        total += term
    return total
