"""Re-prove one admissible gamma of a ``composite-input-sprocedure`` full-state entry (polynomial systems).

The step says: x0 lies in {W <= rho_u}, W = z'P_exact z the step's composite (re-checked before this, like the
gamma section's), and on {W <= rho_u} the min-phase law's input u = N / b stays in U, its denominator b stays
positive, and (for a box composite) the state stays in the domain box, so {W <= rho_u} is invariant
(certify/gamma/bounded_nonlinear.py). This check:

1. rebuilds the slacks from the problem text at the step's gamma with ``law_slacks`` (exact rationals: the law
   from the normal form's mu, the certificate's kappa data read exactly, the box of U and of the domain); the
   stored sides and slack polynomials must be these;
2. recomputes W(z0) = z0' P_exact z0 exactly (z0 = z(x0) rebuilt), which must equal the stored W_x0 and be
   <= rho_u; for the outer-ellipsoid composite (polynomial kappa) rho_u <= 1 (W decreases on {z'Mz <= 1},
   which contains {W <= 1}); for the box composite the box slacks are among the rebuilt ones; otherwise the
   composite must be global (no rho);
3. proves every slack - t (rho_u - W) SOS in rational arithmetic (the exact slack, the exact W, t from the
   stored exact Gram matrices; certify.sos.check_certificate), and every t PSD;
4. at a Krawczyk-boxed equilibrium (the composite's W is then centred at the loop's true rest point z*,
   certify.certificate.robust_composite), proves 2 and 3 about every z* of the rest point box: W(z0 - z*) <= rho_u
   by interval arithmetic, and slack(u + z*) - t(u) (rho_u - W(u)) SOS in u = z - z* (interval coefficients
   absorbed by the stored Gram matrices, certify.certificate.robust_equilibrium), so {W(z - z*) <= rho_u} is the
   invariant set on which the law's input stays in U.
"""

from __future__ import annotations

from fractions import Fraction
from typing import Any

import mpmath
import numpy as np
import sympy

from certify.analysis.enclosure import PRECISION_BITS, box_intervals, exact_of, interval_precision

from certify.certificate.check_report import CheckReport
from certify.certificate.exact_rebuild import has_exact, multipliers_psd, sympy_rational
from certify.certificate.robust_composite import rest_point_box
from certify.certificate.robust_equilibrium import IntervalPolynomial, absorb_identities, point_interval
from certify.errors import CertifyError
from certify.gamma.bounded_nonlinear import law_slacks
from certify.gamma.loop import IDENTITY_TOLERANCE, gram_polynomial, replace_identity
from certify.sos import Polynomial, RationalPolynomial, check_certificate


def _quadratic(P: sympy.Matrix, n: int) -> RationalPolynomial:
    """z'Pz in rational arithmetic."""
    terms: dict[tuple[int, ...], Fraction] = {}
    for i in range(n):
        for j in range(n):
            exponent = tuple((i == k) + (j == k) for k in range(n))
            terms[exponent] = terms.get(exponent, Fraction(0)) + Fraction(int(P[i, j].p), int(P[i, j].q))
    return RationalPolynomial(n, terms)


