"""The nonlinear checkers' identities rebuilt in exact rational arithmetic (for ``check_certificate``).

kappa >= 0 on a region (certify.certificate.kappa_region), the saturated feedback max(0, p)
(certify.certificate.saturated) and the comparison refutation (certify.certificate.comparison) each
rebuild the polynomial p of their SOS identities from the file's data. Here the same polynomials are
built from the same stored numbers, each float read as the exact rational it is, with every Gram
multiplier taken from the exact section of the SOS certificate and without the float rounding of
the products; the exact SOS check then absorbs the difference to its own exact p and proves the
identity exactly for the data the claims use. Where the data are exact at the source (the comparison's
a and b, recast from the zero dynamics' text with rational coefficients) they are rebuilt from that
source, not from a float copy.
"""

from __future__ import annotations

from fractions import Fraction
from typing import Any

import numpy as np
import sympy

from certify.sos import RationalPolynomial
from certify.sos.rational import psd_by_ldl


def _poly(d: dict, names: tuple[str, ...]) -> RationalPolynomial:
    """A stored polynomial read exactly, in the proof's variable order ``names`` (a different order raises)."""
    stored = d.get("variables")
    if stored is not None and tuple(stored) != tuple(names):
        raise ValueError(f"a stored polynomial is in the variables {stored}, not {list(names)}")
    return RationalPolynomial.from_dict(d, len(names))


def _gram(sos: dict, name: str) -> RationalPolynomial:
    """m' Q m from the exact Gram matrix ``name`` of an SOS certificate."""
    block = next(g for g in sos["exact"]["grams"] if g["name"] == name)
    return RationalPolynomial.from_gram(block["basis"], block["gram"])


def _constant(value: Any, n: int) -> RationalPolynomial:
    return RationalPolynomial(n, {(0,) * n: Fraction(value)})


def _norm2(n: int) -> RationalPolynomial:
    return RationalPolynomial(n, {tuple(2 * int(i == j) for j in range(n)): Fraction(1) for i in range(n)})


def has_exact(sos: dict) -> bool:
    """Whether an SOS certificate carries the exact section the exact rebuild needs."""
    return isinstance(sos.get("exact"), dict)


def multipliers_psd(sos: dict, names) -> tuple[bool, str]:
    """Every Gram multiplier named in ``names`` is PSD: by exact LDL' of its exact matrix when the file has the
    exact section, else by the float eigenvalue test; (passed, how)."""
    names = set(names)
    if has_exact(sos):
        blocks = [g for g in sos["exact"]["grams"] if g["name"] in names]
        return all(not g["gram"] or psd_by_ldl(g["gram"])[0] for g in blocks), f"{len(blocks)} by exact LDL'"
    blocks = [g for g in sos["grams"] if g["name"] in names]
    return all(not g["gram"] or np.linalg.eigvalsh(np.array(g["gram"], dtype=float))[0] >= 0 for g in blocks), \
        f"{len(blocks)} by float eigenvalues"


def gram_form(V: dict, sos: dict, name: str = "V") -> tuple[bool, str]:
    """(passed, detail): the stored V (its floats read exactly, the V of the claims) is m'Qm for a PSD Q exactly.

    Q is the exact Gram matrix ``name`` of the certificate with the exact difference V - m'Q m absorbed per
    monomial (certify.sos.verify_exact on that one identity: every entry of a monomial shares its coefficient's gap,
    then the corrected Q passes an exact LDL'), so the Gram form is proved for V itself, not compared in floats."""
    from certify.sos.exact import EXACT_FORMAT, verify_exact

    block = next((g for g in sos["exact"]["grams"] if g["name"] == name), None)
    copy = next((g for g in sos["grams"] if g["name"] == name), None)
    if block is None or copy is None:
        return False, f"no Gram matrix {name!r} in the certificate"
    n = len(sos["variables"])
    p = RationalPolynomial.from_gram(block["basis"], block["gram"]).to_dict()
    one = {"variables": sos["variables"], "grams": [copy],
           "identities": [{"name": name, "kind": "sos", "p": p, "ineq_terms": [], "eq_terms": [], "grams": [name]}],
           "exact": {"format": EXACT_FORMAT, "grams": [block], "inequalities": [],
                     "identities": [{"name": name, "kind": "sos", "p": p, "l": []}]}}
    outcome = verify_exact(one, {name: RationalPolynomial.from_dict(V, n)})
    gap = RationalPolynomial.from_dict(V, n) - RationalPolynomial.from_dict(p, n)
    largest = max((abs(float(c)) for c in gap.terms.values()), default=0.0)
    return outcome.passed, ("; ".join(outcome.failures) if outcome.failures else
                            f"V (as stored, read exactly) = m'Qm, Q the exact Gram plus the absorbed gap (largest "
                            f"{largest:.2g}), PSD by exact LDL'")


