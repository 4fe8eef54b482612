"""Monte Carlo validation of a certificate: many closed-loop runs from sampled initial states.

The certification code gives samplers ``rng, count -> (count, n) array`` built from its
certified region (inside) and, optionally, from outside it. Every inside run should stay
bounded; a divergent inside run is flagged loudly (``MonteCarloResult.divergent_inside`` and
``message``). A simulation is evidence, not a proof: the caller decides what a divergence means
(certify.validation.validate: "internal inconsistency", verdict inconclusive, never refuted).

Closed-form controllers run as one casadi graph: an augmented RK4 step that also tracks
min h, per-state min/max and max |eta| is ``mapaccum``-ed over each time window and
``map``-ped over all initial states (threads). QP controllers fall back to one
``simulate()`` per initial state.

The per-run judgement matches ``simulate()``: blow-up (non-finite or |x|_inf > bound), leaving
the [domain] box, a growing envelope (``simulate.growing_envelope`` on the min and max of x_i over
the eight windows), then drift (max |x_i| over [0.75, 1] t_final exceeds that over [0.5, 0.75] by
more than max(0.05, 5 %); ``simulate`` additionally asks the growth to be monotone; drift alone is
undecided, and ``extend_drifting`` re-runs such a run longer), safety (h >= -tol);
converged: every state within 1e-3 (1 + |x_final|) over the last 10 % of the horizon (range test).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import casadi
import numpy as np

from certify.errors import ProblemError
from certify.validation.bounded import bounded_controller
from certify.validation.filters import Controller, build_controller
from certify.validation.horizon import EXTENSIONS, extended_horizons, is_drift
from certify.model.problem import Problem
from certify.validation.simulate import (BLOWUP_BOUND, SAFETY_TOL, envelope_reason, growing_envelope, rk4_step,
                                         simulate)

Sampler = Callable[[np.random.Generator, int], np.ndarray]
WINDOWS = (0.125,) * 6 + (0.15, 0.10)
"""Fractions of the horizon run as separate mapaccum windows (drift, envelope and convergence tests)."""


@dataclass(frozen=True, eq=False)
class RunBatch:
    """Per-run outcomes of one batch (arrays of length ``count``; ``x0`` is (count, n))."""

    x0: np.ndarray
    bounded: np.ndarray
    converged: np.ndarray
    safe: np.ndarray
    blew_up: np.ndarray
    min_h: np.ndarray
    max_abs_eta: np.ndarray
    final_state: np.ndarray
    reasons: tuple[str, ...]

    @property
    def count(self) -> int:
        return len(self.x0)

    def fraction(self, flags: np.ndarray) -> float:
        return float(np.mean(flags)) if self.count else float("nan")

    def to_json(self) -> dict[str, Any]:
        return {
            "runs": self.count,
            "fraction_bounded": self.fraction(self.bounded),
            "fraction_converged": self.fraction(self.converged),
            "fraction_safe": self.fraction(self.safe),
            "blow_ups": int(np.sum(self.blew_up)),
            "min_h": float(np.nanmin(self.min_h)) if self.count else None,
        }


@dataclass(frozen=True, eq=False)
class MonteCarloResult:
    """Outcome of a Monte Carlo validation. ``diverged`` is True iff some inside run was not bounded."""

    problem: str
    controller: str
    gamma: tuple[float, ...]
    t_final: float
    dt: float
    inside: RunBatch
    outside: RunBatch | None
    divergent_inside: tuple[tuple[tuple[float, ...], str], ...]
    message: str

    @property
    def diverged(self) -> bool:
        return bool(self.divergent_inside)

    @property
    def fraction_bounded(self) -> float:
        return self.inside.fraction(self.inside.bounded)

    @property
    def fraction_converged(self) -> float:
        return self.inside.fraction(self.inside.converged)

    def to_json(self) -> dict[str, Any]:
        return {
            "problem": self.problem,
            "controller": self.controller,
            "gamma": list(self.gamma),
            "t_final": self.t_final,
            "dt": self.dt,
            "inside": self.inside.to_json(),
            "outside": self.outside.to_json() if self.outside is not None else None,
            "diverged": self.diverged,
            "divergent_inside": [{"x0": list(x0), "reason": reason} for x0, reason in self.divergent_inside],
            "message": self.message,
        }


def monte_carlo(
    problem: Problem,
    controller: str | Controller = "filter",
    *,
    inside_sampler: Sampler,
    outside_sampler: Sampler | None = None,
    runs: int = 100,
    outside_runs: int | None = None,
    gamma: float | None = None,
    kappa=None,
    t_final: float | None = None,
    dt: float | None = None,
    seed: int = 0,
    blowup_bound: float = BLOWUP_BOUND,
    safety_tol: float = SAFETY_TOL,
    progress: Callable[[int, int], None] | None = None,
    extend_drifting: bool = False,
) -> MonteCarloResult:
    """Simulate ``runs`` initial states from ``inside_sampler`` (and optionally outside) and judge each.

    ``extend_drifting``: a run judged only "still drifting" at t_final is re-run over longer horizons
    (certify.validation.horizon) and judged again; off, every run is judged over t_final alone.
    """
    if runs < 1:
        raise ProblemError(f"runs must be at least 1, got {runs}")
    control = controller if isinstance(controller, Controller) else bounded_controller(problem, build_controller(
        problem, controller, gamma=gamma, kappa=kappa))  # saturated to [inputs] bounds, if any
    horizon = float(problem.t_final if t_final is None else t_final)
    period = float(problem.dt if dt is None else dt)
    rng = np.random.default_rng(seed)
    batches = []
    total = runs + (0 if outside_sampler is None else (outside_runs or runs))
    done = 0
    for sampler, count in ((inside_sampler, runs), (outside_sampler, outside_runs or runs)):
        if sampler is None:
            batches.append(None)
            continue
        x0 = np.asarray(sampler(rng, count), dtype=float)
        if x0.shape != (count, problem.n):
            raise ProblemError(f"the sampler returned shape {x0.shape}, expected ({count}, {problem.n})")

        def tick(k: int, offset=done) -> None:
            if progress is not None:
                progress(offset + k, total)

        def run(states: np.ndarray, length: float, tick=tick) -> RunBatch:
            if control.closed_form:
                return _batch_compiled(problem, control, states, length, period, blowup_bound, safety_tol, tick)
            return _batch_python(problem, control, states, length, period, blowup_bound, safety_tol, kappa, tick)

        batch = run(x0, horizon)
        if extend_drifting:
            batch = _rerun_drifting(batch, run, horizon, period)
        done += count
        batches.append(batch)
    inside, outside = batches
    divergent = tuple((tuple(float(v) for v in inside.x0[i]), inside.reasons[i])
                      for i in np.flatnonzero(~inside.bounded))
    safety = (f"{100 * inside.fraction(inside.safe):.0f} % safe, min h = {float(np.nanmin(inside.min_h)):.3g}"
              if inside.count else "no runs")
    definite = [d for d in divergent if not is_drift(d[1])]
    if definite:
        message = (f"DIVERGED: {len(definite)} of {inside.count} runs from inside the region were not bounded "
                   f"(first x0 = {[round(v, 6) for v in definite[0][0]]}: {definite[0][1]}; {safety})")
    elif divergent:
        message = (f"UNDECIDED: {len(divergent)} of {inside.count} runs from inside the region were still moving at "
                   f"the end of the longest horizon tried (first x0 = {[round(v, 6) for v in divergent[0][0]]}: "
                   f"{divergent[0][1]}); none blew up, left the domain or grew an envelope ({safety})")
    else:
        message = (f"all {inside.count} runs from inside the region stayed bounded "
                   f"({100 * inside.fraction(inside.converged):.0f} % converged; {safety})")
    if outside is not None:
        message += (f"; outside: {100 * outside.fraction(outside.bounded):.0f} % of {outside.count} bounded, "
                    f"{100 * outside.fraction(outside.safe):.0f} % safe")
    return MonteCarloResult(problem.name, control.name, control.gamma, horizon, period, inside, outside,
                            divergent, message)


def _rerun_drifting(batch: RunBatch, run: Callable[[np.ndarray, float], RunBatch], horizon: float,
                    period: float) -> RunBatch:
    """The batch with every run judged only "still drifting" re-run over longer horizons (certify.validation.horizon)."""
    pending = [i for i, reason in enumerate(batch.reasons) if is_drift(reason)]
    if not pending:
        return batch
    names = ("bounded", "converged", "safe", "blew_up", "min_h", "max_abs_eta", "final_state")
    fields = {name: np.array(getattr(batch, name), copy=True) for name in names}
    reasons = list(batch.reasons)
    longest = horizon
    for length in extended_horizons(horizon, period):
        again = run(batch.x0[pending], length)
        for k, i in enumerate(pending):
            for name in names:
                fields[name][i] = getattr(again, name)[k]
            reasons[i] = again.reasons[k]
        longest = length
        pending = [i for i in pending if is_drift(reasons[i])]
        if not pending:
            break
    for i in pending:
        reasons[i] += f" over t = {longest:.4g} ({EXTENSIONS[-1]} x t_final at most)"
    return RunBatch(batch.x0, reasons=tuple(reasons), **fields)


def _batch_compiled(problem: Problem, control: Controller, x0: np.ndarray, horizon: float, dt: float,
                    bound: float, safety_tol: float, tick) -> RunBatch:
    system = control.system
    n = problem.n
    x = system.x_sx
    p = len(system.nf.eta)
    # augmented state: x, min h, per-window min x, per-window max x, max |eta|, max |x|_inf
    z = casadi.SX.sym("z", n + 1 + 2 * n + p + 1)
    xk = z[:n]
    u = control.law(xk)
    x_next = rk4_step(system, dt)(xk, u)
    h_next = system.h(x_next)
    eta_next = system.eta(x_next) if p else casadi.SX(0, 1)
    parts = [x_next, casadi.fmin(z[n], h_next), casadi.fmin(z[n + 1:2 * n + 1], x_next),
             casadi.fmax(z[2 * n + 1:3 * n + 1], x_next)]
    if p:
        parts.append(casadi.fmax(z[3 * n + 1:3 * n + 1 + p], casadi.fabs(eta_next)))
    parts.append(casadi.fmax(z[-1], casadi.mmax(casadi.fabs(x_next))))
    step = casadi.Function("mc_step", [z], [casadi.vertcat(*parts)])
    total = int(round(horizon / dt))
    sizes = [int(round(f * total)) for f in WINDOWS[:-1]]
    sizes.append(total - sum(sizes))
    count = len(x0)
    h0 = np.asarray(system.h.map(count)(x0.T)).ravel()
    eta0 = np.abs(np.asarray(system.eta.map(count)(x0.T)).T.reshape(count, p)) if p else np.zeros((count, 0))
    Z = np.hstack([x0, h0[:, None], x0, x0, eta0, np.max(np.abs(x0), axis=1)[:, None]])
    windows = []
    threads = 2
    for size in sizes:
        if size <= 0:
            windows.append((Z[:, n + 1:2 * n + 1].copy(), Z[:, 2 * n + 1:3 * n + 1].copy()))
            continue
        mapped = step.fold(size).map(count, "thread", threads)
        Z = np.asarray(mapped(Z.T)).T
        windows.append((Z[:, n + 1:2 * n + 1].copy(), Z[:, 2 * n + 1:3 * n + 1].copy()))
        # reset the per-window extremes to the current state
        Z[:, n + 1:2 * n + 1] = Z[:, :n]
        Z[:, 2 * n + 1:3 * n + 1] = Z[:, :n]
        tick(0)
    tick(count)
    final = Z[:, :n]
    min_h = Z[:, n]
    max_eta = Z[:, 3 * n + 1:3 * n + 1 + p]
    peak = Z[:, -1]
    blew = ~np.all(np.isfinite(final), axis=1) | ~np.isfinite(peak) | (peak > bound)
    lows = np.min(np.stack([w[0] for w in windows]), axis=0)
    highs = np.max(np.stack([w[1] for w in windows]), axis=0)
    # per-window min and max of x_i, and max |x_i|: (windows, count, n)
    window_lows, window_highs = np.stack([w[0] for w in windows]), np.stack([w[1] for w in windows])
    maxima = np.maximum(np.abs(window_lows), np.abs(window_highs))
    ends = np.cumsum(WINDOWS) * horizon
    centres = ends - np.asarray(WINDOWS) * horizon / 2
    third = np.max(maxima[4:6], axis=0)
    fourth = np.max(maxima[6:8], axis=0)
    last_range = windows[-1][1] - windows[-1][0]
    bounded = np.ones(count, dtype=bool)
    converged = np.zeros(count, dtype=bool)
    reasons = []
    for i in range(count):
        reason = _judge(problem, blew[i], lows[i], highs[i], third[i], fourth[i])
        if reason is None or is_drift(reason):  # a growing envelope is definite, drift is not: it comes first
            scale = 1.0 + float(np.max(np.abs(x0[i])))
            for j, state in enumerate(problem.states):
                growth = growing_envelope(centres, window_lows[:, i, j], window_highs[:, i, j], scale)
                if growth is not None:
                    reason = envelope_reason(str(state), growth, horizon, oscillating=False)
                    break
        bounded[i] = reason is None
        reasons.append(reason or "bounded")
        if bounded[i]:
            converged[i] = bool(np.max(last_range[i]) < 1e-3 * (1 + np.max(np.abs(final[i]))))
    safe = min_h >= -safety_tol
    return RunBatch(x0, bounded, converged, safe, blew, min_h, max_eta, final, tuple(reasons))


def _judge(problem: Problem, blew: bool, low: np.ndarray, high: np.ndarray, third: np.ndarray,
           fourth: np.ndarray) -> str | None:
    if blew:
        return "blow-up"
    for state, (lo, hi) in problem.bounds.items():
        i = problem.states.index(state)
        if low[i] < float(lo) - 1e-9 or high[i] > float(hi) + 1e-9:
            return f"{state} left the domain [{float(lo):.4g}, {float(hi):.4g}]"
    for i, state in enumerate(problem.states):
        if fourth[i] > third[i] + max(0.05, 0.05 * third[i]):
            return f"{state} still drifting at the end (|{state}| {third[i]:.3g} -> {fourth[i]:.3g})"
    return None


def _batch_python(problem, control, x0, horizon, dt, bound, safety_tol, kappa, tick) -> RunBatch:
    results = []
    for i, start in enumerate(x0):
        results.append(simulate(problem, control, x0=start, t_final=horizon, dt=dt, blowup_bound=bound,
                                safety_tol=safety_tol, kappa=kappa))
        tick(i + 1)
    return RunBatch(
        x0=x0, bounded=np.array([r.bounded for r in results]), converged=np.array([r.converged for r in results]),
        safe=np.array([r.safe for r in results]), blew_up=np.array([r.blew_up for r in results]),
        min_h=np.array([r.min_h for r in results]), max_abs_eta=np.array([r.max_abs_eta for r in results]),
        final_state=np.array([r.final_state for r in results]),
        reasons=tuple(r.bounded_reason if not r.bounded else "bounded" for r in results))


def box_sampler(low, high) -> Sampler:
    """Uniform initial states in the box [low, high] (a simple sampler for tests and the CLI)."""
    low, high = np.asarray(low, dtype=float), np.asarray(high, dtype=float)

    def sample(rng: np.random.Generator, count: int) -> np.ndarray:
        return rng.uniform(low, high, size=(count, len(low)))

    return sample
