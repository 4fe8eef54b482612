"""Re-prove an ``sos-s-procedure`` entry of ``input_bounds.zero_dynamics`` (polynomial systems) from the file alone.

The entry says that on the boundary phi = Gamma kappa(eta), for every eta with V <= rho within the
certified region's domain inequalities, some u in U gives mu(x, u) = kappa(eta) exactly
(certify/synthesis/bounded_polynomial.py). This check does not call that module:

1. kappa(eta) is rebuilt from the certificate's kappa data (certify.certificate.numbers.kappa_of),
   every float read as the exact rational it is; the boundary state x solves phi(x) = Gamma kappa,
   eta(x) = eta (sympy, the problem's own phi and eta; one solution required); on it
   mu = a + b u must have b a nonzero number, and each finite side of U gives a slack,
   a + max(b lo, b hi) - kappa ("upper") and kappa - a - min(b lo, b hi) ("lower"), a polynomial in
   eta, written in the proof's w = eta - z_e; the stored sides are exactly these;
2. for each slack with rho_s > 0: s - t (rho_s - V) - sum_i s_i g_i is rebuilt (V and g_i the
   region's, the t, s_i from the stored Gram matrices) and proved SOS by the SOS engine's exact check
   with the exact slack (certify.sos.check_certificate; the float sound test where the file has no
   exact section), the multipliers t, s_i are PSD, and the stored identity and slack polynomial
   are the rebuilt ones;
3. rho (the claim's) is the least of the slacks' rho_s and the region's rho ("oo": no slack, no region);
4. at a Krawczyk-boxed equilibrium (the claims' V is centred at the true e*, certify.certificate.robust_equilibrium)
   each slack's S-procedure is proved again in u = w - w* for every w* = z(e*) - z_e of the box.
"""

from __future__ import annotations

from fractions import Fraction
from typing import Any

import numpy as np
import sympy

from certify.analysis.enclosure import PRECISION_BITS, Enclosure, exact_of, interval_precision
from certify.certificate.check_report import CheckReport
from certify.certificate.robust_equilibrium import (IntervalPolynomial, absorb_identities, equilibrium_shift,
                                                    point_interval)
from certify.certificate.exact_rebuild import has_exact, multipliers_psd, sympy_rational
from certify.certificate.numbers import kappa_of
from certify.gamma.loop import IDENTITY_TOLERANCE, gram_polynomial, replace_identity
from certify.sos import Polynomial, RationalPolynomial, check_certificate

KINDS = ("constant", "polynomial", "user")


def _exact_number(text: str) -> sympy.Expr:
    return sympy.oo if text == "oo" else sympy.Rational(text)


def _exact_floats(expr: sympy.Expr) -> sympy.Expr:
    return expr.xreplace({f: sympy.Rational(Fraction(float(f))) for f in expr.atoms(sympy.Float)})


def rebuilt_slacks(data: dict[str, Any], derived) -> dict[str, sympy.Expr]:
    """{side: s(w)} from the problem and the kappa data (module docstring, step 1); raises ValueError if none."""
    nf, problem = derived.nf, derived.problem
    eta = list(derived.zd.eta)
    kappa = sympy.expand(_exact_floats(kappa_of(data, derived)))
    equations = [p - g * kappa for p, g in zip(nf.phi, nf.cascade.Gamma)] + [e - s for e, s in zip(nf.eta, eta)]
    solution = sympy.solve(equations, list(problem.states), dict=True)
    if len(solution) != 1 or len(solution[0]) != problem.n:
        raise ValueError("the boundary state x(Gamma kappa, eta) is not unique")
    (u,) = problem.inputs
    mu = sympy.expand(nf.mu.subs(solution[0]))
    a, b = sympy.expand(mu.subs(u, 0)), sympy.expand(sympy.diff(mu, u))
    if not b.is_number or b == 0:
        raise ValueError(f"b = {sympy.sstr(b)} on the boundary is not a nonzero number")
    lo, hi = problem.input_bounds.get(u, (-sympy.oo, sympy.oo))
    top, bottom = max(b * lo, b * hi), min(b * lo, b * hi)
    V = data["V"]
    w = [sympy.Symbol(n) for n in V["variables"]]
    shift = {s: wi + sympy.Rational(Fraction(float(c))) for s, wi, c in zip(eta, w, V["z_e"])}
    slacks = {"upper": a + top - kappa, "lower": kappa - a - bottom}
    return {side: sympy.expand(s.subs(shift)) for side, s in slacks.items() if s.is_finite is not False
            and not s.has(sympy.oo, -sympy.oo)}


