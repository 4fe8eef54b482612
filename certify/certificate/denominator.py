"""Re-check that the common denominator D of a recast zero dynamics is > 0 on the region, from the file alone.

A rational (recast) zero dynamics w' = F(w) / D(w) is proved stable through the polynomial flow
F = D w' (certify.synthesis.lyapunov): the decrease -(grad V . F) >= eps |w|^2 says something about
w' only because D > 0 on the region. ``certify.certificate.numbers.check_flow`` ties the stored D to
the system (F = D times the re-derived zero dynamics); this module proves D > 0 there:

1. a constant D is a positive number (read exactly), and then no proof is stored;
2. otherwise ``proof.denominator_positive`` must be present: D - delta - sum s_i g_i - sum l_k e_k is
   rebuilt from the stored D, delta, the region's inequalities g_i and equalities e_k and the stored
   multipliers (s_i Gram, l_k free), compared with the stored identity, and proved SOS by the SOS
   engine's exact check (every float read as the exact rational it is, the Gram multipliers from the
   exact section); the s_i are SOS by exact LDL', and delta > 0 exactly. Then D >= delta > 0 on the region.
"""

from __future__ import annotations

from fractions import Fraction
from typing import Any

import numpy as np

from certify.certificate.check_report import CheckReport
from certify.certificate.exact_rebuild import _constant, _gram, _poly, has_exact, multipliers_psd
from certify.gamma.loop import IDENTITY_TOLERANCE, gram_polynomial, replace_identity
from certify.sos import Polynomial, check_certificate

IDENTITY = "denominator_positive"


def check_denominator(data: dict[str, Any], report: CheckReport) -> None:
    """D > 0 on the region for a polynomial zero-dynamics proof with a denominator (module docstring),
    and strictly for a recast composite's denominator (``check_composite_denominator``)."""
    check_composite_denominator(data, report)
    proof = data.get("proof") or {}
    if data.get("verdict") != "certified" or not proof.get("denominator") or "flow" not in proof:
        return
    D = Polynomial.from_dict(proof["denominator"])
    record = proof.get(IDENTITY)
    if D.degree <= 0:
        value = Fraction(float(D.evaluate(np.zeros((1, len(D.variables))))[0]))
        report.add("denominator: D is a positive constant (no positivity proof needed, none stored)",
                   value > 0 and not record, f"D = {float(value):.6g}")
        return
    if not record:
        report.add("denominator: D > 0 on the region", False, "the certificate multiplies the zero dynamics by a "
                   "non-constant denominator D but stores no proof that D > 0 (proof.denominator_positive)")
        return
    names = tuple(data["V"]["polynomial"]["variables"])
    delta = float(record["delta"])
    float_identity = _float_identity(data, record, D, names, delta)
    gaps = [replace_identity(identity, float_identity) for identity in record["sos"]["identities"]
            if identity["name"] == IDENTITY]
    report.add("denominator: the stored identity is the one rebuilt from D, delta, the region and the multipliers",
               len(gaps) == 1 and gaps[0] <= IDENTITY_TOLERANCE, f"relative gap {max(gaps, default=float('inf')):.3g}")
    sos = record["sos"]
    rebuilt = {IDENTITY: _exact_identity(data, record, names)} if has_exact(sos) else {IDENTITY: float_identity}
    passed, how, detail = check_certificate(sos, rebuilt)
    report.add(f"denominator: D - delta - sum s_i g_i - sum l_k e_k is SOS ({how})", passed, detail)
    report.add("denominator: the multipliers s_i are SOS",
               *multipliers_psd(sos, _multiplier_names(record, len(data["region"].get("constraints", [])))))
    report.add("denominator: delta > 0, so D >= delta > 0 on the region", Fraction(delta) > 0, f"delta = {delta:.3g}")


def _multiplier_names(record: dict, count: int) -> list[str]:
    """The s_i Gram blocks of the proof; a name that indexes no region inequality is malformed (raises)."""
    names = [g["name"] for g in record["sos"]["grams"] if g["name"].startswith("s") and g["name"][1:].isdigit()]
    if any(int(name[1:]) >= count for name in names):
        raise ValueError(f"proof.denominator_positive has a multiplier for a region inequality that does not exist "
                         f"({', '.join(names)}; the region has {count})")
    return names


