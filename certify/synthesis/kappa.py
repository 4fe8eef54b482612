"""kappa(eta) as data and as an expression, and how it follows gamma (the zero dynamics' Gamma_1 mu = h)."""

from __future__ import annotations

import sympy

from certify.analysis.normal_form import NormalForm
from certify.model.certificate import Certificate
from certify.model.expressions import parse_expression
from certify.model.problem import GAMMA


def gamma_scaling(nf: NormalForm) -> dict | None:
    """kappa_gamma = (gamma / gamma_min)^r kappa keeps h_d = Gamma_1 kappa fixed (validation.kappa_expression)."""
    if not nf.internal_sees_only_h:
        return None
    return {"gamma_min": float(min(nf.cascade.gamma)), "power": nf.relative_degree,
            "meaning": "kappa is certified at the problem's gamma; for gamma_i scaled by s = gamma/gamma_min use "
                       "s^r kappa (the zero dynamics see mu only through Gamma_1 mu = h)"}


def kappa_expression(certificate: Certificate, nf: NormalForm) -> sympy.Expr | None:
    """kappa(eta) as a sympy expression over eta1.. and gamma (built from numbers, never parsed).

    When the internal dynamics see phi only through h, the zero dynamics see mu only through
    Gamma_1 mu = h: the certified feedback is really a target h_d(eta) = Gamma_1 kappa(eta), and
    for another gamma (all gamma_i scaled by s = gamma / gamma_min) it becomes
    kappa_gamma = s^r kappa, since 1 / Gamma_1 = gamma_1 ... gamma_r. That is how the paper's
    cart-pole kappa = gamma^2 (cos theta_d - cos theta_max) behaves, and what makes "gamma large
    enough" meaningful. ``kappa["gamma_scaling"]`` records the factor used.
    """
    kappa = certificate.kappa
    if kappa is None:
        return None
    if kappa["kind"] == "constant":
        base = sympy.Float(kappa["mu_e"])
    elif kappa["kind"] == "saturated-linear":
        deviation = sum(sympy.Float(k) * (s - sympy.Float(e))
                        for k, s, e in zip(kappa["K"], nf.eta_symbols, kappa["eta_e"]))
        base = sympy.Max(0, sympy.Float(kappa["mu_e"]) - deviation)
    elif kappa["kind"] in ("polynomial", "user") and kappa.get("expression"):
        names = {str(s): s for s in nf.eta_symbols}
        base = parse_expression(kappa["expression"], names, key="kappa.expression")
    else:
        return None
    scaling = kappa.get("gamma_scaling")
    if scaling:
        base = (GAMMA / sympy.Float(scaling["gamma_min"])) ** scaling["power"] * base
    return base
