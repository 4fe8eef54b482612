"""Re-check of kappa >= 0 on the certified region (certify.synthesis.region_kappa), from the file alone.

A user's [feedback] kappa is claimed nonnegative only on {V <= rho}: the file stores kappa as a
polynomial in the proof's coordinates w, the S-procedure's Gram matrices and free multipliers.
The check (1) compares that polynomial with kappa(eta) rebuilt from the kappa data, in
w = z(eta) - z_e (exactly wherever kappa's expression has exact rationals and is a polynomial in the stored
coordinates, certify.certificate.exact_flow: at the exact equilibrium where the flow is rebuilt, else at the stored
z_e read exactly, since kappa >= 0 is a property of kappa as a function and needs no rest point at w = 0; the stored
kappa(w) must be its float rounding and the identity of (3) then uses the exact kappa(w); else sampled: an
identity between analytic functions, as for the flow), (2) requires
the region's rho to be at most the proof's, (3) rebuilds kappa - t (rho - V) - sum s_i g_i - sum l_k e_k
from V, the region's inequalities and equalities and the stored multipliers, and (4) proves it with the
SOS engine's exact check (the same identity rebuilt in rational arithmetic from the exact Gram
multipliers, certify.certificate.exact_rebuild; the float sound test where a file has no exact section).
At a closed-loop Krawczyk box (an irrational rest point e*) (5) proves the same identity about e* for every shift
the box allows (certify.certificate.robust_equilibrium.check_robust_kappa), so kappa >= 0 holds on the claim's
{V(z(eta) - z(e*)) <= rho}.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import sympy

from certify.certificate.check_report import CheckReport
from certify.certificate.exact_flow import ROUNDING_ULPS, STORED_SHIFT_ROUNDING, rounding_gap
from certify.certificate.exact_rebuild import has_exact, kappa_region_identity, multipliers_psd
from certify.certificate.numbers import _eta_names, _sample_eta, kappa_of
from certify.certificate.provenance import Derived
from certify.certificate.robust_equilibrium import check_robust_kappa
from certify.gamma.loop import IDENTITY_TOLERANCE, gram_polynomial, replace_identity
from certify.model.expressions import parse_expression
from certify.sos import Polynomial, check_certificate

NEEDS_REGION_PROOF = ("user",)
"""kappa kinds whose nonnegativity is not by construction (a constant mu_e >= 0, a square, max(0, .))."""


def needs_region_proof(kappa: dict[str, Any]) -> bool:
    """Whether kappa >= 0 must be proved on the region: a user kappa, and a polynomial kappa that is not the
    designed square (the square carries its gain K; the V <-> kappa alternation's kappa has none)."""
    return kappa.get("kind") in NEEDS_REGION_PROOF or (kappa.get("kind") == "polynomial" and "K" not in kappa)


def check_kappa_region(data: dict[str, Any], derived: Derived | None, report: CheckReport, link=None) -> None:
    """kappa >= 0 on {V <= rho}: the stored S-procedure proof, rebuilt and verified (module docstring; ``link``:
    certify.certificate.exact_flow's rebuild, whose ``kappa`` is kappa(w) exactly where it exists)."""
    kappa, proof = data.get("kappa") or {}, data.get("proof") or {}
    if not needs_region_proof(kappa) or data.get("verdict") != "certified":
        return
    record = proof.get("kappa_nonnegative")
    if not record:
        report.add("kappa >= 0 on the region", False, "the certificate has no proof that the given kappa is >= 0")
        return
    V = Polynomial.from_dict(data["V"]["polynomial"])
    names = V.variables
    kappa_w = Polynomial.from_dict(record["polynomial"])
    exact_kappa = link.kappa if link is not None else None
    if exact_kappa is not None:
        gap = rounding_gap([record["polynomial"]], (exact_kappa,))
        allowed = ROUNDING_ULPS if link.shift == "exact" else STORED_SHIFT_ROUNDING
        where = (f"from {link.reason}" if link.shift == "exact" else "from kappa's exact expression at the stored "
                 "z_e read exactly (kappa >= 0 needs no rest point at w = 0" +
                 ("" if link.flow is not None else f"; the flow is not exact: {link.reason}") + ")")
        report.add("kappa >= 0: the proof's kappa(w) is the float rounding of the certificate's kappa, rebuilt exactly "
                   f"in the proof's coordinates {where} (exact)", gap <= allowed,
                   f"max relative coefficient gap {gap:.3g} (allowed {allowed:.2g})")
    elif derived is not None:
        _check_same_kappa(data, derived, kappa_w, report, link)
    rho, rho_proved = data["region"].get("rho"), float(record["rho"])
    report.add("kappa >= 0: the region's rho is within the proved one", rho is not None and
               0 < float(rho) <= rho_proved * (1 + 1e-12), f"rho = {rho}, kappa >= 0 proved on V <= {rho_proved:.6g}")
    inequalities = [Polynomial.from_dict(g) for g in data["region"].get("constraints", [])]
    equalities = [Polynomial.from_dict(e) for e in data["region"].get("equalities", [])]
    sos = record["sos"]
    grams = {g["name"]: g for g in sos["grams"]}
    multipliers = {k: Polynomial.from_dict(v) for k, v in record.get("multipliers", {}).items()}
    expr = kappa_w - gram_polynomial(grams["kappa_t"], names) * (rho_proved - V)
    for i, g in enumerate(inequalities):
        expr = expr - gram_polynomial(grams[f"kappa_s{i}"], names) * g
    for k, e in enumerate(equalities):
        expr = expr - multipliers[f"kappa_l{k}"] * e
    gaps = [replace_identity(identity, expr) for identity in sos["identities"] if identity["name"] == "kappa_nonnegative"]
    report.add("kappa >= 0 on the region: the stored identity is the one rebuilt from kappa, V and the region",
               len(gaps) == 1 and gaps[0] <= IDENTITY_TOLERANCE, f"relative gap {max(gaps, default=float('inf')):.3g}")
    passed, how, detail = check_certificate(sos, kappa_region_identity(data, record, exact_kappa) if has_exact(sos) else
                                            {"kappa_nonnegative": expr})
    report.add(f"kappa >= 0 on {{V <= rho}} (S-procedure identity with PSD Gram matrices, {how})", passed, detail)
    multiplier_grams = [g for name, g in grams.items() if name.startswith("kappa_")]
    report.add("kappa >= 0: the multipliers t, s_i are SOS", *multipliers_psd(sos, [g["name"] for g in multiplier_grams]))
    if derived is not None:  # a closed-loop Krawczyk box: the same proof about the true rest point e*
        check_robust_kappa(data, derived, link, report)


def _check_same_kappa(data: dict[str, Any], derived: Derived, kappa_w: Polynomial, report: CheckReport,
                      link=None) -> None:
    """The proof's kappa(w) is kappa(eta) of the certificate's data, in w = z(eta) - z_e (sampled)."""
    V = data["V"]
    names = _eta_names(derived)
    w_names = list(V["z_of_eta"])
    z_exprs = [parse_expression(V["z_of_eta"][w], names, key="V.z_of_eta") for w in w_names]
    z_e = np.array(V["z_e"], dtype=float)
    eta = list(derived.zd.eta)
    kappa = sympy.lambdify(eta, kappa_of(data, derived), modules="numpy")
    z_fun = sympy.lambdify(eta, z_exprs, modules="numpy")
    worst = 0.0
    for point in _sample_eta(data, derived, 64):
        w = np.array(z_fun(*point), dtype=float) - z_e
        want = float(kappa(*point))
        worst = max(worst, abs(float(kappa_w.evaluate(w)) - want) / max(1.0, abs(want)))
    why = f"; not exact: {link.reason}" if link is not None and link.flow is None else ""
    report.add(f"kappa >= 0: the proof's kappa(w) is the certificate's kappa in the proof's coordinates (sampled, 64 "
               f"points{why})",
               list(kappa_w.variables) == w_names and worst <= 1e-6, f"max relative gap {worst:.3g}")
