"""The pipeline as one call: problem -> normal form -> certificate -> validation.

``run_problem`` is what ``certify run`` does for each problem, and what the Python API's
``certify.certify`` returns; the CLI only prints.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import sympy


from certify.model.certificate import Certificate
from certify.analysis.normal_form import NormalForm, normal_form
from certify.model.problem import Problem
from certify.synthesis.verdict import certify_problem


@dataclass(frozen=True)
class RunOutcome:
    problem: Problem
    normal_form: NormalForm
    certificate: Certificate

    def run_json(self, certificate_path: str | None) -> dict[str, Any]:
        """The ``run --json`` object of problem-format.md."""
        c = self.certificate
        gamma = c.gamma or {}
        return {"problem": c.problem, "verdict": c.verdict, "condition": c.condition, "reason": c.reason,
                "method": c.method, "gamma_min": gamma.get("gamma_min"),
                "gamma_min_theorem": gamma.get("gamma_min_theorem"), "gamma_matters": gamma.get("gamma_matters"),
                "region": c.region,
                "x0_in_region": x0_in_region(self.normal_form, c), "certificate": certificate_path,
                "validation": c.validation}


GAMMA_TIME_BUDGET = 12.0
"""Seconds ``certify run`` spends refining each gamma_min bracket (``certify gamma`` has no budget)."""


def run_problem(problem: Problem, *, validation: bool = True, progress=None,
                gamma_time_budget: float | None = GAMMA_TIME_BUDGET) -> RunOutcome:
    nf = normal_form(problem)
    certificate = certify_problem(problem, nf=nf, progress=progress)
    certificate = gamma_stage(certificate, nf, progress=progress, time_budget=gamma_time_budget)
    if validation:
        from certify.validation.validate import validate

        certificate, summary = validate(certificate, nf, progress=progress)
        certificate = certificate.with_(validation=summary)
    return RunOutcome(problem, nf, certificate)


def gamma_stage(certificate: Certificate, nf: NormalForm, *, progress=None, **options) -> Certificate:
    """Fill ``Certificate.gamma`` with the smallest certified gamma_min (certify.gamma.search), when there is a kappa."""
    from certify.errors import CertifyError
    from certify.gamma.search import find_gamma_min, gamma_section

    if certificate.verdict != "certified" or not certificate.kappa:
        return certificate
    try:
        result = find_gamma_min(nf, certificate, progress=progress, **options)
    except CertifyError as error:
        return certificate.with_(gamma={"gamma_min": None, "gamma_min_theorem": None, "bracket": [None, None],
                                        "steps": [], "region": None, "x0_in_region": None,
                                        "reason": f"no composite certificate attempted: {error}"})
    return certificate.with_(gamma=gamma_section(result))


def x0_in_region(nf: NormalForm, certificate: Certificate) -> bool | None:
    """Whether the problem's x0 maps into the certified region of the zero dynamics (eta only)."""
    region = certificate.region
    if nf.problem.x0 is None or certificate.verdict != "certified":
        return None
    if region.get("kind") == "global":
        return True
    if region.get("kind") != "sublevel" or certificate.V is None:
        return None
    at_x0 = dict(zip(nf.states, nf.problem.x0))
    eta0 = np.array([float(e.subs(at_x0)) for e in nf.eta])
    center = np.array(certificate.V.get("center") or certificate.eta_e, dtype=float)
    if certificate.V["kind"] == "quadratic":
        P = np.array(certificate.V["P"], dtype=float)
        return bool((eta0 - center) @ P @ (eta0 - center) <= region["rho"])
    from certify.sos import Polynomial

    from certify.model.expressions import parse_expression

    V = Polynomial.from_dict(certificate.V["polynomial"])
    # the polynomial variables are w = z(eta) - z_e, with z the (recast) coordinates, e.g. sin(eta1)
    names = {str(s): sympy.Float(v) for s, v in zip(nf.eta_symbols, eta0)}
    z0 = np.array([float(parse_expression(text, names, key="V.z_of_eta")) for text in certificate.V["z_of_eta"].values()])
    e = z0 - np.array(certificate.V["z_e"], dtype=float)
    inside = all(Polynomial.from_dict(g).evaluate(e) >= 0 for g in region.get("constraints", []))
    rho = region.get("rho")
    return bool(inside and (rho is None or V.evaluate(e) <= rho))


