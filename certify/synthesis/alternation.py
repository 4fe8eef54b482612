"""Growing a region-of-attraction certificate by alternation (V <-> multiplier), with a monotone record.

The region-of-attraction certificate of certify.synthesis.lyapunov (``_local_search``) takes
V = w'Pw from the linearisation and bisects the largest rho with

    -grad V . F - eps |w|^2 - r (rho - V)   SOS   (r SOS, r(0) = 0)

That V is rarely the best shape. The alternation (as in ROA tools: Topcu, Packard, Seiler) repeats:

1. fix the multiplier r of the last certificate and search a new quadratic V (normalised so the last
   region is {V <= 1}) with V - eps |w|^2 SOS and -grad V . F - eps |w|^2 - r (1 - V) SOS, minimising
   trace(P): the previous V/rho is feasible, so the new sublevel set {V <= 1} is at least as large in
   that proxy;
2. fix V and bisect the largest rho again (capped so that {V <= rho} stays inside the domain), which
   gives the new multiplier r.

A step is kept only when the region's volume (proportional to rho^(n/2) / sqrt(det P)) grows by more
than ``GROWTH``; the record of volumes is monotone and reported through the progress callback. The
final (V, rho, Gram data) is an ordinary region-of-attraction certificate (same identity, same check).
"""

from __future__ import annotations

import time

import numpy as np

from certify.sos import Polynomial, SOSProgram

ITERATIONS = 8
GROWTH = 0.01
TIME_BUDGET = 20.0


def gram_value(block: dict, names) -> Polynomial:
    """m' Q m of a stored Gram block (its basis and matrix) as a Polynomial."""
    basis = np.array(block["basis"], dtype=np.int64).reshape(-1, len(names))
    Q = np.array(block["gram"], dtype=float)
    monomials = [Polynomial.from_terms(row[None, :], [1.0], names) for row in basis]
    return sum((float(Q[i, j]) * monomials[i] * monomials[j] for i in range(len(monomials))
                for j in range(len(monomials))), Polynomial.zero(names))


def quadratic_P(V: Polynomial, names) -> np.ndarray:
    """P with V = w'Pw."""
    n = len(names)
    zero = np.zeros(n)
    return np.array([[float(V.diff(a).diff(b).evaluate(zero)) / 2 for b in names] for a in names])


def volume(V: Polynomial, rho: float, names) -> float:
    """vol{w'Pw <= rho} up to the unit ball's volume: rho^(n/2) / sqrt(det P)."""
    P = quadratic_P(V, names)
    return float(rho ** (len(names) / 2) / np.sqrt(max(np.linalg.det(P), 1e-300)))


def new_shape(names, flow, r: Polynomial, epsilon: float, margin: float, time_limit: float) -> Polynomial | None:
    """Step 1: a quadratic V with the multiplier r fixed, minimising trace(P) (module docstring)."""
    n = len(names)
    w = Polynomial.variables_of(names)
    zero = Polynomial.zero(names)
    norm2 = sum((x * x for x in w), zero)
    prog = SOSProgram(names, margin=margin, name="alternation: new V")
    basis = np.eye(n, dtype=np.int64)
    V, _ = prog.sos_poly(basis, name="V")
    prog.add_sos(V - epsilon * norm2, name="V_positive")
    V_dot = sum((V.diff(m) * f for m, f in zip(names, flow)), zero)
    prog.add_sos(-V_dot - epsilon * norm2 - r + r * V, name="V_decrease")
    trace = sum((V.diff(m).diff(m) for m in names), zero)
    prog.minimize(trace.subs({m: 0.0 for m in names}))
    result = prog.solve(time_limit=time_limit)
    if not result.feasible:
        return None
    return result.value(V)


def grow_region(names, flow, inequalities, V: Polynomial, rho: float, extra, bisect, say, label: str,
                iterations: int = ITERATIONS, epsilon: float = 1e-3, margin: float = 1e-6,
                seconds: float = TIME_BUDGET):
    """Alternate (module docstring) from the certificate (V, rho, extra = (Gram data, sublevel proof)).

    ``bisect(V)`` is the region-of-attraction bisection of certify.synthesis.lyapunov for a fixed V:
    (rho, Gram data, sublevel proof) or None. Returns the best (V, rho, extra, record of volumes).
    ``epsilon`` and ``margin`` are the Lyapunov search's (its decrease rate and Gram margin); ``seconds`` the
    time budget ([synthesis] alternation_time).
    """
    record = [volume(V, rho, names)]
    best = (V, rho, extra)
    started = time.monotonic()
    for step in range(iterations):
        if time.monotonic() - started > seconds:
            say(f"{label}: alternation stopped after {step} step(s): time budget {seconds:g} s")
            break
        grams = {g["name"]: g for g in best[2][0]["grams"]}
        shape = new_shape(names, flow, gram_value(grams["r0"], names), epsilon, margin, time_limit=10.0)
        found = bisect(shape) if shape is not None else None
        if found is None:
            break
        new_rho, new_data, new_sublevel = found
        grown = volume(shape, new_rho, names)
        say(f"{label}: alternation step {step + 1}: region volume {record[-1]:.4g} -> {grown:.4g}")
        if grown <= record[-1] * (1 + GROWTH):
            break
        record.append(grown)
        best = (shape, new_rho, (new_data, new_sublevel))
    return (*best, record)
