"""``certify check``: re-prove every claim of a saved certificate from the file alone (no solver).

In order:

1. **What the proofs support**: the verdict and condition must be what the method's proof can
   support (``certify.model.claims.CLAIMS_BY_METHOD``: a refutation proof supports only
   ``refuted``), and the stored ``claims`` must be exactly those derived again from the proofs.
2. **Provenance**: the system is re-derived from ``meta.problem_text`` (sha256, name, normal form,
   zero dynamics, equilibrium, x_e), so a relabelled or edited certificate fails.
3. **The proof** of the method: exact rational LDL' tests, the SOS engine's sound Gram test with
   the identities rebuilt from V, the eigenvector equations; the composite certificate of gamma.
4. **The numbers the claims use**: kappa rebuilt from its data, the proof's flow recomputed from the
   system (exactly where the equilibrium is exact, certify.certificate.exact_flow / exact_composite: the
   proofs in 3. are then checked for that exact flow; at an irrational equilibrium exactly in the stored
   coordinates, per coefficient, with kappa(w), max(0, p)'s p and flow_off, the composite's half-spaces and
   box in the exact identities; sampled only where a number is not exact: transcendental, a Krawczyk box, a
   kappa stored with floats), the
   region's inequalities against the domain (certify.certificate.region_domain), v'b and v'd, gamma_min and
   the full-state region equal to the composite's, x0's membership recomputed.
5. **Coverage**: every field of the file was read by a check above or is declared informational in
   the schema; anything else is an "unchecked claim" and fails.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from certify.certificate import (comparison, designed_cascade, designed_policy, exact_composite, exact_flow,
                                 input_bounds, kappa_region, numbers, proofs, provenance, recast_arcs, region_domain,
                                 robust_composite, robust_equilibrium, saturated, sector)
from certify.certificate.check_report import CheckReport
from certify.certificate.coverage import track, unchecked
from certify.certificate.equilibrium import check_exact_equilibrium
from certify.certificate.denominator import check_denominator
from certify.errors import CertifyError
from certify.model.certificate import SCHEMA_VERSION
from certify.model.claims import CLAIMS_BY_METHOD, derive_claims

PROOF_CHECKERS = {
    "lmi-fixed-input": proofs.check_fixed_input, "lmi-saturated-feedback": proofs.check_saturated,
    "eigenvector-refutation": proofs.check_refutation, "sos-fixed-input": proofs.check_sos,
    "sos-positive-feedback": proofs.check_sos, "structure": proofs.check_no_equilibrium,
    "comparison-refutation": comparison.check_comparison, "sector-fixed-input": sector.check_sector,
    "unstable-equilibria-refutation": comparison.check_unstable_equilibria,
    "sos-saturated-feedback": saturated.check_saturated_polynomial,
    "lmi-designed-policy": designed_policy.check_designed_proof,
}
MALFORMED = (KeyError, TypeError, ValueError, IndexError, StopIteration, AttributeError, np.linalg.LinAlgError,
             CertifyError)

__all__ = ["CheckReport", "check_certificate"]


def check_certificate(data: dict[str, Any]) -> CheckReport:
    """Re-prove the certificate ``data`` (the JSON object of a certificate file); see the module docstring."""
    report = CheckReport()
    tracked, seen = track(data)
    try:
        _check(tracked, data, report)
    except MALFORMED as error:
        report.add("structure", False, f"the certificate is malformed ({type(error).__name__}: {error})")
    for leaf in unchecked(data, seen):
        report.add(f"unchecked claim: {leaf}", False, "no check re-proves this field and the schema does not "
                   "declare it informational")
    return report


def _check(data: dict[str, Any], plain: dict[str, Any], report: CheckReport) -> None:
    verdict, method, condition = data["verdict"], data.get("method"), data.get("condition")
    _check_support(verdict, method, condition, report)
    expected = derive_claims(plain)
    stored = plain.get("claims")
    data.consume("claims")
    report.add("claims: exactly what the proofs support (derived again)", stored == expected,
               f"{len(expected)} claim(s)" if stored == expected else "the stored claims differ from those the proofs "
               "support")
    if verdict != "inconclusive" and not expected:
        report.add(f"{verdict}: the proofs support a claim", False, "the proofs in this file support no claim")
    version = str(data["schema_version"])
    report.add("schema_version: a format this check reads", version.split(".")[0] == SCHEMA_VERSION.split(".")[0],
               f"file {version}, check {SCHEMA_VERSION}")
    derived = provenance.derive(data, report)
    if derived is not None:
        provenance.check_normal_form(data, derived, report)
        provenance.check_zero_dynamics(data, derived, report)
    input_bounds.check_input_bounds(data, derived, report)
    if verdict != "certified":
        stated = [key for key in ("kappa", "V", "eta_e", "mu_e", "x_e", "gamma") if data.get(key)]
        stated += [key for key in ("constants", "region") if data.get(key) and key != "region" or
                   key == "region" and (data.get("region") or {}).get("kind") != "none"]
        if verdict == "inconclusive" and data.get("proof"):
            stated.append("proof")
        report.add(f"{verdict}: no kappa, V, equilibrium, region or gamma claimed", not stated,
                   f"stated: {', '.join(stated)}" if stated else f"reason: {data.get('reason')}")
    else:
        _check_region_kind(data, report)
        _check_V_form(data, report)
        if derived is not None:
            provenance.check_equilibrium(data, derived, report)
            check_exact_equilibrium(data, derived, report)
    if verdict == "inconclusive":
        return
    link = exact_flow.rebuild_flow(data, derived) if derived is not None and verdict == "certified" else None
    pieces = saturated.rebuild_pieces(data, derived)
    checker = PROOF_CHECKERS.get(method)
    if checker is proofs.check_sos and CLAIMS_BY_METHOD[method][0] == verdict:
        proofs.check_sos(data, report, link.flow if link is not None else None,
                         less_offset=link is not None and link.offset is not None)
        if link is not None and link.offset is not None:  # a Krawczyk box: the proof about the true equilibrium
            robust_equilibrium.check_robust_sos(data, derived, link, report)
    elif checker is saturated.check_saturated_polynomial and CLAIMS_BY_METHOD[method][0] == verdict:
        saturated.check_saturated_polynomial(data, report, pieces)
        if derived is not None:  # a closed-loop Krawczyk box: the proof about the true rest point
            robust_equilibrium.check_robust_saturated(data, derived, pieces, report)
    elif checker is not None and CLAIMS_BY_METHOD[method][0] == verdict:
        checker(data, report)
    check_denominator(data, report)
    if method == "eigenvector-refutation":
        numbers.check_refutation_numbers(data, report)
    if derived is not None and verdict == "certified":
        numbers.check_kappa(data, derived, report)
        numbers.check_flow(data, derived, report, link)
        region_domain.check_region_domain(data, derived, report)
        kappa_region.check_kappa_region(data, derived, report, link)
        saturated.check_saturated_numbers(data, derived, report, pieces)
        designed_policy.check_design(data, derived, report)
    composite_link = _composite_link(data, derived)
    exact_loop = composite_link is not None and composite_link.flows is not None
    exact_sets = exact_loop or (composite_link is not None and composite_link.stored_flows is not None)
    proofs.check_gamma_section(data, report, composite_link.flows if exact_loop else None,
                               composite_link.box if exact_sets else None,
                               composite_link.halfspaces if exact_sets else None,
                               composite_link.denominator if exact_loop else None,
                               less_offset=exact_loop and composite_link.offsets is not None)
    if exact_loop:  # a recast loop's arc constraints inside the domain's bounds (certify.certificate.recast_arcs)
        recast_arcs.check_recast_arcs(data, _rebuilt_loop(data), composite_link, report)
    if exact_loop and composite_link.offsets is not None:  # a Krawczyk box: the proof about the true rest point
        robust_composite.check_robust_composite(data, composite_link, report)
    numbers.check_gamma_numbers(data, derived, report, composite_link)
    if verdict == "certified":
        designed_cascade.check_designed_cascade(data, derived, report)


def _rebuilt_loop(data: dict[str, Any]):
    """The composite's rebuilt closed loop (cached by certify.certificate.numbers), or None if it cannot be rebuilt."""
    try:
        return numbers.rebuilt_loop(data)
    except (CertifyError, KeyError, TypeError, ValueError):
        return None


