"""Closed-loop validation of a certificate: the actual filters, simulated (paper Sections V-VI).

Two things are run for every problem: the declared safety filter from the problem's x0 (what
the user would deploy), and — for a certificate with a feedback kappa — a Monte Carlo batch of
the "min phase" controller mu = kappa(eta(x)) from initial states sampled inside the certified
region (and a few outside). A fixed-input certificate claims boundedness for every gamma, so a
divergent run from inside its region turns the verdict to ``refuted`` (and says so loudly).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import sympy

from certify.model.certificate import Certificate
from certify.synthesis.kappa import kappa_expression
from certify.validation.montecarlo import monte_carlo
from certify.analysis.normal_form import NormalForm
from certify.validation.simulate import simulate

INSIDE_RUNS = 24
OUTSIDE_RUNS = 6
VALIDATION_DT = 0.005
"""Control period of the validation simulations (seconds), unless the problem's dt is larger."""


def _sampler(certificate: Certificate, nf: NormalForm, inside: bool):
    """Initial states x with eta(x) inside (or outside) the certified region and phi(x) >= 0."""
    eta_e = np.array(certificate.eta_e, dtype=float)
    region = certificate.region
    solved = nf.inversion.solved
    xi_of_phi = nf.cascade.T.inv()
    functions = sympy.lambdify(list(nf.xi_symbols) + list(nf.eta_symbols), [solved[s] for s in nf.states],
                               modules="numpy")
    N, r = len(eta_e), nf.relative_degree
    mu_e = float(certificate.mu_e or 0.0)
    phi_scale = np.array([float(g) for g in nf.cascade.Gamma]) * max(mu_e, 1.0) * 2.0
    P = np.array(certificate.V["P"], dtype=float) if certificate.V and certificate.V.get("kind") == "quadratic" \
        else np.eye(N)
    rho = region.get("rho")
    radius = 5.0 * max(1.0, float(np.abs(eta_e).max(initial=0.0)))
    T_inv = np.array(xi_of_phi, dtype=float)

    def sample(rng: np.random.Generator, count: int) -> np.ndarray:
        points = []
        for _ in range(200 * count):  # rejection sampling; give up on regions the domain excludes
            if len(points) >= count:
                break
            direction = rng.normal(size=N)
            direction /= np.linalg.norm(direction)
            if region["kind"] == "sublevel" and rho is not None:
                scale = np.sqrt(rho / float(direction @ P @ direction))
                length = scale * (rng.uniform(0.05, 0.95) if inside else rng.uniform(1.5, 3.0))
            else:
                length = radius * rng.uniform(0.05, 1.0) if inside else radius * rng.uniform(2.0, 3.0)
            eta = eta_e + length * direction
            phi = rng.uniform(0.0, 1.0, size=r) * phi_scale
            xi = T_inv @ phi
            x = np.array(functions(*xi, *eta), dtype=float)
            if _in_box(nf, x):
                points.append(x)
        return np.array(points).reshape(-1, len(nf.states))

    return sample


def _in_box(nf: NormalForm, x: np.ndarray) -> bool:
    for s, (lo, hi) in nf.problem.bounds.items():
        value = x[list(nf.states).index(s)]
        if not float(lo) <= value <= float(hi):
            return False
    return bool(np.all(np.isfinite(x)))


def _certified_gamma(certificate: Certificate) -> float | None:
    """gamma_min of the composite certificate when gamma matters (positive feedback), else None."""
    section = certificate.gamma or {}
    if section.get("gamma_matters") and section.get("gamma_min"):
        return float(section["gamma_min"])
    return None


def validate(certificate: Certificate, nf: NormalForm, *, progress=None, t_final: float | None = None,
             dt: float | None = None) -> tuple[Certificate, dict[str, Any]]:
    """Run the declared filter from x0 and, when there is a kappa, Monte Carlo of mu = kappa(eta).

    Returns the certificate (turned to ``refuted`` if a fixed-input claim failed in simulation)
    and the validation summary.
    """
    problem = nf.problem
    summary: dict[str, Any] = {}
    # The validation runs hold the control over VALIDATION_DT at least: ten times fewer QP solves than
    # the paper's 1 ms, with the same closed-loop behaviour on the bundled problems (stated in the summary).
    dt = dt if dt is not None else max(float(problem.dt), VALIDATION_DT)
    summary["dt"] = dt
    if problem.x0 is not None:
        controller = "clf-cbf-qp" if problem.filter.clf is not None else "filter"
        run = simulate(problem, controller, t_final=t_final, dt=dt)
        summary["filter_from_x0"] = run.to_json()
    kappa = kappa_expression(certificate, nf)
    if certificate.verdict != "certified" or kappa is None or nf.inversion.leftover:
        return certificate, summary
    if progress:
        progress(f"{problem.name}: Monte Carlo of mu = kappa(eta): {INSIDE_RUNS} runs inside, {OUTSIDE_RUNS} outside")
    rng = np.random.default_rng(0)
    inside = _sampler(certificate, nf, True)(rng, INSIDE_RUNS)
    outside = _sampler(certificate, nf, False)(rng, OUTSIDE_RUNS)
    if not len(inside):
        summary["monte_carlo"] = {"skipped": "no initial state of the certified region lies in the domain"}
        return certificate, summary
    gamma = _certified_gamma(certificate)
    if gamma is not None:
        summary["gamma"] = {"value": gamma, "why": "the certified gamma_min (certify.gamma.search)"}
    batch = monte_carlo(problem, "minphase", kappa=kappa, gamma=gamma, inside_sampler=lambda _rng, count: inside[:count],
                        outside_sampler=(lambda _rng, count: outside[:count]) if len(outside) else None,
                        runs=len(inside), outside_runs=len(outside) or None, t_final=t_final, dt=dt, seed=0)
    summary["monte_carlo"] = batch.to_json()
    claims_every_gamma = certificate.condition == "fixed-input" or certificate.method == "lmi-fixed-input"
    if batch.refuted and claims_every_gamma:
        message = (f"BUG OR FALSE CERTIFICATE: {len(batch.divergent_inside)} run(s) of mu = kappa(eta) diverged from "
                   f"inside the certified region, e.g. from x0 = {list(batch.divergent_inside[0][0])}: "
                   f"{batch.divergent_inside[0][1]}. The verdict is turned to refuted; please report this.")
        summary["alarm"] = message
        certificate = certificate.with_(verdict="refuted", method=certificate.method + "+simulation",
                                        reason=message + " (certificate claimed: " + certificate.reason + ")")
    elif batch.refuted:
        summary["note"] = (f"{len(batch.divergent_inside)} inside run(s) diverged at the problem's gamma: the positive-"
                           "feedback certificate holds for the zero dynamics, and the full system needs gamma large "
                           "enough (Theorem 2); see gamma_min")
    return certificate, summary