def kappa_region_identity(data: dict, record: dict, kappa=None) -> dict[str, RationalPolynomial]:
    """kappa(w) - t (rho - V) - sum s_i g_i - sum l_k e_k, exactly (certify.certificate.kappa_region); ``kappa``:
    kappa(w) rebuilt exactly from the problem (certify.certificate.exact_flow) in place of the stored float copy."""
    names = tuple(data["V"]["polynomial"]["variables"])
    n = len(names)
    sos = record["sos"]
    V = _poly(data["V"]["polynomial"], names)
    kappa_w = kappa if kappa is not None else _poly(record["polynomial"], names)
    expr = kappa_w - _gram(sos, "kappa_t") * (_constant(float(record["rho"]), n) - V)
    for i, g in enumerate(data["region"].get("constraints", [])):
        expr = expr - _gram(sos, f"kappa_s{i}") * _poly(g, names)
    for k, e in enumerate(data["region"].get("equalities", [])):
        expr = expr - _poly(record["multipliers"][f"kappa_l{k}"], names) * _poly(e, names)
    return {"kappa_nonnegative": expr}


def saturated_identities(data: dict, exact: dict | None = None) -> dict[str, RationalPolynomial]:
    """V_positive (domain-wide form) and V_decrease_on/off of max(0, p), exactly (certify.certificate.saturated);
    ``exact``: p, flow_on, flow_off rebuilt exactly from the problem (None where one is not), in place of the
    stored float copies."""
    exact = exact or {}
    names = tuple(data["V"]["polynomial"]["variables"])
    n = len(names)
    proof = data["proof"]
    sos = proof["sos"]
    V = _poly(data["V"]["polynomial"], names)
    p = exact["p"] if exact.get("p") is not None else _poly(proof["p"], names)
    eps = Fraction(float(proof["epsilon"]))
    inequalities = [_poly(g, names) for g in data["region"].get("constraints", [])]
    equalities = [_poly(e, names) for e in data["region"].get("equalities", [])]
    multipliers = {k: _poly(v, names) for k, v in proof.get("multipliers", {}).items() if isinstance(v, dict)}
    roa = proof.get("multipliers", {}).get("rho_multiplier") == "r"
    out: dict[str, RationalPolynomial] = {}
    if not roa:
        positive = V - _norm2(n) * eps
        for k, e in enumerate(equalities):
            positive = positive - multipliers[f"l{k}"] * e
        out["V_positive"] = positive
    for piece, sign in (("on", 1), ("off", -1)):
        flow = exact.get(f"flow_{piece}")
        flow = list(flow) if flow is not None else [_poly(f, names) for f in proof[f"flow_{piece}"]]
        expr = -RationalPolynomial.sum((V.diff(i) * f for i, f in enumerate(flow)), n) - _norm2(n) * eps
        expr = expr - _gram(sos, f"{piece}_p") * p * sign
        if roa:
            expr = expr - _gram(sos, f"{piece}_r") * (_constant(float(data["region"]["rho"]), n) - V)
        else:
            for i, g in enumerate(inequalities):
                expr = expr - _gram(sos, f"{piece}_s{i}") * g
            for k, e in enumerate(equalities):
                expr = expr - multipliers[f"{piece}_m{k}"] * e
        out[f"V_decrease_{piece}"] = expr
    return out


def sympy_rational(expr, symbols) -> RationalPolynomial | None:
    """A sympy polynomial with rational coefficients as a RationalPolynomial; None if a coefficient is irrational."""
    from sympy.polys.polyutils import dict_from_expr

    terms, _ = dict_from_expr(sympy.expand(expr), gens=tuple(symbols))
    out: dict[tuple[int, ...], Fraction] = {}
    for monomial, c in terms.items():
        if not isinstance(c, sympy.Rational):
            return None
        out[tuple(int(e) for e in monomial)] = Fraction(int(c.p), int(c.q))
    return RationalPolynomial(len(symbols), out)


def comparison_identities(proof: dict, coordinate: str, exact_parts, floats) -> tuple[dict[str, RationalPolynomial], bool]:
    """a - c0 - c2 y^2 - sum l_k e_k and b - sum m_k e_k exactly, and whether a, b, e_k are exact at the source.

    ``exact_parts`` is (symbols, [a, b], equalities) as sympy expressions from the zero dynamics' text
    (``comparison_polynomials(..., exact=True)``); where a coefficient is irrational, ``floats`` (the
    float a, b and equalities) are used instead, each float read as the exact rational it is.
    """
    names = tuple(proof["variables"])
    n = len(names)
    symbols, parts, equalities = exact_parts
    exact = [sympy_rational(e, symbols) for e in (*parts, *equalities)]
    source_exact = all(e is not None for e in exact)
    if not source_exact:
        a_float, b_float, e_float = floats
        exact = [RationalPolynomial.from_dict(e.to_dict(), n) for e in (a_float, b_float, *e_float)]
    a, b, es = exact[0], exact[1], exact[2:]
    if proof["kind"] == "no-equilibrium":
        a = a - _constant(float(proof["c0"]), n)
    else:
        y = names.index(coordinate)
        a = a - RationalPolynomial(n, {tuple(2 * int(j == y) for j in range(n)): Fraction(float(proof["c2"]))})
    out = {"comparison": a, "input_gain": b}
    for name in out:
        for k, e in enumerate(es):
            out[name] = out[name] - _poly(proof["multipliers"][f"{name}_l{k}"], names) * e
    return out, source_exact
