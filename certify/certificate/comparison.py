"""Re-check of a comparison refutation (certify.synthesis.refutation_nonlinear) from the file alone.

The polynomials a, b of sigma q_i = a + b mu are rebuilt from the certificate's zero dynamics
(``zero_dynamics.q``, which provenance re-derives from the problem text) by the same exact recasting;
the identities a - c0 - c2 y^2 - sum l_k e_k and b - sum m_k e_k are rebuilt from them, the stored c0,
c2 and free multipliers, and the SOS engine's exact check proves both in rational arithmetic (a, b and
the circles exact from q's text when its coefficients are rational; certify.certificate.exact_rebuild),
so sigma q_i >= c0 + c2 y^2 for every state and every mu >= 0.
"""

from __future__ import annotations

from typing import Any

from certify.analysis.enclosure import Enclosure, krawczyk, right_half_plane_count
from certify.certificate.check_report import CheckReport
from certify.certificate.exact_rebuild import comparison_identities, has_exact
from certify.gamma.loop import IDENTITY_TOLERANCE, replace_identity
from certify.sos import Polynomial, check_certificate
from certify.synthesis.refutation_nonlinear import SMALLEST, comparison_polynomials, equilibrium_count


def check_comparison(data: dict[str, Any], report: CheckReport) -> None:
    """The comparison inequality y' >= c0 + c2 y^2 for every state and mu >= 0 (module docstring)."""
    proof, zd = data["proof"], data["zero_dynamics"]
    index, sign, kind = int(proof["index"]), int(proof["sign"]), proof["kind"]
    c0, c2 = float(proof["c0"]), float(proof["c2"])
    report.add("comparison: the stored q is the certificate's zero dynamics", proof["q"] == zd["q"], "")
    variables, poly, gain, equalities = comparison_polynomials(list(zd["q"]), list(zd["eta"]), index, sign)
    report.add("comparison: the polynomial variables are the exact recast of the zero dynamics",
               list(proof["variables"]) == list(variables), ", ".join(variables))
    coordinate = zd["eta"][index]
    kind_ok = (kind == "no-equilibrium" and c0 >= SMALLEST and c2 == 0.0) or (
        kind == "finite-escape" and c0 == 0.0 and c2 >= SMALLEST and coordinate in variables)
    report.add(f"comparison: {kind} with c0 = {c0:.4g}, c2 = {c2:.4g} (sign {sign:+d})", kind_ok and sign in (1, -1), "")
    if not kind_ok:
        return
    y = Polynomial.variables_of(variables)[variables.index(coordinate)] if coordinate in variables else None
    sos = proof["sos"]
    multipliers = {k: Polynomial.from_dict(v) for k, v in proof.get("multipliers", {}).items()}
    rebuilt = {"comparison": poly - (Polynomial.constant(c0, variables) if kind == "no-equilibrium" else c2 * y * y),
               "input_gain": gain}
    for name in rebuilt:
        for k, e in enumerate(equalities):
            rebuilt[name] = rebuilt[name] - multipliers[f"{name}_l{k}"] * e
    gaps = [replace_identity(identity, rebuilt[identity["name"]]) for identity in sos["identities"]
            if identity["name"] in rebuilt]
    report.add("comparison: the stored identities are the ones rebuilt from q, c0, c2 and the multipliers",
               len(gaps) == 2 and max(gaps) <= IDENTITY_TOLERANCE, f"relative gap {max(gaps, default=float('inf')):.3g}")
    exact_rebuilt, source_exact = rebuilt, False
    if has_exact(sos):
        exact_parts = comparison_polynomials(list(zd["q"]), list(zd["eta"]), index, sign, exact=True)[1:]
        exact_rebuilt, source_exact = comparison_identities(proof, coordinate, exact_parts, (poly, gain, equalities))
    passed, how, detail = check_certificate(sos, exact_rebuilt)
    if has_exact(sos):
        detail += ("; a, b and the circles rebuilt exactly from q's text" if source_exact else
                   "; a, b rebuilt in float64 from q's text (an irrational coefficient) and read exactly")
    report.add(f"comparison: a - c0 - c2 y^2 and the input gain b (sigma q_i = a + b mu) are SOS modulo the circles "
               f"({how})", passed, detail)


