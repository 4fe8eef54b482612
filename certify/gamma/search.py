"""The smallest certified gamma_min: bisection over gamma of the composite certificate, and its summary."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from certify.analysis.normal_form import NormalForm
from certify.errors import CertifyError
from certify.gamma.bounded_law import exact_kappa, x0_in_sublevel
from certify.gamma.closed_loop import closed_loop
from certify.gamma.composite import (
    StepResult,
    build_polynomial_program,
    build_program,
    linearisation,
    solve_at,
)
from certify.gamma.loop import ClosedLoop, CompositeProgram
from certify.gamma.settings import (
    CERTIFIED,
    FIXED_INPUT_FACTORS,
    UNKNOWN,
    REFINEMENT_STEPS,
    X0_DOUBLINGS,
    ZD_TARGET_FRACTION,
    Progress,
)
from certify.gamma.theorem import theorem_bound, zero_dynamics_V
from certify.model.certificate import Certificate
from certify.sos import ProgramFamily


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
    cascade: dict | None = None

    def to_json(self) -> dict[str, Any]:
        if self.cascade is not None:  # the designed cascade's bound (certify.gamma.cascade_bound): no composite
            return {"gamma_min": None, "gamma_min_theorem": None, "gamma_matters": False, "bracket": [None, None],
                    "steps": [], "region": self.region, "x0_in_region": self.x0_in_region, "composite": None,
                    "cascade": self.cascade, "reason": self.reason, "notes": list(self.notes),
                    "timing": self.timing}
        ratio = (self.gamma_min_theorem / self.gamma_min if self.gamma_min and self.gamma_min_theorem else None)
        return {"gamma_min": self.gamma_min, "gamma_min_theorem": self.gamma_min_theorem,
                "theorem_over_certified": ratio, "gamma_matters": self.gamma_matters,
                "bracket": list(self.bracket), "steps": [s.to_json() for s in self.steps], "region": self.region,
                "x0_in_region": self.x0_in_region, "composite": self.certificate, "theorem": self.theorem,
                "clf_cbf_qp": self.clf_cbf_qp, "reason": self.reason, "profile": list(self.profile), "tol": self.tol,
                "notes": list(self.notes), "timing": self.timing}


def _kappa_text(loop: ClosedLoop) -> str:
    if loop.polynomial and loop.is_recast:
        form = (loop.recast.kappa_square or {}).get("form")
        return f"kappa ({loop.kappa_kind}) >= 0 by its form ({form}), of degree {loop.kappa_ref.degree} in the recast y"
    if loop.polynomial:
        return f"polynomial kappa ({loop.kappa_kind}) of degree {loop.kappa_ref.degree}"
    return "kappa = max(0, mu_e - K(eta - eta_e))"


def _zero_dynamics_program(loop: ClosedLoop, certificate: Certificate) -> CompositeProgram:
    P_V, rho_V = zero_dynamics_V(loop, certificate)
    cp = build_polynomial_program(loop, "zero-dynamics")
    cp.target_Y = P_V / (ZD_TARGET_FRACTION * rho_V)
    return cp


def _zd_decay(certificate: Certificate, loop: ClosedLoop | None = None) -> float:
    if loop is not None and loop.polynomial and not loop.is_recast:  # the zero dynamics' linearisation (w = 0), gamma-independent here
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


class _Steps:
    """The bisection's solves: one composite program, the steps taken so far, their progress lines."""

    def __init__(self, nf: NormalForm, loop: ClosedLoop, cp: CompositeProgram, *, decay: float, check: bool,
                 say: Progress) -> None:
        self.name, self.loop, self.cp, self.decay, self.check, self.say = nf.problem.name, loop, cp, decay, check, say
        self.steps: list[StepResult] = []

    def solve(self, gamma: float, x0: np.ndarray | None, label: str = "") -> StepResult:
        ProgramFamily.of(self.cp.prog)  # the steps re-solve one structure: SCS warm starts, per-solve history
        result = solve_at(self.cp, gamma, zd_decay=self.decay, x0=x0, check=self.check)
        self.steps.append(result)
        self.say(f"{self.name}: gamma = {gamma:.5g}{label}: {result.outcome} ({result.solves} solve(s), solver "
                 f"{result.solver_time * 1e3:.1f} ms)")
        return result


