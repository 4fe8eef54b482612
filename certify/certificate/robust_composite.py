"""The composite certificate proved about the TRUE rest point of the closed loop, over its Krawczyk box (issue 14).

When the zero dynamics' equilibrium e* is irrational (carried as a Krawczyk box, certify.certificate.equilibrium),
the gamma stage shifts the closed loop (paper eq. error-dynamics) by the stored float eta_e: z = (w, e), e = eta -
eta_e. certify.certificate.exact_composite rebuilds that loop exactly (eta_e and mu_e read as the exact rationals
their floats are, s = gamma_min / gamma_ref exactly): F_exact(z) is exactly the true closed loop in z, but z = 0 is
not its rest point (F_exact(0) != 0, the ``offsets``). The identities -W'(z) . F(z) - lambda W(z) - ... = SOS
(paper eq. lyapunov-total, W' <= -lambda W) are then proved here about the true rest point, from the file alone:

1. A box Z is proved by the Krawczyk test (certify.analysis.enclosure.enclose, interval arithmetic) to hold
   exactly one zero z* of the exact flow of the piece containing the origin (its estimate: w = 0, e = the
   zero-dynamics box's midpoint minus eta_e).
2. In u = z - z* the true closed loop of piece k is G_k(u) = F_k(u + z*) (for the piece at rest, F_0(z*) = 0
   exactly, so G_0(0) = 0); the domain's box inequalities, the pieces' half-spaces and kappa_ref are the same
   functions of the state, g(u + z*). W(u) = u' P_exact u and every multiplier are the stored ones.
3. Each identity (certify.gamma.exact_checks.exact_identities, lifted to interval coefficients over every z* in
   Z) differs from its stored exact p = m'Qm by an interval polynomial that
   certify.certificate.robust_equilibrium.robust_absorb proves absorbed by the Gram matrices (an exact LDL' of
   Q - tau I), for every z* in Z, in particular the true one.

So W(z - z*), the composite's W centred at the loop's TRUE rest point, satisfies W' <= -lambda W on the stated
region for the true closed loop at gamma_min: the full-state claim holds exactly, and no float shift enters it.
"""

from __future__ import annotations

from fractions import Fraction
from typing import Any

import sympy

from certify.analysis.enclosure import PRECISION_BITS, Enclosure, box_intervals, enclose, interval_precision
from certify.certificate.check_report import CheckReport
from certify.certificate.robust_equilibrium import IntervalPolynomial, absorb_identities, point_interval
from certify.gamma.exact_checks import exact_identities
from certify.sos import RationalPolynomial

LINE = ("composite: W' <= -lambda W identities hold for the true closed loop about its rest point z* in a Krawczyk "
        "box, for every z* the box allows (W centred at z*; interval coefficients, exact LDL' of Q - tau I)")


def rest_point_box(data: dict[str, Any], link) -> tuple[Enclosure, list[sympy.Symbol]] | str:
    """(a box proved to hold exactly one zero of the exact flow of the piece at rest, the loop's variables), or why
    not (step 1 of the module docstring)."""
    composite = data["gamma"]["composite"]
    names = list(composite["variables"])
    z = [sympy.Symbol(name, real=True) for name in names]
    flow = [_sympy(F, z) + sympy.Rational(c.numerator, c.denominator) for F, c in zip(link.flows[0], link.offsets[0])]
    record = data["proof"]["equilibrium"]
    midpoint = [Fraction(str(m)) for m in record["enclosure"]["midpoint"]]
    eta_e = [Fraction(float(v)) for v in composite["eta_e"]]
    r = len(names) - len(eta_e)
    estimate = [0] * r + [sympy.Rational(m - c) for m, c in zip(midpoint, eta_e)]
    box = enclose(flow, z, estimate)
    if box is None:
        return "the Krawczyk test proves no box about z = (0, e* - eta_e) to hold a rest point of the exact loop"
    return box, z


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
    identities = exact_identities(composite, flows, box_u, halfspaces, lift=IntervalPolynomial.exact,
                                  kappa_ref=kappa_u)
    if identities is None:
        raise ValueError("the composite stores no exact W (P_exact) and exact SOS section")
    return identities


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


def _sympy(p: RationalPolynomial, z: list[sympy.Symbol]) -> sympy.Expr:
    """A rational polynomial as a sympy expression in z (for the Krawczyk test's Jacobian)."""
    return sympy.Add(*[sympy.Rational(c.numerator, c.denominator) * sympy.Mul(*[v**e for v, e in zip(z, m)])
                       for m, c in p.terms.items()])
