"""The composite certificate proved about the TRUE rest point of the closed loop, over its Krawczyk box (issue 14).

When the zero dynamics' equilibrium e* is irrational (carried as a Krawczyk box, certify.certificate.equilibrium),
the gamma stage shifts the closed loop (paper eq. error-dynamics) by the stored float eta_e: z = (w, e), e = eta -
eta_e. certify.certificate.exact_composite rebuilds that loop exactly (eta_e and mu_e read as the exact rationals
their floats are, s = gamma_min / gamma_ref exactly): F_exact(z) is exactly the true closed loop in z, but z = 0 is
not its rest point (F_exact(0) != 0, the ``offsets``). The identities -W'(z) . F(z) - lambda W(z) - ... = SOS
(paper eq. lyapunov-total, W' <= -lambda W) are then proved here about the true rest point, from the file alone:

1. A box Z is proved by the Krawczyk test (certify.analysis.enclosure.enclose, interval arithmetic) to hold
   exactly one zero z* of the exact flow of the piece containing the origin (its estimate: w = 0, e = the
   zero-dynamics box's midpoint minus eta_e). A recast loop (angles as (s, c - 1), rebuilt at a rational point on
   the circle near the float eta_e) has a curve of zeros off the circle, so its system is the flow with each angle's
   c-component replaced by the circle s^2 + c^2 + 2c = 0 (estimate 0): c F_c + s F_s = 0 holds identically (checked
   exactly; the circle is invariant), so at that zero, with c + 1 != 0 on Z (interval test), F_c = 0 too.
2. In u = z - z* the true closed loop of piece k is G_k(u) = F_k(u + z*) (for the piece at rest, F_0(z*) = 0
   exactly, so G_0(0) = 0); the domain's box inequalities, the pieces' half-spaces and kappa_ref are the same
   functions of the state, g(u + z*). W(u) = u' P_exact u and every multiplier are the stored ones. A recast
   loop's denominator D is D(u + z*), its circles e(u + z*) less their constant (zero: z* is on the circle); a
   positive constant D needs no S-procedure (its identity is not rebuilt).
3. Each identity (certify.gamma.exact_checks.exact_identities, lifted to interval coefficients over every z* in
   Z) differs from its stored exact p = m'Qm by an interval polynomial that
   certify.certificate.robust_equilibrium.robust_absorb proves absorbed by the Gram matrices (an exact LDL' of
   Q - tau I), for every z* in Z, in particular the true one.

4. (recast) The region {W(z - z*) <= rho} lies in the domain's inequalities g(z) >= 0 of the decrease proof for
   every z* in Z: it lies in {W(z) <= rho'}, rho' = rho (1 + 1e-12) + (1 + 1e12) max_Z W(z*) >=
   (sqrt(rho) + sqrt(W(z*)))^2 (AM-GM), which certify.gamma.exact_checks.recast_sublevel_in_box proves inside them.

So W(z - z*), the composite's W centred at the loop's TRUE rest point, satisfies W' <= -lambda W on the stated
region for the true closed loop at gamma_min: the full-state claim holds exactly, and no float shift enters it.
"""

from __future__ import annotations

from fractions import Fraction
from typing import Any

import mpmath
import sympy

from certify.analysis.enclosure import PRECISION_BITS, Enclosure, box_intervals, enclose, exact_of, interval_precision
from certify.certificate.check_report import CheckReport
from certify.certificate.robust_equilibrium import IntervalPolynomial, absorb_identities, point_interval
from certify.gamma.exact_checks import circles, exact_identities, recast_sublevel_in_box
from certify.sos import RationalPolynomial
from certify.sos.rational import fraction

LINE = ("composite: W' <= -lambda W identities hold for the true closed loop about its rest point z* in a Krawczyk "
        "box, for every z* the box allows (W centred at z*; interval coefficients, exact LDL' of Q - tau I)")


