"""The smallest certified gamma_min: bisection over gamma of the composite certificate, and its summary."""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any
import numpy as np

from certify.analysis.normal_form import NormalForm
from certify.errors import CertifyError
from certify.gamma.closed_loop import closed_loop
from certify.gamma.composite import StepResult, linearisation, build_polynomial_program, build_program, solve_at
from certify.gamma.loop import ClosedLoop, CompositeProgram
from certify.gamma.settings import CERTIFIED, FIXED_INPUT_FACTORS, Progress, UNKNOWN, X0_DOUBLINGS, ZD_TARGET_FRACTION
from certify.gamma.theorem import zero_dynamics_V, theorem_bound
from certify.model.certificate import Certificate


@dataclass(frozen=True)
class GammaResult:
    """The outcome of the gamma_min search (see module docstring); plain data via ``to_json``."""

    gamma_min: float | None
    gamma_min_theorem: float | None
    gamma_matters: bool
    bracket: tuple[float | None, float | None]
    steps: tuple[StepResult, ...]
    region: dict
    x0_in_region: bool | None
    certificate: dict | None
    theorem: dict
    clf_cbf_qp: dict
    reason: str
    profile: tuple[float, ...]
    tol: float
    notes: tuple[str, ...] = ()
    timing: dict = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        ratio = (self.gamma_min_theorem / self.gamma_min if self.gamma_min and self.gamma_min_theorem else None)
        return {"gamma_min": self.gamma_min, "gamma_min_theorem": self.gamma_min_theorem,
                "theorem_over_certified": ratio, "gamma_matters": self.gamma_matters,
                "bracket": list(self.bracket), "steps": [s.to_json() for s in self.steps], "region": self.region,
                "x0_in_region": self.x0_in_region, "composite": self.certificate, "theorem": self.theorem,
                "clf_cbf_qp": self.clf_cbf_qp, "reason": self.reason, "profile": list(self.profile), "tol": self.tol,
                "notes": list(self.notes), "timing": self.timing}


def _kappa_text(loop: ClosedLoop) -> str:
    if loop.polynomial:
        return f"polynomial kappa ({loop.kappa_kind}) of degree {loop.kappa_ref.degree}"
    return "kappa = max(0, mu_e - K(eta - eta_e))"


def _zero_dynamics_program(loop: ClosedLoop, certificate: Certificate) -> CompositeProgram:
    P_V, rho_V = zero_dynamics_V(loop, certificate)
    cp = build_polynomial_program(loop, "zero-dynamics")
    cp.target_Y = P_V / (ZD_TARGET_FRACTION * rho_V)
    return cp


def _zd_decay(certificate: Certificate, loop: ClosedLoop | None = None) -> float:
    if loop is not None and loop.polynomial:  # the zero dynamics' linearisation (w = 0), gamma-independent here
        r = loop.r
        J = linearisation(loop, 1.0)[r:, r:]
        return float(max(-np.linalg.eigvals(J).real.max(), 1e-3))
    zd = certificate.zero_dynamics or {}
    if zd.get("kind") == "linear":
        A = np.array(zd["A"], dtype=float)
        b = np.array(zd["b"], dtype=float)
        if certificate.kappa and certificate.kappa.get("kind") == "saturated-linear":
            A = A - np.outer(b, np.array(certificate.kappa["K"], dtype=float))
        return float(-np.linalg.eigvals(A).real.max())
    alpha = certificate.constants or {}
    a2, a4 = alpha.get("alpha2"), alpha.get("alpha4")
    return float(a4 / a2) if a2 and a4 else 0.1