def check_polynomial_bounded(entry, data: dict[str, Any], derived, report: CheckReport) -> None:
    """The ``sos-s-procedure`` zero-dynamics entry of the input_bounds section (module docstring)."""
    problem, V, region = derived.problem, data["V"], data["region"]
    ok_form = (not problem.is_linear and len(problem.inputs) == 1 and data["kappa"].get("kind") in KINDS
               and V.get("kind") == "polynomial" and not region.get("equalities")
               and [V["z_of_eta"].get(n) for n in V["variables"]] == [str(s) for s in derived.zd.eta])
    try:
        slacks = rebuilt_slacks(data, derived) if ok_form else {}
        why = "" if ok_form else "not a polynomial single-input certificate in eta's own coordinates"
    except ValueError as error:
        slacks, why = {}, str(error)
    stored = entry["slacks"]
    sides = [record["side"] for record in stored]
    report.add("input bounds, zero dynamics: the slacks are those of the problem's mu on the boundary",
               ok_form and not why and sides == list(slacks), why or f"sides {sides}, rebuilt {list(slacks)}")
    rho_region = sympy.Rational(Fraction(region["rho"])) if region.get("kind") == "sublevel" else sympy.oo
    rhos = [rho_region]
    for record in stored:
        rho_s = _exact_number(record["rho"])
        rhos.append(rho_s)
        if record["side"] in slacks and rho_s > 0:
            _check_slack(record, slacks[record["side"]], data, derived, rho_s, report)
        else:
            record.consume("polynomial")
    rho = _exact_number(entry["rho"])
    report.add("input bounds, zero dynamics: rho is the least of the slacks' and the region's (exact)",
               entry.consume("rho_region") == sympy.sstr(rho_region) and rho == min(rhos) and rho >= 0,
               f"rho = {entry['rho']}, slacks {[r['rho'] for r in stored]}, region {sympy.sstr(rho_region)}")


def _check_slack(record, slack: sympy.Expr, data: dict[str, Any], derived, rho_s, report: CheckReport) -> None:
    """s - t (rho_s - V) - sum s_i g_i SOS for one slack, rebuilt and proved (module docstring, step 2)."""
    V_data, region = data["V"], data["region"]
    names = tuple(V_data["variables"])
    w = [sympy.Symbol(n) for n in names]
    side = record["side"]
    V = Polynomial.from_dict(V_data["polynomial"])
    stored = Polynomial.from_dict(record["polynomial"])
    exact_slack = sympy_rational(slack, w)
    float_slack = Polynomial.from_sympy(slack, w)
    gap = float(np.abs((stored - float_slack).coefficients).max(initial=0.0))
    report.add(f"input bounds, zero dynamics: the stored {side} slack is the rebuilt one",
               list(stored.variables) == list(names) and gap <= 1e-9 * max(1.0, float(np.abs(
                   float_slack.coefficients).max(initial=0.0))), f"max coefficient gap {gap:.3g}")
    sos = record["sos"]
    grams = {g["name"]: g for g in sos["grams"]}
    inequalities = region.get("constraints", [])
    expr = float_slack - gram_polynomial(grams["slack_t"], names) * (float(rho_s) - V)
    for i, g in enumerate(inequalities):
        expr = expr - gram_polynomial(grams[f"slack_s{i}"], names) * Polynomial.from_dict(g)
    gaps = [replace_identity(identity, expr) for identity in sos["identities"] if identity["name"] == "bounded_slack"]
    report.add(f"input bounds, zero dynamics: the {side} slack's stored identity is the rebuilt one",
               len(gaps) == 1 and gaps[0] <= IDENTITY_TOLERANCE, f"relative gap {max(gaps, default=float('inf')):.3g}")
    rebuilt = {"bounded_slack": _exact_identity(exact_slack, sos, V_data, inequalities, rho_s, len(names))
               if has_exact(sos) and exact_slack is not None else expr}
    passed, how, detail = check_certificate(sos, rebuilt)
    report.add(f"input bounds, zero dynamics: {side} slack >= 0 on {{V <= {record['rho']}}} (S-procedure, {how})",
               passed and exact_slack is not None, detail)
    boxed = ((data.get("proof") or {}).get("equilibrium") or {}).get("kind") == "enclosure"
    if boxed and exact_slack is not None and has_exact(sos):
        report.add(*_robust_slack(record, exact_slack, data, derived, rho_s))
    report.add(f"input bounds, zero dynamics: the {side} slack's multipliers t, s_i are SOS",
               *multipliers_psd(sos, [name for name in grams if name.startswith("slack_")]))
    record.consume("multipliers")