def _composite_link(data: dict[str, Any], derived) -> exact_composite.ExactComposite | None:
    """The composite's flows rebuilt exactly from the problem (None: no composite, or its loop cannot be rebuilt,
    which check_composite_system reports)."""
    if derived is None or not (data.get("gamma") or {}).get("composite"):
        return None
    loop = _rebuilt_loop(data)
    return None if loop is None else exact_composite.rebuild_composite_flows(data, loop)


def _check_support(verdict: str, method: str | None, condition: str | None, report: CheckReport) -> None:
    """The verdict and condition are what the method's proof can support."""
    if verdict == "inconclusive":
        report.add("verdict: inconclusive claims nothing", True, f"method {method}")
        return
    supported = CLAIMS_BY_METHOD.get(method)
    if supported is None:
        report.add("verdict: supported by a known proof", False, f"{verdict} with the unknown method {method!r}")
        return
    report.add(f"verdict: {verdict} is what a {method} proof supports", supported[0] == verdict,
               f"a {method} proof supports only {supported[0]}")
    report.add(f"condition: {condition} is one a {method} proof is about", condition in supported[1],
               f"allowed: {', '.join(supported[1])}")


REGION_KINDS = {"lmi-fixed-input": ("global",), "lmi-saturated-feedback": ("sublevel",),
                "sos-fixed-input": ("global", "sublevel"), "sos-positive-feedback": ("global", "sublevel"),
                "sector-fixed-input": ("global",), "sos-saturated-feedback": ("global", "sublevel"),
                "lmi-designed-policy": ("global",)}


