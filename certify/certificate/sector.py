"""Re-check of a sector certificate (certify.synthesis.nonpolynomial) from the file alone.

The zero dynamics q(eta, mu) come from the certificate (``zero_dynamics.q``, re-derived from the
problem text by provenance); under the stored mu_e the secant bound is recomputed by the same
outward-rounded interval enclosures (mpmath.iv, from the exact coefficients; never read from the
file), and the stored rate must not exceed it, with no slack: the rate is proved, not sampled. V must be
exactly (eta - eta_e)^2, and the numerical equilibrium close enough to the true one for the
enclosures' centre slack.
"""

from __future__ import annotations

from fractions import Fraction
from typing import Any

import numpy as np
import sympy

from certify.analysis.zero_dynamics import MU
from certify.certificate.check_report import CheckReport
from certify.model.expressions import parse_expression
from certify.sos import Polynomial
from certify.analysis.enclosure import Enclosure
from certify.synthesis.lmi import exact_positive_definite
from certify.synthesis.nonpolynomial import CELLS, CENTER_SLACK, SMALLEST_RATE, TAIL, equilibrium_residual, sector_rate
from certify.synthesis.sector_lmi import circle_form, down, proved, sector_of, up


def check_sector(data: dict[str, Any], report: CheckReport) -> None:
    """The secant bound recomputed, V = (eta - eta_e)^2, and |q(eta_e)| / rate <= the centre slack."""
    zd, proof = data["zero_dynamics"], data["proof"]
    if len(zd["eta"]) > 1:
        check_circle_criterion(data, report)
        return
    names = {n: sympy.Symbol(n, real=True) for n in zd["eta"]} | {"mu": MU}
    region = data["region"]
    report.add("sector: the region is all of R (no constraints)", not region.get("constraints") and
               not region.get("equalities"), "")
    report.add("sector: one internal state, no manifold equations", len(zd["eta"]) == 1 and not zd.get("manifold"), "")
    eta = names[zd["eta"][0]]
    q = parse_expression(zd["q"][0], names, key="zero_dynamics.q").subs(MU, sympy.Float(data["mu_e"]))
    eta_e = float(data["eta_e"][0])
    report.add("sector: the enclosures' settings are the checker's", float(proof["tail"]) == TAIL and
               int(proof["cells"]) == CELLS and float(proof["center_slack"]) == CENTER_SLACK, "")
    found = sector_rate(q, eta, eta_e)
    rate = float(proof["rate"])
    stored_terms = _whole(proof, "terms")
    ok = found is not None and SMALLEST_RATE <= rate <= found[0]
    report.add("sector: (q(eta) - q(eta_e)) / (eta - eta_e) <= -rate for every eta (recomputed outward-rounded "
               "interval bound)", ok,
               f"stored rate {rate:.6g}, recomputed {found[0] if found else None}")
    report.add("sector: the stored term bounds are the recomputed ones", found is not None and len(stored_terms) ==
               len(found[1]) and all(abs(float(s["bound"]) - t["bound"]) <= 1e-12 for s, t in zip(stored_terms, found[1])),
               "")
    residual = equilibrium_residual(q, eta, eta_e)
    report.add("sector: the true equilibrium is within the centre slack of eta_e (|q(eta_e)| / rate, |q(eta_e)| "
               "bounded by interval arithmetic)", rate > 0 and residual <= CENTER_SLACK * rate,
               f"|q(eta_e)| <= {residual:.3g}")
    V = data["V"]
    polynomial = Polynomial.from_dict(V["polynomial"])
    w1 = Polynomial.variables_of(("w1",))[0]
    exact = list(polynomial.variables) == ["w1"] and float(np.abs((polynomial - w1 * w1).coefficients).max(initial=0.0)) == 0
    report.add("sector: V = (eta - eta_e)^2 exactly", exact and list(V["z_of_eta"]) == ["w1"]
               and V["z_of_eta"]["w1"] == zd["eta"][0], "")
    alpha4 = float(data["constants"]["alpha4"])
    report.add("sector: alpha4 <= 2 rate (exactly)", 0 < alpha4 <= 2 * rate, f"alpha4 = {alpha4:.6g}")


