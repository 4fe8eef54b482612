"""Independent re-verification of claimed inequalities: dense sampling and a falsification search.

A solver's answer is never trusted on its own: every claimed inequality is evaluated at many
points of its region, and ipopt (through casadi, multi-start) looks for a point that violates
it. Only claims that survive both are called certified.
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi
import numpy as np

from certify.sos import Polynomial

SAMPLES = 20000
STARTS = 12
TOLERANCE = 1e-9


def to_casadi(poly: Polynomial, x) -> casadi.SX:
    """A numeric Polynomial as a casadi expression of the SX vector x."""
    total = casadi.SX(0)
    for exponent, c in zip(poly.exponents, poly.coefficients):
        term = casadi.SX(float(c))
        for i, k in enumerate(exponent):
            if k:
                term = term * x[i] ** int(k)
        total = total + term
    return total


def sample_region(names: Sequence[str], box: Sequence[Polynomial], V: Polynomial | None, rho: float,
                  radius: float, count: int = SAMPLES, seed: int = 0) -> np.ndarray:
    """Points of {g_i >= 0, V <= rho} by rejection from the cube [-radius, radius]^N."""
    rng = np.random.default_rng(seed)
    kept = []
    for _ in range(40):
        points = rng.uniform(-radius, radius, size=(count, len(names)))
        mask = np.ones(count, dtype=bool)
        for g in box:
            mask &= g.evaluate(points) >= 0
        if V is not None and np.isfinite(rho):
            mask &= V.evaluate(points) <= rho
        kept.append(points[mask])
        if sum(len(k) for k in kept) >= count:
            break
    return np.vstack(kept)[:count] if kept else np.zeros((0, len(names)))


def _radius(V: Polynomial, rho: float, box: Sequence[Polynomial], epsilon: float) -> float:
    """Half-width of a cube containing {V <= rho}: from V's quadratic part when it is definite."""
    if not np.isfinite(rho):
        return 10.0
    from certify.lmi import quadratic_matrix

    n = V.nvars
    P = quadratic_matrix(V, V.variables)
    lam = float(np.linalg.eigvalsh(P).min()) if n else 0.0
    if V.degree == 2 and lam > 0:
        return float(np.sqrt(rho / lam)) * 1.01
    return float(np.sqrt(rho / epsilon))


def falsify(objective: Polynomial, names: Sequence[str], box: Sequence[Polynomial], V: Polynomial | None,
            rho: float, radius: float, exclude_ball: float, seed: int = 0) -> tuple[float, np.ndarray | None]:
    """min objective over {g >= 0, V <= rho, |e| >= exclude_ball} by multi-start ipopt."""
    x = casadi.SX.sym("x", len(names))
    constraints, lower = [], []
    for g in box:
        constraints.append(to_casadi(g, x))
        lower.append(0.0)
    if V is not None and np.isfinite(rho):
        constraints.append(rho - to_casadi(V, x))
        lower.append(0.0)
    constraints.append(casadi.sumsqr(x) - exclude_ball**2)
    lower.append(0.0)
    nlp = {"x": x, "f": to_casadi(objective, x), "g": casadi.vertcat(*constraints)}
    solver = casadi.nlpsol("falsify", "ipopt", nlp, {"ipopt.print_level": 0, "print_time": False,
                                                      "ipopt.max_iter": 200, "ipopt.sb": "yes"})
    rng = np.random.default_rng(seed)
    best, where = np.inf, None
    starts = sample_region(names, box, V, rho, radius, count=STARTS, seed=seed + 1)
    for start in starts if len(starts) else rng.uniform(-radius, radius, size=(STARTS, len(names))):
        out = solver(x0=start, lbg=lower, ubg=[np.inf] * len(lower), lbx=-radius, ubx=radius)
        point = np.array(out["x"]).ravel()
        feasible = all(g.evaluate(point) >= -1e-7 for g in box) and np.sum(point**2) >= exclude_ball**2 * 0.99
        if V is not None and np.isfinite(rho):
            feasible = feasible and V.evaluate(point) <= rho * (1 + 1e-7)
        value = float(objective.evaluate(point))
        if feasible and value < best:
            best, where = value, point
    return best, where


def check_lyapunov(V: Polynomial, flow: Sequence[Polynomial], box: Sequence[Polynomial], names: Sequence[str],
                   rho: float, epsilon: float) -> dict:
    """Re-verify V - eps|e|^2 >= 0 and -V' - eps|e|^2 >= 0 on the region, by sampling and ipopt."""
    zero = Polynomial.zero(tuple(names))
    e = Polynomial.variables_of(tuple(names))
    norm2 = sum((x * x for x in e), zero)
    V_dot = sum((V.diff(n) * f for n, f in zip(names, flow)), zero)
    claims = {"V - eps|e|^2": V - epsilon * norm2, "-V' - eps|e|^2": -V_dot - epsilon * norm2}
    radius = _radius(V, rho, box, epsilon)
    points = sample_region(names, box, V, rho, radius)
    report = {"samples": int(len(points)), "passed": True, "failure": None}
    worst_sample, worst_falsified = -np.inf, np.inf
    for label, claim in claims.items():
        if len(points):
            values = claim.evaluate(points)
            worst_sample = max(worst_sample, float(-values.min()))
            if values.min() < -TOLERANCE:
                report.update(passed=False, failure=f"{label} < 0 at a sampled point ({values.min():.3g})")
        value, where = falsify(claim, names, box, V, rho, radius, exclude_ball=1e-3 * radius)
        worst_falsified = min(worst_falsified, value)
        if value < -1e-7:
            report.update(passed=False, failure=f"ipopt found {label} = {value:.3g} < 0 at {np.round(where, 6).tolist()}")
    report.update(max_sampled_margin=worst_sample, falsification_min=worst_falsified,
                  method=f"{len(points)} samples of the region and {STARTS} ipopt starts per claim")
    return report


def alpha_constants(V: Polynomial, flow: Sequence[Polynomial], names: Sequence[str], box: Sequence[Polynomial],
                    rho: float, epsilon: float) -> dict:
    """alpha1..4 of eq. min-phase-lyap on the region: certified bounds (eps) and sampled values."""
    zero = Polynomial.zero(tuple(names))
    points = sample_region(names, box, V, rho, _radius(V, rho, box, epsilon), seed=3)
    norms = np.sum(points**2, axis=1)
    keep = norms > 1e-8
    points, norms = points[keep], norms[keep]
    if not len(points):
        return {"alpha1": epsilon, "alpha4": epsilon, "method": "certified bounds only"}
    V_values = V.evaluate(points)
    grad = np.stack([V.diff(n).evaluate(points) for n in names], axis=1)
    V_dot = sum((V.diff(n) * f for n, f in zip(names, flow)), zero).evaluate(points)
    return {"alpha1": epsilon, "alpha4": epsilon,
            "alpha1_sampled": float(np.min(V_values / norms)), "alpha2": float(np.max(V_values / norms)),
            "alpha3": float(np.max(np.linalg.norm(grad, axis=1) / np.sqrt(norms))),
            "alpha4_sampled": float(np.min(-V_dot / norms)),
            "method": "alpha1, alpha4 certified (SOS with margin eps); alpha2, alpha3 sampled on the region "
                      f"({len(points)} points)"}