def find_gamma_min(nf: NormalForm, certificate: Certificate, *, profile: Sequence[float] | None = None,
                   tol: float = 0.02, progress: Progress | None = None, max_doublings: int = 12,
                   check: bool = True, x0_doublings: int = X0_DOUBLINGS,
                   refinements: int | None = REFINEMENT_STEPS, time_budget: float | None = None) -> GammaResult:
    """The smallest gamma_min with a certified composite W (bisection; the gamma stage's docstring).

    ``refinements``: at most this many bisection steps refine the bracket (None: until ``tol``);
    ``time_budget`` (seconds, only when asked for): also stop refining once it is spent. Either way
    the result is a certified gamma (the bracket's upper end), with the tolerance reached stated.
    """
    say = progress or (lambda message: None)
    if certificate.verdict != "certified":
        raise CertifyError(f"{nf.problem.name}: no certified zero-dynamics condition ({certificate.verdict}): "
                           "gamma_min needs a kappa and V")
    if nf.inversion.leftover and "design" in (certificate.zero_dynamics or {}):
        return _cascade_result(nf, certificate, say)
    loop = closed_loop(nf, certificate, profile)
    x0 = np.array(nf.problem.x0, dtype=float) if nf.problem.x0 is not None else None
    fixed = loop.fixed_input
    cp = build_program(loop, x0=(x0 is not None and not fixed), global_=fixed and not loop.box)
    theorem = theorem_bound(nf, certificate, loop, fixed_gamma=loop.gamma_ref * FIXED_INPUT_FACTORS[0])
    runner = _Steps(nf, loop, cp, decay=_zd_decay(certificate, loop), check=check, say=say)
    started = time.perf_counter()
    notes = list(loop.notes)
    if fixed:
        chosen, bracket, reason = _fixed_input_gammas(loop, runner, x0)
        gamma_min = chosen.gamma if chosen else None
    else:
        x0_used = _feedback_target(loop, certificate, runner, x0, x0_doublings, notes)
        label = f" ({runner.cp.target if loop.polynomial else 'region'})"
        chosen, lo, hi, g = _bracket(loop, runner, lambda gamma: runner.solve(gamma, x0_used, label),
                                     max_doublings=max_doublings, tol=tol, refinements=refinements,
                                     time_budget=time_budget, started=started)
        gamma_min = hi if chosen is not None else None
        bracket = (lo, hi)
        reason = _feedback_reason(loop, runner, chosen, lo, hi, g, max_doublings=max_doublings, tol=tol)
    region, x0_in, data = _region(nf, loop, certificate, chosen, x0)
    if nf.multi_input:
        notes.append("several inputs: the closed loop is the declared filter's policy pi with mu = kappa (the "
                     "corollary of Theorem 2 for the closed-loop condition)")
    if theorem.get("notes"):
        notes.extend(theorem["notes"])
    cp = runner.cp
    solver_times = [t["solver"] for t in cp.timings]
    timing = {"solves": cp.solves, "first_solver_time": cp.first_solver_time, "total_wall": time.perf_counter() - started}
    return GammaResult(gamma_min, theorem["gamma_min_theorem"], not fixed, bracket, tuple(runner.steps), region, x0_in,
                       data, theorem, _clf_claim(data), reason, loop.ratios, tol, tuple(notes),
                       timing | {"solver_times": solver_times})


def _cascade_result(nf: NormalForm, certificate: Certificate, say: Progress) -> GammaResult:
    """The designed cascade's full-state bound for every gamma > 0 (certify.gamma.cascade_bound), when
    x -> (phi, eta) cannot express the closed loop's state; CertifyError (with the reason) if it does not apply."""
    from certify.gamma.cascade_bound import cascade_region, designed_cascade, x0_in_box

    started = time.perf_counter()
    try:
        section = designed_cascade(nf, certificate)
    except CertifyError as error:
        raise CertifyError(f"the closed loop keeps states that x -> (phi, eta) cannot express, and the designed "
                           f"cascade's bound does not apply: {error}") from error
    x0_in = x0_in_box(nf, section, nf.problem.x0) if nf.problem.x0 is not None else None
    theta, rate = section["angle"], section["rate"]
    reason = ("The map x -> (phi, eta) does not express the closed loop's state (h fixes " + theta + " only up to its "
              "branch, and L_f h loses " + rate + " where dh/d" + theta + " = 0), so no composite W is built; "
              "instead a cascade argument: under mu = 0 and the designed equality, phi' = A_gamma phi keeps phi in the "
              "box 0 <= phi <= (H, gamma_1 H) for every gamma > 0 (A_gamma is Metzler), so " + theta + " stays in an "
              "arc where dh/d" + theta + " and the rows' determinant are bounded away from 0 (interval proofs), "
              + rate + " is bounded by gamma_1 H / delta, and eta' = A_des eta does not see gamma; every gamma > 0 "
              "is covered, from the region")
    say(f"{nf.problem.name}: designed cascade: H = {section['H']}, arc {section['arc']}, x0 in region: {x0_in}")
    return GammaResult(None, None, False, (None, None), (), cascade_region(section), x0_in, None, {}, {}, reason,
                       (), 0.0, timing={"total_wall": time.perf_counter() - started}, cascade=section)


