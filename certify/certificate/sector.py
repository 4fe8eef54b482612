"""Re-check of a sector certificate (certify.synthesis.nonpolynomial) from the file alone.

The zero dynamics q(eta, mu) come from the certificate (``zero_dynamics.q``, re-derived from the
problem text by provenance); under the stored mu_e the secant bound is recomputed by the same
outward-rounded interval enclosures (mpmath.iv, from the exact coefficients; never read from the
file), and the stored rate must not exceed it, with no slack: the rate is proved, not sampled. V must be
exactly (eta - eta_e)^2, and the numerical equilibrium close enough to the true one for the
enclosures' centre slack.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import sympy

from certify.analysis.zero_dynamics import MU
from certify.certificate.check_report import CheckReport
from certify.model.expressions import parse_expression
from certify.sos import Polynomial
from certify.synthesis.nonpolynomial import CELLS, CENTER_SLACK, SMALLEST_RATE, TAIL, equilibrium_residual, sector_rate


def check_sector(data: dict[str, Any], report: CheckReport) -> None:
    """The secant bound recomputed, V = (eta - eta_e)^2, and |q(eta_e)| / rate <= the centre slack."""
    zd, proof = data["zero_dynamics"], data["proof"]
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
    stored_terms = proof.consume("terms") if hasattr(proof, "consume") else proof["terms"]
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