def check_nonlinear_step(step, loop, link, data: dict[str, Any], derived, report: CheckReport) -> bool:
    """Steps 1-4 of the module docstring for one claimed gamma (its composite already re-checked; ``link`` its exact
    rebuild, certify.certificate.exact_composite; ``data`` the certificate with this step's composite in place)."""
    gamma, composite, proof = step["gamma"], step["composite"], step["input_proof"]
    label = f"input bounds, full state at gamma = {gamma}"
    try:
        slacks, z, z0 = law_slacks(derived.nf, loop, data["kappa"], float(gamma))
    except (CertifyError, KeyError, TypeError, ValueError) as error:
        report.add(f"{label}: the law's slacks rebuilt from the problem", False, str(error))
        return False
    names = tuple(loop.variables)
    records = proof["slacks"]
    sides = [record["side"] for record in records]
    same_sides = sides == [side for side, _ in slacks]
    report.add(f"{label}: the slacks are those of the law's input, U and the domain, rebuilt from the problem",
               same_sides, f"stored {sides}, rebuilt {[side for side, _ in slacks]}")
    P = sympy.Matrix([[sympy.Rational(v) for v in row] for row in composite["P_exact"]])
    Z0 = sympy.Matrix(z0)
    W_x0 = (Z0.T * P * Z0)[0, 0]
    rho_u = sympy.Rational(step.consume("rho_u"))
    if loop.polynomial:
        invariant, how = rho_u <= 1 and bool(composite.get("outer")), "rho_u <= 1 (W decreases on {z'Mz <= 1})"
    elif loop.box:
        invariant, how = same_sides, "the domain box's slacks proved on {W <= rho_u}"
    else:
        invariant, how = composite.get("rho") is None, "the composite is global"
    inside = step.consume("W_x0") == sympy.sstr(W_x0) and bool(W_x0 <= rho_u) and bool(rho_u > 0)
    report.add(f"{label}: x0 in {{W <= rho_u}} (W(z0) exact) and {{W <= rho_u}} invariant ({how})",
               inside and bool(invariant), f"W(z0) = {float(W_x0):.6g}, rho_u = {float(rho_u):.6g}")
    if not same_sides:
        return False
    sos = proof["sos"]
    grams = {g["name"]: g for g in sos["grams"]}
    W_float = sum((float(P[i, j]) * zi * zj for i, zi in enumerate(Polynomial.variables_of(names))
                   for j, zj in enumerate(Polynomial.variables_of(names))), Polynomial.zero(names))
    W_exact = _quadratic(P, len(names))
    rho_exact = RationalPolynomial(len(names), {(0,) * len(names): Fraction(int(rho_u.p), int(rho_u.q))})
    floats, exact, ok = {}, {}, inside and bool(invariant)
    exact_slacks, t_exact = {}, {}
    for record, (side, slack) in zip(records, slacks):
        stored = Polynomial.from_dict(record["polynomial"])
        rebuilt = Polynomial.from_sympy(slack, z)
        gap = float(np.abs((stored - rebuilt).coefficients).max(initial=0.0))
        close = list(stored.variables) == list(names) and gap <= 1e-9 * max(1.0, float(np.abs(
            rebuilt.coefficients).max(initial=0.0)))
        identity, multiplier = record["identity"], record["multiplier"]
        report.add(f"{label}: the stored slack {side} is the rebuilt one", close, f"max coefficient gap {gap:.3g}")
        if multiplier not in grams:
            report.add(f"{label}: the slack {side} has its multiplier", False, multiplier)
            return False
        floats[identity] = rebuilt - gram_polynomial(grams[multiplier], names) * (float(rho_u) - W_float)
        exact_slack = sympy_rational(slack, z)
        if has_exact(sos) and exact_slack is not None:
            block = next(g for g in sos["exact"]["grams"] if g["name"] == multiplier)
            t = RationalPolynomial.from_gram(block["basis"], block["gram"])
            exact[identity] = exact_slack - t * (rho_exact - W_exact)
            exact_slacks[identity], t_exact[identity] = exact_slack, t
        ok = ok and close and exact_slack is not None
    gaps = [replace_identity(identity, floats[identity["name"]]) for identity in sos["identities"]
            if identity["name"] in floats]
    ok = ok and len(gaps) == len(records) and max(gaps, default=0.0) <= IDENTITY_TOLERANCE
    report.add(f"{label}: the stored S-procedure identities are the rebuilt ones", len(gaps) == len(records) and
               max(gaps, default=0.0) <= IDENTITY_TOLERANCE, f"max relative gap {max(gaps, default=float('inf')):.3g}")
    passed, how, detail = check_certificate(sos, exact if len(exact) == len(records) else floats)
    report.add(f"{label}: every slack >= 0 on {{W <= rho_u}}: slack - t (rho_u - W) SOS ({how})",
               passed and len(exact) == len(records), detail)
    if link is not None and link.offsets is not None and len(exact) == len(records):
        passed = _robust_step(data, link, exact_slacks, t_exact, W_exact, rho_exact, z0, rho_u, sos, label,
                              report) and passed
    psd, psd_how = multipliers_psd(sos, [record["multiplier"] for record in records])
    report.add(f"{label}: the multipliers t are SOS", psd, psd_how)
    return ok and passed and len(exact) == len(records) and psd


def _robust_step(data, link, slacks, multipliers, W, rho, z0, rho_u, sos, label: str, report: CheckReport) -> bool:
    """Step 4 (a Krawczyk-boxed equilibrium): about every rest point z* of the box (certify.certificate.
    robust_composite.rest_point_box), x0 lies in {W(z - z*) <= rho_u} (W(z0 - z*) bounded by interval arithmetic)
    and each slack(u + z*) - t(u) (rho_u - W(u)) is SOS in u = z - z* (interval coefficients absorbed by the Gram
    matrices, certify.certificate.robust_equilibrium), so the law's input stays in U on the set centred at z*."""
    line = (f"{label}: about the loop's true rest point z* (Krawczyk box): x0 in {{W(z - z*) <= rho_u}} and every "
            "slack(u + z*) - t(u) (rho_u - W(u)) SOS for every z* in the box (interval coefficients, exact LDL')")
    found = rest_point_box(data, link)
    if isinstance(found, str):
        report.add(line, False, found)
        return False
    box, z = found
    n = len(z)
    with interval_precision(PRECISION_BITS):
        star = box_intervals(box, z)
        shift = [star[v] for v in z]
        u0 = [point_interval(Fraction(int(sympy.Rational(c).p), int(sympy.Rational(c).q))) - star[v]
              for c, v in zip(z0, z)]
        P = {m: c for m, c in W.terms.items()}
        reach = sum((point_interval(c) * _power(u0, m) for m, c in P.items()), mpmath.iv.mpf(0))
        inside = exact_of(reach.b) <= Fraction(int(rho_u.p), int(rho_u.q))
        identities = {name: IntervalPolynomial.exact(slack).shifted(shift) - IntervalPolynomial.exact(
            multipliers[name] * (rho - W)) for name, slack in slacks.items()}
        failures, done = absorb_identities(identities, sos, f"{label} input_proof.sos")
    ok = inside and not failures and len(done) == len(slacks)
    report.add(line, ok, "; ".join(failures) if failures else
               f"W(z0 - z*) <= {float(exact_of(reach.b)):.6g} <= rho_u = {float(rho_u):.6g}; {', '.join(done)}")
    return ok


def _power(point: list, monomial: tuple[int, ...]):
    value = mpmath.iv.mpf(1)
    for v, e in zip(point, monomial):
        value = value * v**e
    return value