def _fixed_input_gammas(loop: ClosedLoop, runner: _Steps, x0: np.ndarray | None):
    """Fixed input: the composite W is checked at FIXED_INPUT_FACTORS; the smallest certified one is the claim."""
    tried = [loop.gamma_ref * f for f in FIXED_INPUT_FACTORS]
    results = [runner.solve(g, x0) for g in tried]
    good = [r for r in results if r.outcome == CERTIFIED]
    bad = [r for r in results if r.outcome != CERTIFIED]
    best = min(good, key=lambda r: r.gamma) if good else None
    reason = ("fixed input (kappa constant): dkappa/deta = 0, so dphi' = A_gamma dphi decouples from eta and "
              "dphi -> 0 at rate gamma_min for every gamma > 0. With a global V of linear zero dynamics that is "
              "Theorem 1's cascade argument, for every gamma; with a regional V the phi transient can push eta out "
              "of the region, so only a composite certificate bounds the full state. The composite W was certified "
              f"at {len(good)} of {len(tried)} gammas from {tried[0]:.4g} to {tried[-1]:.4g}; the smallest certified "
              "one is stored and is the claim (gamma_min)")
    if bad:
        reason += ("; not at " + ", ".join(f"{r.gamma:.4g} ({r.outcome})" for r in bad) +
                   " (a regional polynomial certificate: the coupling through phi is bounded only on the box)")
    return best, (None, best.gamma if best else None), reason


def _feedback_target(loop: ClosedLoop, certificate: Certificate, runner: _Steps, x0: np.ndarray | None,
                     x0_doublings: int, notes: list[str]) -> np.ndarray | None:
    """What the region must contain: x0 (doubling gamma until it is certified), else the zero-dynamics target.

    Returns the x0 the remaining steps use (None for the zero-dynamics target); may replace
    ``runner.cp`` by the zero-dynamics-target program and adds a note saying why.
    """
    if not loop.polynomial or loop.is_recast:  # a recast region is the largest {W <= rho} in the domain
        return x0
    target_note, cp_zd = None, None
    if x0 is not None:
        g = loop.gamma_ref
        probe = []
        for _ in range(x0_doublings + 1):
            r = runner.solve(g, x0)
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
        target_note = f"no x0: the region is required to contain {{dphi = 0, V(eta - eta_e) <= {ZD_TARGET_FRACTION:g} rho_V}}"
    if target_note:
        notes.append(target_note)
    if cp_zd is None:
        return x0
    runner.cp = cp_zd
    return None


def _bracket(loop: ClosedLoop, runner: _Steps, step: Callable[[float], StepResult], *, max_doublings: int,
             tol: float, refinements: int | None, time_budget: float | None, started: float):
    """Bracket gamma_min between a failed lo and a certified hi, then bisect geometrically to ``tol``.

    Returns (the certified step at hi or None, lo, hi, the last gamma tried when bracketing).
    """
    say, name = runner.say, runner.name

    def halve_down(g, chosen, hi):
        """Halve gamma from a certified g until a step fails: (certified step, its gamma, failed gamma or None)."""
        lo = None
        for _ in range(max_doublings):
            g = g / 2
            r = step(g)
            if r.outcome != CERTIFIED:
                lo = g
                break
            chosen, hi = r, g
        return chosen, hi, lo

    chosen, lo, hi = None, None, None
    g = loop.gamma_ref
    steps = runner.steps
    if loop.polynomial and not loop.is_recast and runner.cp.target == "x0":
        g = max(s.gamma for s in steps)  # the first gamma with x0 certified (doublings above)
        below = [s.gamma for s in steps if s.outcome != CERTIFIED]
        chosen, hi = steps[-1], g
        lo = max(below) if below else None
        if lo is None:
            chosen, hi, lo = halve_down(g, chosen, hi)
    else:
        first = step(g)
        if first.outcome == CERTIFIED:
            chosen, hi, lo = halve_down(g, first, g)
        else:
            lo = g
            for _ in range(max_doublings):
                g = g * 2
                r = step(g)
                if r.outcome == CERTIFIED:
                    chosen, hi = r, g
                    break
                lo = g
    if chosen is not None and lo is not None:
        done = 0
        while hi / lo - 1 > tol:
            if refinements is not None and done >= refinements:
                say(f"{name}: {refinements} refinement step(s) done: bracket [{lo:.5g}, {hi:.5g}] kept")
                break
            done += 1
            if time_budget is not None and time.perf_counter() - started > time_budget:
                say(f"{name}: time budget of {time_budget:g} s spent: bracket [{lo:.5g}, {hi:.5g}] kept")
                break
            mid = float(np.sqrt(lo * hi))
            r = step(mid)
            if r.outcome == CERTIFIED:
                chosen, hi = r, mid
            else:
                lo = mid
    return chosen, lo, hi, g