def find_gamma_min(nf: NormalForm, certificate: Certificate, *, profile: Sequence[float] | None = None,
                   tol: float = 0.02, progress: Progress | None = None, max_doublings: int = 12,
                   check: bool = True, x0_doublings: int = X0_DOUBLINGS,
                   time_budget: float | None = None) -> GammaResult:
    """The smallest gamma_min with a certified composite W (bisection; module docstring).

    ``time_budget`` (seconds): stop refining the bracket once it is spent; the result is still a
    certified gamma (the bracket's upper end), with the tolerance reached so far stated.
    """
    say = progress or (lambda message: None)
    name = nf.problem.name
    if certificate.verdict != "certified":
        raise CertifyError(f"{name}: no certified zero-dynamics condition ({certificate.verdict}): gamma_min needs a "
                           "kappa and V")
    loop = closed_loop(nf, certificate, profile)
    x0 = np.array(nf.problem.x0, dtype=float) if nf.problem.x0 is not None else None
    fixed = loop.fixed_input
    global_ = fixed and not loop.box
    cp = build_program(loop, x0=(x0 is not None and not fixed), global_=global_)
    decay = _zd_decay(certificate, loop)
    theorem = theorem_bound(nf, certificate, loop, fixed_gamma=loop.gamma_ref * FIXED_INPUT_FACTORS[0])
    steps: list[StepResult] = []
    started = time.perf_counter()

    def step(gamma: float) -> StepResult:
        result = solve_at(cp, gamma, zd_decay=decay, x0=x0, check=check)
        steps.append(result)
        say(f"{name}: gamma = {gamma:.5g}: {result.outcome} ({result.solves} solve(s), solver "
            f"{result.solver_time * 1e3:.1f} ms)")
        return result

    notes = list(loop.notes)
    if fixed:
        tried = [loop.gamma_ref * f for f in FIXED_INPUT_FACTORS]
        results = [step(g) for g in tried]
        good = [r for r in results if r.outcome == CERTIFIED]
        bad = [r for r in results if r.outcome != CERTIFIED]
        best = min(good, key=lambda r: r.gamma) if good else None
        reason = ("fixed input (kappa constant): dkappa/deta = 0, so dphi' = A_gamma dphi decouples from eta and "
                  "dphi -> 0 at rate gamma_min for every gamma > 0; the zero dynamics under the constant mu_e do the "
                  "rest (Theorem 1's cascade argument). gamma does not matter: gamma_min is reported as the smallest "
                  f"gamma checked ({tried[0]:.4g}); the composite W was certified at "
                  f"{len(good)} of {len(tried)} gammas from {tried[0]:.4g} to {tried[-1]:.4g}")
        if bad:
            reason += ("; not at " + ", ".join(f"{r.gamma:.4g} ({r.outcome})" for r in bad) +
                       " (a regional polynomial certificate: the coupling through phi is bounded only on the box)")
        bracket = (None, best.gamma if best else None)
        chosen = best
        gamma_min = best.gamma if best else None
    else:
        target_note = None
        if loop.polynomial:
            cp_zd = None
            if x0 is not None:
                g = loop.gamma_ref
                probe = []
                for _ in range(x0_doublings + 1):
                    r = step(g)
                    probe.append(r)
                    if r.outcome == CERTIFIED:
                        break
                    g *= 2
                if probe[-1].outcome != CERTIFIED:
                    target_note = (f"x0 is outside every certified region tried: no W with x0 in {{W <= 1}} at gamma = "
                                   + ", ".join(f"{r.gamma:.4g}" for r in probe) + "; the region is instead required to "
                                   f"contain the zero-dynamics target {{dphi = 0, V(eta - eta_e) <= {ZD_TARGET_FRACTION:g} "
                                   "rho_V} (V, rho_V of the zero-dynamics certificate)")
                    cp_zd = _zero_dynamics_program(loop, certificate)
            else:
                cp_zd = _zero_dynamics_program(loop, certificate)
                target_note = (f"no x0: the region is required to contain {{dphi = 0, V(eta - eta_e) <= "
                               f"{ZD_TARGET_FRACTION:g} rho_V}}")
            if cp_zd is not None:
                cp, x0_used = cp_zd, None
            else:
                x0_used = x0
            if target_note:
                notes.append(target_note)
        else:
            x0_used = x0
        def step_t(gamma: float) -> StepResult:
            result = solve_at(cp, gamma, zd_decay=decay, x0=x0_used, check=check)
            steps.append(result)
            say(f"{name}: gamma = {gamma:.5g} ({cp.target if loop.polynomial else 'region'}): {result.outcome} "
                f"({result.solves} solve(s), solver {result.solver_time * 1e3:.1f} ms)")
            return result

        def halve_down(g, chosen, hi):
            """Halve gamma from a certified g until a step fails: (certified step, its gamma, failed gamma or None)."""
            lo = None
            for _ in range(max_doublings):
                g = g / 2
                r = step_t(g)
                if r.outcome != CERTIFIED:
                    lo = g
                    break
                chosen, hi = r, g
            return chosen, hi, lo

        chosen, lo, hi = None, None, None
        g = loop.gamma_ref
        if loop.polynomial and cp.target == "x0":
            g = max(s.gamma for s in steps)  # the first gamma with x0 certified (doublings above)
            below = [s.gamma for s in steps if s.outcome != CERTIFIED]
            first = steps[-1]
            chosen, hi = first, g
            lo = max(below) if below else None
            if lo is None:
                chosen, hi, lo = halve_down(g, chosen, hi)
        else:
            first = step_t(g)
            if first.outcome == CERTIFIED:
                chosen, hi, lo = halve_down(g, first, g)
            else:
                lo = g
                for _ in range(max_doublings):
                    g = g * 2
                    r = step_t(g)
                    if r.outcome == CERTIFIED:
                        chosen, hi = r, g
                        break
                    lo = g
        if chosen is not None and lo is not None:
            while hi / lo - 1 > tol:
                if time_budget is not None and time.perf_counter() - started > time_budget:
                    say(f"{name}: time budget of {time_budget:g} s spent: bracket [{lo:.5g}, {hi:.5g}] kept")
                    break
                mid = float(np.sqrt(lo * hi))
                r = step_t(mid)
                if r.outcome == CERTIFIED:
                    chosen, hi = r, mid
                else:
                    lo = mid
        gamma_min = hi if chosen is not None else None
        bracket = (lo, hi)
        unknown = [r for r in steps if r.outcome == UNKNOWN]
        if chosen is None:
            reason = (f"no composite certificate up to gamma = {g:.4g} (started at the problem's gamma "
                      f"{loop.gamma_ref:g}, doubling {max_doublings} times)")
        else:
            low_step = next((s for s in reversed(steps) if abs(s.gamma - lo) < 1e-12), None) if lo else None
            reason = (f"positive feedback ({_kappa_text(loop)}, following gamma): the composite "
                      f"W = z'Pz (z = (D^-1 dphi, eta - eta_e)) decreases at rate lambda on "
                      f"{'the closed loop' if loop.polynomial else 'both pieces'} at gamma = "
                      f"{hi:.5g}; at gamma = {lo:.5g} it is {low_step.outcome if low_step else 'not certified'} "
                      f"(bracket [{lo:.5g}, {hi:.5g}], relative tolerance {tol:g})") if lo else (
                      f"certified down to gamma = {hi:.5g} (no failing gamma found while halving)")
        if loop.polynomial and chosen is not None:
            reason += ("; W' <= -lambda W is certified on an outer ellipsoid B containing {W <= 1}, which is therefore "
                       "forward invariant, and the region contains " + ("x0" if cp.target == "x0" else
                       f"the zero-dynamics target (x0 is outside, see notes)"))
        if unknown:
            reason += f"; {len(unknown)} step(s) came back unknown and were counted as not certified"
    region, x0_in = {"kind": "none", "description": "no composite certificate"}, None
    data = chosen.certificate if chosen else None
    if data is not None:
        P = np.array(data["P"])
        rho = data["rho"]
        if rho is None:
            region = {"kind": "global", "description": "all of x (W is a global Lyapunov function of the closed loop)"}
        else:
            zy = (f"y(x), W = y'Py, y = ({', '.join(loop.variables)}) the exact recast (sin, cos - 1 of the angles) "
                  "of z = (D^-1 (phi - Gamma kappa(eta)), eta - eta_e)") if loop.is_recast else \
                "z(x), W = z'Pz, z = (D^-1 (phi - Gamma kappa(eta)), eta - eta_e)"
            region = {"kind": "sublevel", "rho": rho,
                      "description": f"{{x : W({zy.split(',')[0]}) <= {rho:.6g}}}, {zy.split(', ', 1)[1]} at gamma = "
                                     f"{data['gamma']:.5g}" +
                                     (" within the domain " + "; ".join(loop.box_text) if loop.box_text else "")}
        if x0 is not None:
            z0 = loop.z_of_x(x0, data["gamma"])
            inside = rho is None or float(z0 @ P @ z0) <= rho * (1 + 1e-9)
            if loop.box:
                inside = inside and all(g.evaluate(z0) >= 0 for g in loop.box_at(data["s"]))
            x0_in = bool(inside)
        data = data | {"eta_e": loop.eta_e.tolist(), "ratios": list(loop.ratios), "gamma_ref": loop.gamma_ref,
                       "kappa_power": loop.kappa_power, "kappa_kind": loop.kappa_kind, "mu_e": loop.mu_e,
                       "K": None if loop.K is None else loop.K.tolist(),
                       "kappa_square": _kappa_square(certificate) if loop.polynomial else None,
                       "coordinates": "z = (w, e): w = D^-1 (phi - Gamma kappa_gamma(eta)), D = diag(1, s, .., s^(r-1)), "
                                      "s = gamma / gamma_ref, e = eta - eta_e"}
    clf = {"feasible_on_region": data is not None,
           "lambda": data["lambda"] if data else None,
           "statement": ("with W as the CLF and lambda as certified, u with mu(x, u) = kappa(eta(x)) satisfies "
                         "L_f W + L_g W u + lambda W <= 0 (the certificate) and the barrier constraint mu >= 0 "
                         "(kappa >= 0), so the CLF-CBF-QP (eq. clf-cbf-qp) is feasible on the region (corollary)")
           if data is not None else "no composite certificate, no feasibility claim"}
    if nf.multi_input:
        notes.append("several inputs: the closed loop is the declared filter's policy pi with mu = kappa (the "
                     "corollary of Theorem 2 for the closed-loop condition)")
    if theorem.get("notes"):
        notes.extend(theorem["notes"])
    solver_times = [t["solver"] for t in cp.timings]
    timing = {"solves": cp.solves, "first_solver_time": cp.first_solver_time, "total_wall": time.perf_counter() - started}
    return GammaResult(gamma_min, theorem["gamma_min_theorem"], not fixed, bracket, tuple(steps), region, x0_in, data,
                       theorem, clf, reason, loop.ratios, tol, tuple(notes), timing | {"solver_times": solver_times})


def _kappa_square(certificate: Certificate) -> dict | None:
    kappa = certificate.kappa or {}
    if kappa.get("kind") == "polynomial" and "square" in str(kappa.get("design", "")):
        return {"mu_e": float(kappa["mu_e"]), "K": [float(k) for k in kappa["K"]]}
    return None


def gamma_section(result: GammaResult) -> dict:
    """The ``Certificate.gamma`` section (JSON)."""
    return result.to_json()