def rest_point_box(data: dict[str, Any], link) -> tuple[Enclosure, list[sympy.Symbol]] | str:
    """(a box proved to hold exactly one zero of the exact flow of the piece at rest, the loop's variables), or why
    not (step 1 of the module docstring)."""
    composite = data["gamma"]["composite"]
    names = list(composite["variables"])
    z = [sympy.Symbol(name, real=True) for name in names]
    flow = [_sympy(F, z) + sympy.Rational(c.numerator, c.denominator) for F, c in zip(link.flows[0], link.offsets[0])]
    recast = composite.get("recast")
    if recast:
        flow = _circle_system(link, recast["angles"], names, z)
        if isinstance(flow, str):
            return flow
        estimate = [0] * len(names)
    else:
        record = data["proof"]["equilibrium"]
        midpoint = [Fraction(str(m)) for m in record["enclosure"]["midpoint"]]
        eta_e = [Fraction(float(v)) for v in composite["eta_e"]]
        r = len(names) - len(eta_e)
        estimate = [0] * r + [sympy.Rational(m - c) for m, c in zip(midpoint, eta_e)]
    box = enclose(flow, z, estimate)
    if box is None:
        return "the Krawczyk test proves no box about z = (0, e* - eta_e) to hold a rest point of the exact loop"
    if recast:
        intervals = box_intervals(box, z)
        for _, _, cv in recast["angles"]:
            c = intervals[z[names.index(cv)]] + 1
            if c.a <= 0 <= c.b:
                return f"cos = {cv} + 1 may vanish on the rest point box (the circle cannot stand in for its flow)"
    return box, z


def _circle_system(link, angles: list, names: list[str], z: list[sympy.Symbol]) -> list[sympy.Expr] | str:
    """The recast loop's flow at rest (piece 0, offset included) with each angle's c-component replaced by its
    circle, after proving c F_c + s F_s = 0 exactly (step 1 of the module docstring), or why not."""
    n = len(names)
    origin = (0,) * n
    full = [F + RationalPolynomial(n, {origin: c}) for F, c in zip(link.flows[0], link.offsets[0])]
    system = list(full)
    for circle, (_, sv, cv) in zip(circles(angles, tuple(names)), angles):
        i, j = names.index(sv), names.index(cv)
        c = RationalPolynomial(n, {tuple(int(k == j) for k in range(n)): Fraction(1), origin: Fraction(1)})
        s = RationalPolynomial(n, {tuple(int(k == i) for k in range(n)): Fraction(1)})
        if any((c * full[j] + s * full[i]).terms.values()):
            return f"the rebuilt flow does not keep the circle of {sv}, {cv} (c F_c + s F_s is not 0)"
        system[j] = circle
    return [_sympy(F, z) for F in system]


def robust_composite_identities(data: dict[str, Any], link, box: Enclosure, z: list[sympy.Symbol]
                                ) -> dict[str, IntervalPolynomial]:
    """{identity name: its p rebuilt in u = z - z* over every z* of ``box``} (steps 2 and 3)."""
    composite = data["gamma"]["composite"]
    n = len(z)
    intervals = box_intervals(box, z)
    shift = [intervals[s] for s in z]
    origin = (0,) * n
    flows = []
    for k, (piece, offset) in enumerate(zip(link.flows, link.offsets)):
        full = [IntervalPolynomial.exact(F) + IntervalPolynomial(n, {origin: point_interval(c)})
                for F, c in zip(piece, offset)]
        flows.append([F.shifted(shift, keep_constant=k != 0) for F in full])  # F_0(z*) = 0: step 2
    box_u = [IntervalPolynomial.exact(g).shifted(shift) for g in link.box]
    halfspaces = [[IntervalPolynomial.exact(h).shifted(shift) for h in piece] for piece in link.halfspaces]
    kappa_ref = composite.get("kappa_ref")
    kappa_u = IntervalPolynomial.exact(RationalPolynomial.from_dict(kappa_ref, n)).shifted(shift) if kappa_ref else None
    recast, denominator, equalities = composite.get("recast"), None, None
    if recast:
        denominator = IntervalPolynomial.exact(link.denominator).shifted(shift)
        equalities = [IntervalPolynomial.exact(e).shifted(shift, keep_constant=False)  # e(z*) = 0: step 2
                      for e in circles(recast["angles"], tuple(composite["variables"]))]
    identities = exact_identities(composite, flows, box_u, halfspaces, denominator=denominator,
                                  lift=IntervalPolynomial.exact, kappa_ref=kappa_u, equalities=equalities)
    if identities is None:
        raise ValueError("the composite stores no exact W (P_exact) and exact SOS section")
    if recast and _positive_constant(link.denominator):  # D > 0 by itself: its S-procedure identity is not needed
        identities.pop(recast["denominator_identity"])
    return identities


