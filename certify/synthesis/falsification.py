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
    from certify.synthesis.lmi import quadratic_matrix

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