def _exact_identity(slack: RationalPolynomial, sos: dict, V_data: dict, inequalities, rho_s, n: int):
    """s - t (rho_s - V) - sum s_i g_i in rational arithmetic, the Gram multipliers from the exact section."""
    def gram(name: str) -> RationalPolynomial:
        block = next(g for g in sos["exact"]["grams"] if g["name"] == name)
        return RationalPolynomial.from_gram(block["basis"], block["gram"])

    V = RationalPolynomial.from_dict(V_data["polynomial"], n)
    rho = RationalPolynomial(n, {(0,) * n: Fraction(int(rho_s.p), int(rho_s.q))})
    expr = slack - gram("slack_t") * (rho - V)
    for i, g in enumerate(inequalities):
        expr = expr - gram(f"slack_s{i}") * RationalPolynomial.from_dict(g, n)
    return expr


def _robust_slack(record, slack: RationalPolynomial, data: dict[str, Any], derived, rho_s) -> tuple[str, bool, str]:
    """Step 4: at a Krawczyk-boxed equilibrium (the claims' V centred at the true e*), the slack's S-procedure
    s(u + w*) - t(u) (rho_s - V(u)) - sum s_i(u) g_i(u + w*) is SOS in u = w - w* for every w* = z(e*) - z_e of the
    box (interval coefficients absorbed by the stored Gram matrices, certify.certificate.robust_equilibrium)."""
    line = (f"input bounds, zero dynamics: the {record['side']} slack >= 0 on {{V <= {record['rho']}}} with V centred "
            "at the true equilibrium e*, for every e* of the Krawczyk box (interval coefficients, exact LDL')")
    sos, n = record["sos"], len(data["V"]["variables"])
    try:
        box = Enclosure.from_dict(data["proof"]["equilibrium"]["enclosure"])
        with interval_precision(PRECISION_BITS):
            _, shift = equilibrium_shift(data, derived, box)
            V = IntervalPolynomial.exact(RationalPolynomial.from_dict(data["V"]["polynomial"], n))
            rho = IntervalPolynomial(n, {(0,) * n: point_interval(Fraction(int(rho_s.p), int(rho_s.q)))})
            expr = IntervalPolynomial.exact(slack).shifted(shift) - _interval_gram(sos, "slack_t") * (rho - V)
            for i, g in enumerate(data["region"].get("constraints", [])):
                g_u = IntervalPolynomial.exact(RationalPolynomial.from_dict(g, n)).shifted(shift)
                expr = expr - _interval_gram(sos, f"slack_s{i}") * g_u
            failures, done = absorb_identities({"bounded_slack": expr}, sos, "input_bounds.zero_dynamics")
    except (ValueError, KeyError, StopIteration) as error:
        return line, False, str(error)
    width = max(max(abs(exact_of(s.a)), abs(exact_of(s.b))) for s in shift)
    return line, not failures and done == ["bounded_slack"], "; ".join(failures) if failures else \
        f"|z(e*) - z_e| <= {float(width):.2g}"


def _interval_gram(sos: dict, name: str) -> IntervalPolynomial:
    block = next(g for g in sos["exact"]["grams"] if g["name"] == name)
    return IntervalPolynomial.exact(RationalPolynomial.from_gram(block["basis"], block["gram"]))