def _terms(data: dict, record: dict):
    """(i, g_i) with a stored multiplier s_i and (k, e_k) with a stored l_k: the terms the proof uses."""
    region = data["region"]
    inequalities = list(region.get("constraints", []))
    used = set(_multiplier_names(record, len(inequalities)))
    multipliers = record.get("multipliers", {})
    equalities = list(region.get("equalities", []))
    if any(not (k.startswith("l") and k[1:].isdigit() and int(k[1:]) < len(equalities)) for k in multipliers):
        raise ValueError(f"proof.denominator_positive.multipliers names an equality the region does not have "
                         f"({', '.join(multipliers)})")
    return ([(i, g) for i, g in enumerate(inequalities) if f"s{i}" in used],
            [(k, e) for k, e in enumerate(equalities) if f"l{k}" in multipliers])


def _float_identity(data: dict, record: dict, D: Polynomial, names, delta: float) -> Polynomial:
    grams = {g["name"]: g for g in record["sos"]["grams"]}
    inequalities, equalities = _terms(data, record)
    expr = D - delta
    for i, g in inequalities:
        expr = expr - gram_polynomial(grams[f"s{i}"], names) * Polynomial.from_dict(g)
    for k, e in equalities:
        expr = expr - Polynomial.from_dict(record["multipliers"][f"l{k}"]) * Polynomial.from_dict(e)
    return expr


def _exact_identity(data: dict, record: dict, names):
    """The same polynomial in exact rational arithmetic (exact Gram multipliers, each float read exactly)."""
    sos = record["sos"]
    inequalities, equalities = _terms(data, record)
    expr = _poly(data["proof"]["denominator"], names) - _constant(float(record["delta"]), len(names))
    for i, g in inequalities:
        expr = expr - _gram(sos, f"s{i}") * _poly(g, names)
    for k, e in equalities:
        expr = expr - _poly(record["multipliers"][f"l{k}"], names) * _poly(e, names)
    return expr


def check_composite_denominator(data: dict[str, Any], report: CheckReport) -> None:
    """A recast composite's D > 0 strictly, from its stored "denominator > 0" identity.

    certify.gamma.checks proves D - sum tau_j g_j - sum m_k e_k = sum_b m_b' Q_b m_b with PSD Q_b (so
    D >= 0 on the region). Strictness: the block whose basis holds the constant monomial is positive
    definite (exact pivots > 0), so that block is >= lambda_min(Q_b) |m_b|^2 >= lambda_min(Q_b) > 0
    (|m_b| >= 1 as one entry of m_b is 1) and the others >= 0: D > 0 on the region.
    """
    composite = (data.get("gamma") or {}).get("composite") or {}
    recast = composite.get("recast")
    if not recast:
        return
    sos = composite["sos"]
    identity = next(i for i in sos["identities"] if i["name"] == recast["denominator_identity"])
    blocks = sos["exact"]["grams"] if has_exact(sos) else sos["grams"]
    used = [g for g in blocks if g["name"] in set(identity["grams"])]
    constant = [g for g in used if any(not any(row) for row in g["basis"])]
    ok = len(constant) == 1 and _positive_definite(constant[0]["gram"])
    report.add("composite (recast): D > 0 strictly (the denominator identity's Gram block with the constant "
               "monomial is positive definite, exact pivots)", ok,
               f"{len(constant)} block(s) with the constant monomial among {len(used)}")


def _positive_definite(matrix) -> bool:
    """Exact positive definiteness of a symmetric rational matrix: Gaussian elimination, every pivot > 0."""
    q = [[Fraction(v) for v in row] for row in matrix]
    n = len(q)
    if any(q[i][j] != q[j][i] for i in range(n) for j in range(i)):
        return False
    for k in range(n):
        if q[k][k] <= 0:
            return False
        for i in range(k + 1, n):
            factor = q[i][k] / q[k][k]
            for j in range(k + 1, n):
                q[i][j] -= factor * q[k][j]
    return n > 0