def _check_region_kind(data: dict[str, Any], report: CheckReport) -> None:
    """The region's kind is one the method's proof gives, and a sublevel region states rho (and its centre)."""
    region, method = data.get("region") or {}, data.get("method")
    kind = region.get("kind")
    ok = kind in REGION_KINDS.get(method, ()) and ((kind == "global") == (region.get("rho") is None))
    if ok and "center" in region:
        ok = data.get("eta_e") is not None and np.allclose(region["center"], data["eta_e"], rtol=1e-12, atol=1e-12)
    report.add(f"region: {kind} is what a {method} proof gives (rho stated iff sublevel; centred at eta_e)", ok,
               f"rho = {region.get('rho')}")


def _check_V_form(data: dict[str, Any], report: CheckReport) -> None:
    """V's kind, degree, centre and shift are those of the proof that uses it."""
    V, method = data.get("V") or {}, data.get("method")
    if method in ("lmi-fixed-input", "lmi-saturated-feedback", "lmi-designed-policy"):
        center = np.array(V.get("center") or [], dtype=float)
        eta_e = np.array(data.get("eta_e") or [], dtype=float)
        allowed = [eta_e] if method == "lmi-saturated-feedback" else [eta_e, np.zeros_like(eta_e)]
        ok = V.get("kind") == "quadratic" and center.shape == eta_e.shape and any(
            np.allclose(center, c, rtol=1e-12, atol=1e-12) for c in allowed)
        report.add("V: a quadratic form centred where its proof needs it", ok, f"center {center.tolist()}")
        return
    from certify.sos import Polynomial

    polynomial = Polynomial.from_dict(V["polynomial"])
    shift = V.get("shift") or {}
    ok = (V.get("kind") == "polynomial" and int(V.get("degree", -1)) == polynomial.degree
          and list(V.get("variables") or polynomial.variables) == list(polynomial.variables)
          and list(shift) == list(V["z_of_eta"]) and np.allclose(list(shift.values()), V["z_e"], rtol=1e-12, atol=1e-12))
    report.add("V: a polynomial of the stated degree in w = z(eta) - z_e (shift = z_e)", ok, f"degree {polynomial.degree}")
