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
    elif kappa["kind"] in ("polynomial", "user", "saturated-polynomial") and kappa.get("expression"):
        names = {str(s): s for s in nf.eta_symbols}
        base = parse_expression(kappa["expression"], names, key="kappa.expression")
    else:
        return None
    scaling = kappa.get("gamma_scaling")
    if scaling:
        base = (GAMMA / sympy.Float(scaling["gamma_min"])) ** scaling["power"] * base
    return base


def negative_on_domain(nf: NormalForm, kappa: sympy.Expr, samples: int = 20000,
                       seed: int = 3) -> tuple[float, list[float]] | None:
    """A sampled witness that kappa(eta(x)) < 0 on the domain, or None if no sample is negative.

    The domain is the problem's: the [domain] box (+-DEFAULT_HALF_WIDTH where a state has no
    bounds), h >= 0 and the [domain] constraints. ``kappa`` is over eta1.. (gamma substituted).
    Returns (the smallest value, the eta where). A negative sample proves kappa is not >= 0; no
    negative sample proves nothing.
    """
    import numpy as np

    from certify.analysis.symbolic import numeric

    to_x = dict(zip(nf.eta_symbols, nf.eta))
    exprs = [kappa.subs(to_x), nf.problem.h, *nf.problem.constraints, *nf.eta]
    points = nf.box.sample(samples, seed=seed)
    values = list(numeric(exprs, nf.states)(points))
    k, h, rest = values[0], values[1], values[2:]
    constraints, eta = rest[:len(nf.problem.constraints)], np.column_stack(rest[len(nf.problem.constraints):])
    keep = np.isfinite(k) & (h >= 0)
    for g in constraints:
        keep &= g >= 0
    if not keep.any() or k[keep].min() >= 0:
        return None
    index = np.flatnonzero(keep)[np.argmin(k[keep])]
    return float(k[index]), [float(v) for v in eta[index]]


def negative_text(witness: tuple[float, list[float]]) -> str:
    value, eta = witness
    return f"min {value:.3g} at eta = [" + ", ".join(f"{v:.4g}" for v in eta) + "], sampled on the domain"


def with_kappa_origin(certificate: Certificate, nf: NormalForm, refused: str | None = None) -> Certificate:
    """Record where the kappa came from, and what became of a [feedback] kappa that was not used.

    ``kappa["origin"]``: "user" (the [feedback] kappa, certified as given) or "designed".
    When the problem has a [feedback] kappa that is not the certified one:
    ``kappa["user_kappa_refused"]`` (it was tried and refused: why) or
    ``kappa["user_kappa_not_tried"]`` (why it was not needed or not examined). The reason says
    the same; without a kappa section (refuted, inconclusive) the reason and ``notes`` carry it.
    """
    user = nf.problem.kappa
    kappa = certificate.kappa
    if kappa is not None:
        kappa = kappa | {"origin": "user" if kappa.get("kind") == "user" else "designed"}
    if user is None or (kappa is not None and kappa["origin"] == "user"):
        return certificate.with_(kappa=kappa)
    if refused:
        key, sentence = "user_kappa_refused", f"The [feedback] kappa was refused: {refused}"
    else:
        key, why = "user_kappa_not_tried", _not_tried(certificate, nf)
        sentence = f"The [feedback] kappa was not examined: {why}"
        refused = why
    witness = negative_on_domain(nf, user.subs(GAMMA, sympy.nsimplify(min(nf.cascade.gamma))))
    if witness is not None and "not >= 0" not in refused:
        refused += f"; it is not >= 0 on the domain ({negative_text(witness)})"
        sentence += f"; it is not >= 0 on the domain ({negative_text(witness)})"
    if kappa is not None:
        kappa = kappa | {key: refused}
        sentence += "; the kappa certified here is certify's own design."
    else:
        sentence += "."
    reason = certificate.reason if refused in certificate.reason else f"{certificate.reason}. {sentence}"
    return certificate.with_(kappa=kappa, reason=reason, notes=[*certificate.notes, sentence])


def _not_tried(certificate: Certificate, nf: NormalForm) -> str:
    if certificate.verdict == "refuted":
        return "the refutation holds for every feedback kappa >= 0"
    if certificate.verdict == "certified" and certificate.condition == "fixed-input":
        return "a constant input mu_e already certifies the zero dynamics (Def. 3), which needs no feedback"
    if nf.linear is not None:
        return "linear zero dynamics are decided by certify's own LMI design; a given kappa is certified only for " \
               "nonlinear zero dynamics"
    return "the search ended before the given kappa was tried"