def _positive_constant(p: RationalPolynomial) -> bool:
    return not any(any(m) for m, c in p.terms.items() if c) and p.terms.get((0,) * p.nvars, Fraction(0)) > 0


def check_robust_composite(data: dict[str, Any], link, report: CheckReport) -> None:
    """The module docstring's proof, for a composite whose loop is rebuilt exactly with ``offsets`` (a boxed e*)."""
    if link is None or link.flows is None or link.offsets is None:
        return
    try:
        found = rest_point_box(data, link)
        if isinstance(found, str):
            report.add(LINE, False, found)
            return
        box, z = found
        with interval_precision(PRECISION_BITS):
            identities = robust_composite_identities(data, link, box, z)
            failures, done = absorb_identities(identities, data["gamma"]["composite"]["sos"], "gamma.composite.sos")
    except (ValueError, KeyError, StopIteration) as error:
        report.add(LINE, False, str(error))
        return
    failures += [f"{name}: no such identity in the proof" for name in identities
                 if name not in done and not any(name in f for f in failures)]
    far = max(abs(m) for m in box.midpoint) + box.radius
    report.add(LINE, not failures, "; ".join(failures) if failures else
               f"{', '.join(done)}; rest point box radius {float(box.radius):.1e}, |z*| <= {float(far):.2g}")
    if data["gamma"]["composite"].get("recast"):
        report.add(*_shifted_region_in_domain(data["gamma"]["composite"], link, box, z))


def _shifted_region_in_domain(composite: dict[str, Any], link, box: Enclosure, z: list[sympy.Symbol]
                              ) -> tuple[str, bool, str]:
    """Step 4 of the module docstring (a recast composite's region centred at z*)."""
    line = ("composite (recast): the region {W(z - z*) <= rho} lies in the domain inequalities of the decrease "
            "proof for every z* in the rest point box (exact rational arithmetic)")
    P = [[fraction(v) for v in row] for row in composite["P_exact"]]
    with interval_precision(PRECISION_BITS):
        intervals = box_intervals(box, z)
        value = sum((point_interval(P[i][j]) * intervals[a] * intervals[b] for i, a in enumerate(z)
                     for j, b in enumerate(z)), mpmath.iv.mpf(0))
        reach = exact_of(value.b)
    rho = fraction(composite["rho"])
    widened = rho * (1 + Fraction(1, 10**12)) + reach * (1 + 10**12)
    inside, detail = recast_sublevel_in_box(composite["P_exact"], widened, [g.to_dict() for g in link.box], len(z))
    return line, inside, f"rho = {float(rho):.6g}, rho' = rho + {float(widened - rho):.2g}; {detail}"


def _sympy(p: RationalPolynomial, z: list[sympy.Symbol]) -> sympy.Expr:
    """A rational polynomial as a sympy expression in z (for the Krawczyk test's Jacobian)."""
    return sympy.Add(*[sympy.Rational(c.numerator, c.denominator) * sympy.Mul(*[v**e for v, e in zip(z, m)])
                       for m, c in p.terms.items()])
