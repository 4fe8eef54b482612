"""Closed-loop validation of a certificate: the actual filters, simulated (paper Sections V-VI).

Two things are run for every problem: the declared safety filter from the problem's x0 (what
the user would deploy), and — for a certificate with a feedback kappa — a Monte Carlo batch of
the "min phase" controller mu = kappa(eta(x)) from initial states whose eta lies in the
certified set {V <= rho} (checked with the stored V for every kind of V: quadratic or
polynomial, recast coordinates included) on the zero-dynamics manifold phi = Gamma kappa(eta),
and a few just outside it.

Validation is evidence, never a proof: a run that diverges from inside a region the
fixed-input certificate claims (the zero dynamics converge under the constant mu_e) makes the verdict
``inconclusive`` with "internal inconsistency" and the state; it never makes ``refuted``
(that needs a refutation proof). The step is the problem's dt, made finer when the gamma
simulated needs it (``step_rule``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import sympy

from certify.analysis.normal_form import NormalForm, cascade
from certify.model.certificate import Certificate
from certify.model.expressions import parse_expression
from certify.model.problem import GAMMA
from certify.sos.polynomial import Polynomial
from certify.synthesis.kappa import kappa_expression
from certify.validation.filters import gamma_profile, remember_normal_form
from certify.validation.horizon import extended_horizons, extended_note, is_drift
from certify.validation.montecarlo import monte_carlo
from certify.validation.simulate import simulate

INSIDE_RUNS = 24
OUTSIDE_RUNS = 6
STEP_RATE = 0.05
"""The step rule: dt * gamma_max <= STEP_RATE (a sampled control stays far from its stability limit)."""
MAX_STEPS = 200_000
"""At most this many control periods per run: a finer step shortens the horizon instead (stated)."""
OUTSIDE_FACTOR = 3.0
"""Outside samples: rho < V <= OUTSIDE_FACTOR rho ("just outside" the certified sublevel set)."""
BATCH = 4096
"""Candidates drawn per rejection round."""

Membership = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
"""eta points (count, N) -> (in the certified region, V value or nan)."""


# ----------------------------------------------------------------------------------------
# the step


def step_rule(base_dt: float, t_final: float, rates: list[float], *, why_rates: str) -> tuple[float, float, str]:
    """(dt, horizon, explanation): the given dt, finer if dt * max(rates) > STEP_RATE, at most MAX_STEPS steps.

    The given dt (the problem's [simulation] dt) is never made coarser. When the fastest rate
    needs a finer step, dt = STEP_RATE / rate_max; if that needs more than MAX_STEPS periods, the
    horizon is shortened (not the step: a coarse step gives sampled-control artefacts).
    """
    rate = max([r for r in rates if np.isfinite(r) and r > 0], default=0.0)
    dt, why = float(base_dt), f"the problem's [simulation] dt = {base_dt:g}"
    if rate * dt > STEP_RATE:
        dt = STEP_RATE / rate
        why = (f"{STEP_RATE:g} / gamma_max = {dt:.3g} (gamma_max = {rate:.4g}, {why_rates}; the problem's dt = "
               f"{base_dt:g} gives dt * gamma_max = {base_dt * rate:.3g}, too coarse for the sampled control)")
    else:
        why += f" (dt * gamma_max = {dt * rate:.3g} <= {STEP_RATE:g}, gamma_max = {rate:.4g}, {why_rates})"
    horizon = float(t_final)
    if horizon / dt > MAX_STEPS:
        horizon = MAX_STEPS * dt
        why += f"; horizon shortened from {t_final:g} to {horizon:.4g} to keep at most {MAX_STEPS} steps"
    return dt, horizon, why


# ----------------------------------------------------------------------------------------
# the certified region in eta


def region_membership(certificate: Certificate, nf: NormalForm) -> tuple[Membership, np.ndarray] | None:
    """The certified region as a test on eta points, and its centre; None if V's kind is unknown.

    Quadratic V: V(eta) = (eta - c)' P (eta - c) (c the stored centre, else eta_e). Polynomial V:
    V(w) with w = z(eta) - z_e, z the stored z_of_eta (rebuilt with the safe parser), together
    with the region's polynomial constraints g(w) >= 0 (the domain and recast bounds). A region
    without rho (global) only keeps the constraints.
    """
    region, V = certificate.region or {}, certificate.V or {}
    eta_e = np.array(certificate.eta_e or [0.0] * len(nf.eta_symbols), dtype=float)
    rho = region.get("rho") if region.get("kind") == "sublevel" else None
    rho = float(rho) if rho is not None else None
    kind = V.get("kind")
    if kind == "quadratic":
        P = np.array(V["P"], dtype=float)
        centre = np.array(V.get("center") or region.get("center") or eta_e, dtype=float)

        def quadratic(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            d = points - centre
            values = np.einsum("ki,ij,kj->k", d, P, d)
            return (values <= rho) if rho is not None else np.ones(len(points), dtype=bool), values

        return quadratic, centre
    if kind == "polynomial":
        poly = Polynomial.from_dict(V["polynomial"])
        names = {str(s): s for s in nf.eta_symbols}
        z_of = [parse_expression(text, names, key="V.z_of_eta") for text in V["z_of_eta"].values()]
        z_fun = sympy.lambdify(list(nf.eta_symbols), z_of, modules="numpy")
        z_e = np.array(V["z_e"], dtype=float)
        constraints = [Polynomial.from_dict(g) for g in region.get("constraints", [])]

        def polynomial(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            with np.errstate(all="ignore"):
                w = np.column_stack([np.broadcast_to(np.asarray(v, dtype=float), (len(points),))
                                     for v in z_fun(*points.T)]) - z_e
                values = np.asarray(poly.evaluate(w), dtype=float).reshape(-1)
                inside = np.all(np.isfinite(w), axis=1) & np.isfinite(values)
                for g in constraints:
                    inside &= np.asarray(g.evaluate(w), dtype=float).reshape(-1) >= 0
            if rho is not None:
                inside &= values <= rho
            return inside, values

        return polynomial, eta_e
    if kind is None and region.get("kind") == "global":
        return (lambda points: (np.ones(len(points), dtype=bool), np.full(len(points), np.nan))), eta_e
    return None


def _domain_box(nf: NormalForm, centre: np.ndarray, radius: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """[centre - radius, centre + radius] cut by the [domain] bounds of eta coordinates that are states."""
    lows, highs = centre - radius, centre + radius
    for i, expr in enumerate(nf.eta):
        if expr in nf.problem.bounds:
            lo, hi = (float(v) for v in nf.problem.bounds[expr])
            lows[i], highs[i] = max(lows[i], lo), min(highs[i], hi)
    return lows, highs


def _extent(member: Membership, centre: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Per-coordinate half-widths of a box holding the region: along rays from the centre to the first exit."""
    N = len(centre)
    directions = np.vstack([np.eye(N), -np.eye(N), rng.normal(size=(64, N))])
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    lengths = np.geomspace(1e-4, 1e4, 97)
    points = centre + (directions[:, None, :] * lengths[None, :, None]).reshape(-1, N)
    inside = member(points)[0].reshape(len(directions), len(lengths))
    # the first length that is outside, along each ray (all inside: the largest length)
    first_out = np.where(~inside.all(axis=1), np.argmax(~inside, axis=1), len(lengths) - 1)
    reach = lengths[first_out]
    return 1.2 * np.max(np.abs(directions) * reach[:, None], axis=0) + 1e-9


# ----------------------------------------------------------------------------------------
# the sampler


def _manifold_map(certificate: Certificate, nf: NormalForm, gamma: float | None):
    """eta -> x on the zero-dynamics manifold phi = Gamma kappa(eta) at the gamma simulated."""
    profile = gamma_profile(nf, gamma)
    c = cascade(profile)
    Gamma = np.array([float(g) for g in c.Gamma])
    T_inv = np.array(c.T.inv(), dtype=float)
    kappa = kappa_expression(certificate, nf)
    kappa = kappa.subs(GAMMA, sympy.Float(float(min(profile))))
    kappa_fun = sympy.lambdify(list(nf.eta_symbols), kappa, modules="numpy")
    solved = nf.inversion.solved
    x_fun = sympy.lambdify(list(nf.xi_symbols) + list(nf.eta_symbols), [solved[s] for s in nf.states], modules="numpy")
    eta_fun = sympy.lambdify(list(nf.states), list(nf.eta), modules="numpy")

    def to_x(eta: np.ndarray) -> np.ndarray:
        phi = Gamma * float(kappa_fun(*eta))
        return np.array(x_fun(*(T_inv @ phi), *eta), dtype=float)

    def eta_of(x: np.ndarray) -> np.ndarray:
        return np.array(eta_fun(*x), dtype=float).reshape(-1)

    return to_x, eta_of


def region_sampler(certificate: Certificate, nf: NormalForm, gamma: float | None = None):
    """(sample, member): ``sample(rng, count, inside)`` gives (x (k, n), eta (k, N), V (k,)), k <= count.

    Inside: eta uniform in a box holding the region, kept when the stored V (and the region's
    constraints) say it is in the region. Outside: rho < V <= OUTSIDE_FACTOR rho (none for a
    global region). Each kept eta is mapped to x on the manifold phi = Gamma kappa(eta), and x is
    kept only if it lies in the [domain] box and eta(x) passes the same test again.
    None when the region cannot be sampled (a kind of V this code does not know).
    """
    found = region_membership(certificate, nf)
    if found is None:
        return None
    member, centre = found
    region = certificate.region or {}
    rho = region.get("rho") if region.get("kind") == "sublevel" else None
    to_x, eta_of = _manifold_map(certificate, nf, gamma)
    N = len(centre)
    bounded_region = rho is not None

    def sample(rng: np.random.Generator, count: int, inside: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if not inside and not bounded_region:
            return np.zeros((0, nf.problem.n)), np.zeros((0, N)), np.zeros(0)
        if bounded_region:
            half = _extent(member, centre, rng) * (1.0 if inside else 2.0 * np.sqrt(OUTSIDE_FACTOR))
        else:
            half = np.full(N, 5.0 * max(1.0, float(np.abs(centre).max(initial=0.0))))
        lows, highs = _domain_box(nf, centre, half)
        xs, etas, values = [], [], []
        for _ in range(50):
            if len(xs) >= count or np.any(highs < lows):
                break
            candidates = rng.uniform(lows, highs, size=(BATCH, N))
            for eta in _keep(member, candidates, inside, rho):
                x = to_x(eta)
                if not _in_box(nf, x):
                    continue
                back = eta_of(x)
                ok, value = member(back[None, :])
                if bool(ok[0]) == inside and (inside or value[0] <= OUTSIDE_FACTOR * rho):
                    xs.append(x)
                    etas.append(back)
                    values.append(float(value[0]))
                if len(xs) >= count:
                    break
        return (np.array(xs).reshape(-1, nf.problem.n), np.array(etas).reshape(-1, N), np.array(values))

    return sample, member


def _keep(member: Membership, candidates: np.ndarray, inside: bool, rho) -> np.ndarray:
    ok, values = member(candidates)
    if inside:
        return candidates[ok]
    return candidates[~ok & (values > rho) & (values <= OUTSIDE_FACTOR * rho)]


def _in_box(nf: NormalForm, x: np.ndarray) -> bool:
    if not np.all(np.isfinite(x)):
        return False
    for s, (lo, hi) in nf.problem.bounds.items():
        value = x[list(nf.states).index(s)]
        if not float(lo) <= value <= float(hi):
            return False
    return True


# ----------------------------------------------------------------------------------------
# validation


def _certified_gamma(certificate: Certificate) -> float | None:
    """gamma_min of the composite certificate when gamma matters (positive feedback), else None."""
    section = certificate.gamma or {}
    if section.get("gamma_matters") and section.get("gamma_min"):
        return float(section["gamma_min"])
    return None


def _filter_run(nf: NormalForm, t_final: float | None, dt: float | None, runs: dict | None = None,
                designed: bool = False) -> dict[str, Any]:
    """The filter from x0: the declared one, or the designed one when the certificate is about it."""
    problem = nf.problem
    use_clf = problem.filter.clf is not None and not designed
    controller = "designed" if designed else "clf-cbf-qp" if use_clf else "filter"
    rates = [float(g) for g in nf.cascade.gamma] + ([float(problem.filter.clf_rate)] if use_clf else [])
    step, horizon, why = step_rule(float(problem.dt if dt is None else dt),
                                   float(problem.t_final if t_final is None else t_final), rates,
                                   why_rates="the [cbf] gammas" + (" and the CLF rate" if use_clf else ""))
    run = simulate(problem, controller, t_final=horizon, dt=step)
    extended = {}
    for longer in extended_horizons(horizon, step) if not run.bounded and is_drift(run.bounded_reason) else ():
        run = simulate(problem, controller, t_final=longer, dt=step)
        extended = {"horizon_rule": extended_note(horizon, longer)}
        if run.bounded or not is_drift(run.bounded_reason):
            break
    if runs is not None:
        runs["filter_from_x0"] = run
    return run.to_json() | {"dt_rule": why} | extended


def validate(certificate: Certificate, nf: NormalForm, *, progress=None, t_final: float | None = None,
             dt: float | None = None, runs: dict | None = None) -> tuple[Certificate, dict[str, Any]]:
    """Run the declared filter from x0 and, when there is a kappa, Monte Carlo of mu = kappa(eta).

    ``runs``: if given, the filter's SimulationResult is stored under "filter_from_x0" (for figures).

    Returns the certificate (turned to ``inconclusive`` with "internal inconsistency" if a run
    diverged from inside the region of a fixed-input zero-dynamics claim) and the validation summary. ``dt``
    replaces the problem's dt; either is made finer when the gamma simulated needs it.
    """
    problem = nf.problem
    remember_normal_form(nf)  # the simulations below (and the report's) use this normal form, not a new derivation
    summary: dict[str, Any] = {}
    if problem.x0 is not None:
        designed = certificate.verdict == "certified" and "design" in (certificate.zero_dynamics or {})
        summary["filter_from_x0"] = _filter_run(nf, t_final, dt, runs, designed)
        summary["dt"] = summary["filter_from_x0"]["dt"]
    kappa = kappa_expression(certificate, nf)
    if certificate.verdict != "certified" or kappa is None or nf.inversion.leftover:
        return certificate, summary
    gamma = _certified_gamma(certificate)
    built = region_sampler(certificate, nf, gamma)
    if built is None:
        summary["monte_carlo"] = {"skipped": f"the certified region (V of kind {(certificate.V or {}).get('kind')}) "
                                             "cannot be sampled"}
        return certificate, summary
    sample, _ = built
    rng = np.random.default_rng(0)
    inside, inside_eta, inside_V = sample(rng, INSIDE_RUNS, True)
    outside, _, outside_V = sample(rng, OUTSIDE_RUNS, False)
    if progress:
        progress(f"{problem.name}: Monte Carlo of mu = kappa(eta): {len(inside)} runs inside the certified region, "
                 f"{len(outside)} just outside")
    if not len(inside):
        summary["monte_carlo"] = {"skipped": "no initial state of the certified region lies in the domain"}
        return certificate, summary
    profile = [float(g) for g in gamma_profile(nf, gamma)]
    step, horizon, why = step_rule(float(problem.dt if dt is None else dt),
                                   float(problem.t_final if t_final is None else t_final), profile,
                                   why_rates="the gammas simulated")
    if gamma is not None:
        summary["gamma"] = {"value": gamma, "why": "the certified gamma_min (certify.gamma.search)"}
    law = "designed-minphase" if "design" in (certificate.zero_dynamics or {}) else "minphase"
    batch = monte_carlo(problem, law, kappa=kappa, gamma=gamma, inside_sampler=lambda _rng, count: inside[:count],
                        outside_sampler=(lambda _rng, count: outside[:count]) if len(outside) else None,
                        runs=len(inside), outside_runs=len(outside) or None, t_final=horizon, dt=step, seed=0,
                        extend_drifting=True)
    rho = (certificate.region or {}).get("rho")
    h_fun = sympy.lambdify(list(nf.states), problem.h, modules="numpy")
    on_boundary = int(sum(abs(float(h_fun(*x))) <= 1e-9 for x in inside))
    summary["monte_carlo"] = batch.to_json() | {"inside_starting_on_h_0": on_boundary,
        "dt_rule": why, "initial_states": "eta in the certified region (checked with the stored V), phi = Gamma kappa(eta)",
        "inside_V_max": float(np.nanmax(inside_V)) if np.isfinite(inside_V).any() else None, "rho": rho,
        "outside_V_range": [float(outside_V.min()), float(outside_V.max())] if len(outside_V) else None}
    if not batch.diverged:
        return certificate, summary
    claims_every_gamma = certificate.condition == "fixed-input" or certificate.method == "lmi-fixed-input"
    failed = np.flatnonzero(~batch.inside.bounded)
    definite = [int(i) for i in failed if not is_drift(batch.inside.reasons[i])]
    if not definite:  # only drift, over the longest horizon tried: undecided, never an inconsistency
        summary["note"] = (f"{len(failed)} inside run(s) still moving at the end of the longest horizon tried, e.g. "
                           f"{batch.inside.reasons[int(failed[0])]}: undecided by simulation (no blow-up, domain exit "
                           "or growing envelope)")
        return certificate, summary
    index = definite[0]
    where = (f"from state {[round(float(v), 6) for v in inside[index]]} inside the certified region (eta = "
             f"{[round(float(v), 6) for v in inside_eta[index]]}"
             + (f", V = {inside_V[index]:.4g} <= rho = {rho:.4g}" if rho is not None else "") + ")")
    if claims_every_gamma:
        return _inconsistent(certificate, summary, batch, where, index, inside, inside_eta, inside_V, step)
    summary["note"] = (f"{len(batch.divergent_inside)} inside run(s) diverged at "
                       + (f"the certified gamma_min = {gamma:.4g}" if gamma is not None else "the problem's gamma")
                       + f", e.g. {where}: {batch.inside.reasons[index]}. The positive-feedback certificate is about "
                       "the zero dynamics; the full system needs gamma large enough (Theorem 2) and its region in x "
                       "is the composite one (see gamma_min)")
    return certificate, summary


def _inconsistent(certificate, summary, batch, where, index, inside, inside_eta, inside_V, step):
    reason = batch.inside.reasons[index]
    message = (f"internal inconsistency: the certificate claims that the zero dynamics converge under the constant "
               f"mu_e from its region, but mu = kappa(eta) ({len(batch.divergent_inside)} of {batch.inside.count} runs "
               f"started on the zero-dynamics manifold, where that law leaves exactly the zero dynamics) diverged "
               f"({reason}) {where}, simulated with dt = {step:.3g}; this is a bug in certify or a false certificate, "
               "please report it")
    summary["alarm"] = message
    summary["inconsistency"] = {"x0": [float(v) for v in inside[index]], "eta": [float(v) for v in inside_eta[index]],
                                "V": float(inside_V[index]) if np.isfinite(inside_V[index]) else None,
                                "rho": (certificate.region or {}).get("rho"), "outcome": reason, "dt": step}
    certificate = certificate.with_(verdict="inconclusive", method=certificate.method + "+simulation",
                                    reason=message + " (the certificate claimed, before validation: "
                                    + certificate.reason + ")")
    return certificate, summary