def check_unstable_equilibria(data: dict[str, Any], report: CheckReport) -> None:
    """mu does not enter q; every real root of q = 0 is re-found (sympy.solve) and enclosed in its stored box,
    each box re-proved by the Krawczyk test to hold exactly one zero, the boxes disjoint and as many as the exact
    count of distinct real zeros (Sturm for one coordinate, Hermite's trace form for several:
    certify.analysis.real_roots), so every real equilibrium is in a box, and on each box every Jacobian has an
    eigenvalue with Re > 0 (interval characteristic polynomial and Routh-Hurwitz, certify.analysis.enclosure)."""
    from certify.synthesis.refutation_nonlinear import unstable_equilibria

    proof, zd = data["proof"], data["zero_dynamics"]
    report.add("unstable equilibria: the stored q is the certificate's zero dynamics", proof["q"] == zd["q"], "")
    found = unstable_equilibria(list(zd["q"]), list(zd["eta"]))
    report.add("unstable equilibria: q is polynomial, does not contain mu, and its equilibria are finitely many",
               found is not None, "")
    if found is None:
        return
    stored = proof.consume("equilibria") if hasattr(proof, "consume") else proof["equilibria"]
    same = len(stored) == len(found) and all(
        max(abs(a - b) for a, b in zip(s["eta"], f["eta"])) <= 1e-9 for s, f in zip(stored, found))
    report.add("unstable equilibria: the stored equilibria are all the real roots of q = 0 (re-solved)", same,
               f"{len(found)} real root(s)")
    q, eta = _parsed(zd)
    boxes, proved, unstable, details, sizes = [], True, True, [], []
    for equilibrium in stored:
        try:
            box = Enclosure.from_dict(equilibrium["enclosure"])
        except (KeyError, TypeError, ValueError, ZeroDivisionError):
            proved = False
            details.append("no readable enclosure")
            continue
        boxes.append(box)
        holds = krawczyk(q, eta, box) and _rounds_to(box, equilibrium["eta"])
        count, how = right_half_plane_count(q, eta, box)
        proved, unstable = proved and holds, unstable and count >= 1
        details.append(how)
        sizes.append(f"radius {float(box.radius):.1e}" + ("" if holds else " (NOT proved)"))
    disjoint = all(any(abs(a - b) > box_a.radius + box_b.radius for a, b in zip(box_a.midpoint, box_b.midpoint))
                   for i, box_a in enumerate(boxes) for box_b in boxes[i + 1:])
    report.add("unstable equilibria: each stored box holds exactly one zero of q (Krawczyk test, interval "
               "arithmetic) and its midpoint is the stored point (to float rounding); the boxes are disjoint", proved and disjoint and bool(boxes),
               "; ".join(sizes))
    count = equilibrium_count(list(zd["q"]), list(zd["eta"]))
    stored_count = proof.consume("real_roots") if hasattr(proof, "consume") else proof.get("real_roots")
    consistent = stored_count is None or (count is not None and stored_count == count.to_dict())
    how_counted = ("the Sturm count of q's square-free part" if len(eta) == 1 else
                   "the signature of Hermite's trace form on Q[eta]/<q>")
    report.add(f"unstable equilibria: the boxes are as many as the distinct real zeros of q = 0, counted exactly "
               f"({how_counted}), so every real equilibrium lies in a box",
               count is not None and count.real == len(boxes) and consistent,
               "no exact count (not zero-dimensional, or out of time)" if count is None else
               f"{count.real} real root(s) of {count.complex} distinct complex, {len(boxes)} box(es)"
               + ("" if consistent else "; the stored count differs"))
    report.add("unstable equilibria: on each box every Jacobian has an eigenvalue with Re > 0 (interval "
               "characteristic polynomial, Routh-Hurwitz or a negative coefficient)", proved and unstable,
               "; ".join(details))


def _rounds_to(box: Enclosure, point) -> bool:
    """Whether the stored float point is the box's midpoint up to float rounding (1e-12 relative): the float is
    the display of an irrational root, so it lies outside a box of radius 1e-30 around it."""
    return len(point) == len(box.midpoint) and all(
        abs(float(m) - float(x)) <= 1e-12 * max(1.0, abs(float(x))) for m, x in zip(box.midpoint, point))


def _parsed(zd: dict):
    """(q, eta) as sympy expressions from the zero dynamics' text (certify's safe parser)."""
    import sympy

    from certify.model.expressions import parse_expression
    from certify.analysis.zero_dynamics import MU

    names = {n: sympy.Symbol(n, real=True) for n in zd["eta"]} | {"mu": MU}
    return [parse_expression(text, names, key="zero_dynamics.q") for text in zd["q"]], [names[n] for n in zd["eta"]]
