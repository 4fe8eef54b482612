"""Certification of the CBF minimum-phase conditions (paper Defs. 3, 4, 6; Theorems 1, 2).

``certify_problem(problem)`` returns a ``Certificate`` with one of three verdicts:

* ``certified``: a kappa >= 0 and a V meeting the alpha conditions (eq. min-phase-lyap) were
  found AND re-verified independently (exact rational checks for LMIs, the SOS engine's sound
  Gram test, dense sampling and a falsification search);
* ``refuted``: a proof that the condition cannot hold (an eigenvector, a zero dynamics without
  equilibrium), stated in the reason;
* ``inconclusive``: nothing found with the settings tried (the reason says what and what next).

Linear systems go through ``certify.synthesis.lmi`` (exact); polynomial and trigonometric ones through
``certify.synthesis.nonlinear`` (SOS). Several inputs: the closed-loop condition (Def. 6) under the
declared filter, plus the tool's own design of the input directions that do not enter mu.
"""

from __future__ import annotations

import sympy

from certify.analysis.normal_form import NormalForm, normal_form
from certify.analysis.zero_dynamics import ZeroDynamics, zero_dynamics
from certify.model.certificate import Certificate, software_versions
from certify.model.problem import Problem
from certify.synthesis.linear import Progress, certify_linear
from certify.synthesis.nonlinear import certify_nonlinear


def certify_problem(problem: Problem, *, progress: Progress | None = None, nf: NormalForm | None = None) -> Certificate:
    """Run certification for one problem (analysis included) and return the certificate."""
    say = progress or (lambda message: None)
    nf = nf or normal_form(problem)
    zd = zero_dynamics(nf)
    say(f"{problem.name}: relative degree {nf.relative_degree}, {len(nf.eta)} internal state(s), "
        f"{'linear' if nf.linear is not None else 'nonlinear'}")
    if nf.linear is not None and zd.A_eta is not None:
        certificate = certify_linear(nf, zd, say)
    else:
        certificate = certify_nonlinear(nf, zd, say)
    meta = {"problem_sha256": problem.sha256, "problem_text": problem.source_text,
            "parameter_overrides": dict(problem.overrides), "source": problem.source,
            "software": software_versions(), "eta": [sympy.sstr(e) for e in nf.eta], "eta_style": nf.eta_style,
            "normal_form": _normal_form_summary(nf, zd)}
    return certificate.with_(meta=meta)


def _normal_form_summary(nf: NormalForm, zd: ZeroDynamics) -> dict:
    return {"relative_degree": nf.relative_degree, "gamma": [float(g) for g in nf.cascade.gamma],
            "k": [float(k) for k in nf.cascade.k], "Gamma": [float(g) for g in nf.cascade.Gamma],
            "xi": [sympy.sstr(e) for e in nf.xi], "phi": [sympy.sstr(e) for e in nf.phi], "mu": sympy.sstr(nf.mu),
            "zero_dynamics": [sympy.sstr(q) for q in zd.q], "singular_set": list(nf.singular_set.equations),
            "warnings": list(nf.warnings)}