def check_circle_criterion(data: dict[str, Any], report: CheckReport) -> None:
    """Several internal states (certify.synthesis.sector_lmi): the circle-criterion LMI re-proved exactly.

    The form q = A eta + c + sum_k B_k phi_k(l_k' eta + b_k) is recomputed from the zero dynamics under the
    box's mu (which must be mu_e), the sectors recomputed about every point of the stored Krawczyk box
    (re-proved by certify.certificate.equilibrium), and N >= 0 proved by exact LDL' from the stored rationals
    P, tau, eps; the stored sectors, V and the alpha constants must be those the proof gives.
    """
    zd, proof, region = data["zero_dynamics"], data["proof"], data["region"]
    report.add("circle criterion: the region is all of R^n (no constraints)", not region.get("constraints") and
               not region.get("equalities"), "")
    names = {n: sympy.Symbol(n, real=True) for n in zd["eta"]} | {"mu": MU}
    etas = tuple(names[n] for n in zd["eta"])
    record = proof["equilibrium"]
    mu = Fraction(str(record["mu"]))
    report.add("circle criterion: the equilibrium is a Krawczyk box under mu_e, no manifold equations",
               proof["kind"] == "circle-criterion-lmi" and record["kind"] == "enclosure" and
               mu == Fraction(float(data["mu_e"])) and not zd.get("manifold"), "")
    box = Enclosure.from_dict(record["enclosure"])
    q = [parse_expression(text, names, key=f"zero_dynamics.q[{i}]").subs(MU, sympy.Rational(mu.numerator,
                                                                                               mu.denominator))
         for i, text in enumerate(zd["q"])]
    form = circle_form(q, etas)
    report.add("circle criterion: q = A eta + c + sum_k B_k phi_k(l_k' eta + b_k), rational A, B, l (recomputed)",
               form is not None and bool(form[1]), "")
    if form is None or not form[1]:
        return
    A, terms = form
    report.add("circle criterion: the enclosures' settings are the checker's", float(proof["tail"]) == TAIL and
               int(proof["cells"]) == CELLS, "")
    sectors = [sector_of(term, box) for term in terms]
    stored = _whole(proof, "sectors")
    same = len(stored) == len(terms) and all(
        s["kind"] == t.kind and s["argument"] == t.argument(etas) and s["B"] == [str(c) for c in t.B]
        and s["lower"] == a and s["upper"] == b for s, t, (a, b) in zip(stored, terms, sectors))
    report.add("circle criterion: the stored sectors are the recomputed outward-rounded interval bounds about "
               "every point of the box", same, "")
    n = A.rows
    P = sympy.Matrix(n, n, lambda i, j: sympy.Rational(str(Fraction(str(proof["P"][i][j])))))
    tau = [sympy.Rational(str(Fraction(str(t)))) for t in proof["tau"]]
    eps = sympy.Rational(str(Fraction(str(proof["epsilon"]))))
    ok, why = proved(A, terms, sectors, P, tau, eps) if len(tau) == len(terms) else (False, "one tau per sector")
    report.add("circle criterion: N = -[[A'P + PA + eps I, PB], [B'P, 0]] - sum tau_k S_k >= 0 exactly "
               "(V' <= -eps |eta - e*|^2 for every eta)", ok, why)
    alpha1, alpha2 = (sympy.Rational(str(Fraction(str(proof[k])))) for k in ("alpha1", "alpha2"))
    identity = sympy.eye(n)
    report.add("circle criterion: alpha1 I < P < alpha2 I (exact LDL')", alpha1 > 0 and
               exact_positive_definite(P - alpha1 * identity) and exact_positive_definite(alpha2 * identity - P),
               f"alpha1 = {float(alpha1):.6g}, alpha2 = {float(alpha2):.6g}")
    constants = data["constants"]
    report.add("circle criterion: alpha1..alpha4 are the proved ones (rounded safely)",
               0 < float(constants["alpha1"]) <= down(alpha1) and float(constants["alpha2"]) >= up(alpha2) and
               float(constants["alpha3"]) >= up(2 * alpha2) and 0 < float(constants["alpha4"]) <= down(eps), "")
    _check_quadratic_V(data, zd, P, report)


def _check_quadratic_V(data: dict[str, Any], zd: dict, P: sympy.Matrix, report: CheckReport) -> None:
    """V is w'Pw (floats of the exact P) in w = eta - eta_e, with w_i the i-th internal coordinate."""
    V, n = data["V"], P.rows
    names = tuple(f"w{i + 1}" for i in range(n))
    w = Polynomial.variables_of(names)
    expected = sum((float(P[i, j]) * w[i] * w[j] for i in range(n) for j in range(n)), Polynomial.zero(names))
    polynomial = Polynomial.from_dict(V["polynomial"])
    same = list(polynomial.variables) == list(names) and float(
        np.abs((polynomial - expected).coefficients).max(initial=0.0)) <= 1e-12 * float(np.abs(np.array(P, dtype=float)).max())
    coordinates = dict(_whole(V, "z_of_eta")) == dict(zip(names, zd["eta"]))
    report.add("circle criterion: V = (eta - eta_e)' P (eta - eta_e) with the proved P", same and coordinates and
               list(V["z_e"]) == list(data["eta_e"]), "")


def _whole(data: dict, key: str):
    """data[key] read as one value (its subtree counts as checked when data is a tracked certificate)."""
    return data.consume(key) if hasattr(data, "consume") else data[key]