def _feedback_reason(loop: ClosedLoop, runner: _Steps, chosen, lo, hi, g, *, max_doublings: int, tol: float) -> str:
    """The reason of a positive-feedback gamma search, in words."""
    steps = runner.steps
    if chosen is None:
        reason = (f"no composite certificate up to gamma = {g:.4g} (started at the problem's gamma "
                  f"{loop.gamma_ref:g}, doubling {max_doublings} times)")
    elif lo:
        low_step = next((s for s in reversed(steps) if abs(s.gamma - lo) < 1e-12), None)
        reason = (f"positive feedback ({_kappa_text(loop)}, following gamma): the composite "
                  f"W = z'Pz (z = (D^-1 dphi, eta - eta_e)) decreases at rate lambda on "
                  f"{'the closed loop' if loop.polynomial else 'both pieces'} at gamma = "
                  f"{hi:.5g}; at gamma = {lo:.5g} it is {low_step.outcome if low_step else 'not certified'} "
                  f"(bracket [{lo:.5g}, {hi:.5g}], relative tolerance {tol:g})")
    else:
        reason = f"certified down to gamma = {hi:.5g} (no failing gamma found while halving)"
    if loop.polynomial and loop.is_recast and chosen is not None:
        reason += ("; the recast W' <= -lambda W is certified on the domain (times the positive denominator) and the "
                   "region is the largest {W <= rho} inside it; kappa >= 0 at every state by its form")
    elif loop.polynomial and chosen is not None:
        reason += ("; W' <= -lambda W is certified on an outer ellipsoid B containing {W <= 1}, which is therefore "
                   "forward invariant, and the region contains " + ("x0" if runner.cp.target == "x0" else
                   "the zero-dynamics target (x0 is outside, see notes)"))
    unknown = [r for r in steps if r.outcome == UNKNOWN]
    if unknown:
        reason += f"; {len(unknown)} step(s) came back unknown and were counted as not certified"
    return reason


def _region(nf: NormalForm, loop: ClosedLoop, certificate: Certificate, chosen, x0: np.ndarray | None):
    """The certified region in x, whether x0 lies in it, and the composite data completed for ``check``."""
    region, x0_in = {"kind": "none", "description": "no composite certificate"}, None
    data = chosen.certificate if chosen else None
    if data is None:
        return region, x0_in, data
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
        kappa = exact_kappa(nf, loop, certificate.kappa or {}) if not loop.is_recast else "recast"
        if isinstance(kappa, str) or not data.get("P_exact"):  # floats (certify check says so on its line)
            z0 = loop.z_of_x(x0, data["gamma"])
            inside = rho is None or float(z0 @ P @ z0) <= rho * (1 + 1e-9)
            if loop.box:
                inside = inside and all(g.evaluate(z0) >= 0 for g in loop.box_at(data["s"]))
        else:
            inside = x0_in_sublevel(nf, loop, data, kappa)
        x0_in = bool(inside)
    data = data | {"eta_e": loop.eta_e.tolist(), "ratios": list(loop.ratios), "gamma_ref": loop.gamma_ref,
                   "kappa_power": loop.kappa_power, "kappa_kind": loop.kappa_kind, "mu_e": loop.mu_e,
                   "K": None if loop.K is None else loop.K.tolist(),
                   "kappa_square": _kappa_square(certificate) if loop.polynomial else None,
                   "coordinates": "z = (w, e): w = D^-1 (phi - Gamma kappa_gamma(eta)), D = diag(1, s, .., s^(r-1)), "
                                  "s = gamma / gamma_ref, e = eta - eta_e"}
    return region, x0_in, data


def _clf_claim(data: dict | None) -> dict:
    """The corollary of Theorem 2: the CLF-CBF-QP is feasible on the certified region."""
    return {"feasible_on_region": data is not None,
            "lambda": data["lambda"] if data else None,
            "statement": ("with W as the CLF and lambda as certified, u with mu(x, u) = kappa(eta(x)) satisfies "
                          "L_f W + L_g W u + lambda W <= 0 (the certificate) and the barrier constraint mu >= 0 "
                          "(kappa >= 0), so the CLF-CBF-QP (eq. clf-cbf-qp) is feasible on the region (corollary)")
            if data is not None else "no composite certificate, no feasibility claim"}


def _kappa_square(certificate: Certificate) -> dict | None:
    kappa = certificate.kappa or {}
    if kappa.get("kind") == "polynomial" and "square" in str(kappa.get("design", "")):
        return {"mu_e": float(kappa["mu_e"]), "K": [float(k) for k in kappa["K"]]}
    return None


def gamma_section(result: GammaResult) -> dict:
    """The ``Certificate.gamma`` section (JSON)."""
    return result.to_json()
