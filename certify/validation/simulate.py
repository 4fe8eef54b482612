"""Closed-loop simulation of a CBF-filtered system (paper Sections V and VI).

The plant xdot = f(x) + g(x) u runs under a sampled-data controller: u is computed from the
state at t_k = k dt and held over [t_k, t_k + dt). Two integrators implement exactly this:

- ``method="casadi"`` (default): one RK4 step per control period in a casadi graph. For
  closed-form controllers the law is in the same graph and the horizon is one
  ``Function.mapaccum`` per chunk of steps (chunks let a blow-up stop the run early and drive
  the progress callback). QP controllers too: the QP data, the filter QP's exact active-set
  solution and RK4 are one graph (certify.validation.qp_loop); where no active set passes its KKT
  check the period is stepped from Python with Clarabel (and the controller's fallbacks).
- ``method="scipy"``: the reference path. ``solve_ivp`` (DOP853, rtol 1e-10, atol 1e-12) on
  every period with the controller evaluated from Python (numpy lambdified law or the QP) at the
  period start; independent of the casadi lowering, so the two paths check each other.

Events (``SimulationResult.events``): singular control (|L_g L_f^(r-1) h| < singular_tol),
blow-up (non-finite state or |x|_inf > blowup_bound: the run stops), safety violation
(h < -safety_tol), QP infeasibility (the hard CLF was dropped for that period), QP failure.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi
import numpy as np
import sympy

from certify.errors import ProblemError
from certify.validation.bounded import bounded_controller
from certify.validation.qp_loop import compiled_qp_step, run_compiled_qp
from certify.validation.filters import (SINGULAR_CLAMP, SINGULAR_TOL, SLACK_WEIGHT, CompiledSystem, Controller,
                             as_kappa_expression, build_controller, compile_system, validate_x0)
from certify.model.problem import GAMMA, Problem

BLOWUP_BOUND = 1e6
"""|x|_inf past which a run counts as blown up and stops."""
SAFETY_TOL = 1e-6
CHUNK = 2000
"""Steps per compiled mapaccum call (progress and early stop granularity)."""

Progress = Callable[[float, float], None]
"""progress(t_done, t_final), called between chunks of steps."""


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """One closed-loop run: trajectories, events and the summary of problem-format.md.

    Arrays: ``t`` (N+1,), ``x`` (N+1, n), ``h`` (N+1,), ``eta`` (N+1, n-r); per control period
    ``u`` (N, m), ``mu`` (N,) = mu(x_k, u_k), ``lglf`` (N,) = |L_g L_f^(r-1) h (x_k)|. N is the
    number of periods actually run (fewer than requested after a blow-up).
    """

    problem: str
    controller: str
    description: str
    method: str
    gamma: tuple[float, ...]
    dt: float
    t_requested: float
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    eta_names: tuple[str, ...]
    eta_expressions: tuple[str, ...]
    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    h: np.ndarray
    eta: np.ndarray
    mu: np.ndarray
    lglf: np.ndarray
    events: tuple[str, ...]
    blew_up: bool
    safe: bool
    bounded: bool
    converged: bool
    bounded_reason: str
    equilibrium: tuple[float, ...] | None = None
    distance_to_equilibrium: float | None = None
    equilibrium_kind: str | None = None
    min_lglf: float = math.inf
    singular_samples: int = 0
    qp_infeasible: int = 0
    wall_time: float = 0.0
    x0: tuple[float, ...] = field(default=())

    @property
    def t_final(self) -> float:
        return float(self.t[-1])

    @property
    def final_state(self) -> np.ndarray:
        return self.x[-1]

    @property
    def min_h(self) -> float:
        finite = self.h[np.isfinite(self.h)]
        return float(finite.min()) if finite.size else float("nan")

    @property
    def max_abs_eta(self) -> np.ndarray:
        values = np.abs(self.eta)
        values[~np.isfinite(values)] = np.inf
        return values.max(axis=0) if values.size else np.zeros(0)

    @property
    def steps(self) -> int:
        return len(self.t) - 1

    def state(self, name: str) -> np.ndarray:
        """The trajectory of one state by name."""
        return self.x[:, self.states.index(name)]

    def to_json(self, trajectories: bool = False) -> dict[str, Any]:
        """The `simulate --json` object (problem-format.md); ``trajectories`` adds the arrays."""
        def number(v: float) -> float | None:
            return float(v) if np.isfinite(v) else None

        result: dict[str, Any] = {
            "problem": self.problem,
            "controller": self.controller,
            "description": self.description,
            "method": self.method,
            "gamma": [float(g) for g in self.gamma],
            "gamma_min": float(min(self.gamma)),
            "x0": list(self.x0),
            "dt": self.dt,
            "t_final": self.t_final,
            "t_requested": self.t_requested,
            "min_h": number(self.min_h),
            "max_abs_eta": [number(v) for v in self.max_abs_eta],
            "eta": list(self.eta_expressions),
            "final_state": [number(v) for v in self.final_state],
            "states": list(self.states),
            "bounded": self.bounded,
            "bounded_reason": self.bounded_reason,
            "converged": self.converged,
            "converged_to": [number(v) for v in self.final_state] if self.converged else None,
            "equilibrium": list(self.equilibrium) if self.equilibrium is not None else None,
            "equilibrium_kind": self.equilibrium_kind,
            "distance_to_equilibrium": number(self.distance_to_equilibrium)
            if self.distance_to_equilibrium is not None else None,
            "safe": self.safe,
            "blew_up": self.blew_up,
            "min_abs_LgLf": number(self.min_lglf),
            "singular_samples": self.singular_samples,
            "qp_infeasible": self.qp_infeasible,
            "events": list(self.events),
            "steps": self.steps,
            "wall_time": self.wall_time,
        }
        if trajectories:
            result["trajectories"] = {
                "t": self.t.tolist(), "x": self.x.tolist(), "u": self.u.tolist(), "h": self.h.tolist(),
                "eta": self.eta.tolist(), "mu": self.mu.tolist(),
            }
        return result


# ----------------------------------------------------------------------------------------
# integrators


def rk4_step(system: CompiledSystem, dt: float) -> casadi.Function:
    """x_{k+1} = RK4(x_k, u_k held, dt): casadi Function (x, u) -> x_next."""
    x, u = system.x_sx, system.u_sx
    f = system.dynamics
    k1 = f(x, u)
    k2 = f(x + dt / 2 * k1, u)
    k3 = f(x + dt / 2 * k2, u)
    k4 = f(x + dt * k3, u)
    return casadi.Function("rk4", [x, u], [x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])


def closed_loop_step(controller: Controller, dt: float) -> casadi.Function:
    """One control period of a closed-form controller: x_k -> (x_{k+1}, u_k), one casadi graph."""
    system = controller.system
    x = system.x_sx
    u = controller.law(x)
    return casadi.Function("closed_loop", [x], [rk4_step(system, dt)(x, u), u])


def _run_casadi_closed_form(controller: Controller, x0: np.ndarray, steps: int, dt: float, bound: float,
                            progress: Progress | None) -> tuple[np.ndarray, np.ndarray]:
    step = closed_loop_step(controller, dt)
    n, m = controller.system.problem.n, controller.system.problem.m
    xs = np.empty((steps + 1, n))
    us = np.empty((steps, m))
    xs[0] = x0
    done = 0
    compiled: dict[int, casadi.Function] = {}
    while done < steps:
        size = min(CHUNK, steps - done)
        if size not in compiled:
            compiled[size] = step.mapaccum(size)
        X, U = compiled[size](xs[done])
        xs[done + 1:done + 1 + size] = np.asarray(X).T
        us[done:done + size] = np.asarray(U).T.reshape(size, m)
        bad = _first_bad(xs[done + 1:done + 1 + size], bound)
        if bad is not None:
            last = done + 1 + bad
            return xs[:last + 1], us[:last]
        done += size
        if progress is not None:
            progress(done * dt, steps * dt)
    return xs, us


def _first_bad(block: np.ndarray, bound: float) -> int | None:
    bad = ~np.all(np.isfinite(block), axis=1) | (np.max(np.abs(np.nan_to_num(block, nan=np.inf)), axis=1) > bound)
    index = np.flatnonzero(bad)
    return int(index[0]) if index.size else None


def _run_python_steps(controller: Controller, x0: np.ndarray, steps: int, dt: float, bound: float,
                      advance: Callable[[np.ndarray, np.ndarray], np.ndarray], progress: Progress | None,
                      ) -> tuple[np.ndarray, np.ndarray, list[tuple[float, str]]]:
    """Step any controller from Python (QP controllers, and every controller on the scipy path)."""
    n, m = controller.system.problem.n, controller.system.problem.m
    xs = np.empty((steps + 1, n))
    us = np.empty((steps, m))
    xs[0] = x0
    statuses: list[tuple[float, str]] = []
    report_every = max(1, steps // 50)
    for k in range(steps):
        x = xs[k]
        if controller.closed_form:
            u = np.asarray(controller.law_numpy(x), dtype=float).ravel()
        else:
            outcome = controller.solve_qp(x)
            u = outcome.u
            if outcome.status != "solved":
                statuses.append((k * dt, outcome.status))
                if not np.all(np.isfinite(u)):
                    xs[k + 1:] = np.nan
                    return xs[:k + 1], us[:k], statuses
        us[k] = u
        xs[k + 1] = advance(x, u)
        if not np.all(np.isfinite(xs[k + 1])) or np.max(np.abs(xs[k + 1])) > bound:
            return xs[:k + 2], us[:k + 1], statuses
        if progress is not None and (k + 1) % report_every == 0:
            progress((k + 1) * dt, steps * dt)
    return xs, us, statuses


def _scipy_advance(system: CompiledSystem, dt: float, rtol: float, atol: float):
    from scipy.integrate import solve_ivp

    problem = system.problem
    xdot = sympy.lambdify([list(problem.states), list(problem.inputs)], list(problem.xdot), modules="numpy")

    def advance(x: np.ndarray, u: np.ndarray) -> np.ndarray:
        u_list = list(u)
        solution = solve_ivp(lambda _t, y: xdot(list(y), u_list), (0.0, dt), x, method="DOP853",
                             rtol=rtol, atol=atol)
        if not solution.success:
            return np.full_like(x, np.nan)
        return solution.y[:, -1]

    return advance


def _casadi_advance(system: CompiledSystem, dt: float):
    rk4 = rk4_step(system, dt)

    def advance(x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return np.asarray(rk4(x, u)).ravel()

    return advance


# ----------------------------------------------------------------------------------------
# the public function


def simulate(
    problem: Problem,
    controller: str | Controller = "filter",
    *,
    gamma: float | None = None,
    x0: Sequence[float] | None = None,
    t_final: float | None = None,
    dt: float | None = None,
    kappa: sympy.Expr | None = None,
    method: str = "casadi",
    progress: Progress | None = None,
    blowup_bound: float = BLOWUP_BOUND,
    singular_tol: float = SINGULAR_TOL,
    safety_tol: float = SAFETY_TOL,
    slack_weight: float = SLACK_WEIGHT,
    scipy_tol: tuple[float, float] = (1e-10, 1e-12),
) -> SimulationResult:
    """Simulate ``problem`` in closed loop with ``controller`` (a name of CONTROLLERS or a Controller).

    ``gamma`` scales the [cbf] rates so gamma_min = gamma (see filters.gamma_profile); ``kappa``
    (sympy, over eta1.. and gamma) overrides [feedback] kappa for the minphase controller.
    ``x0``, ``t_final``, ``dt`` default to [simulation]. Units: time in the problem's units
    (seconds for the paper's examples), angles in radians.
    """
    started = time.perf_counter()
    if method not in ("casadi", "scipy"):
        raise ProblemError(f"unknown simulation method '{method}' (casadi or scipy)")
    if isinstance(controller, Controller):
        control = controller
    else:
        control = bounded_controller(problem, build_controller(  # saturated to [inputs] bounds, if any
            problem, controller, gamma=gamma, kappa=kappa, singular_tol=singular_tol, slack_weight=slack_weight))
    system = control.system
    start = validate_x0(problem, x0)
    horizon = float(problem.t_final if t_final is None else t_final)
    period = float(problem.dt if dt is None else dt)
    if not (horizon > 0 and period > 0 and period <= horizon):
        raise ProblemError(f"need 0 < dt <= t_final, got dt = {period}, t_final = {horizon}",
                           where=problem.source, key="simulation")
    steps = int(round(horizon / period))

    statuses: list[tuple[float, str]] = []
    rk4 = rk4_step(system, period) if method == "casadi" else None
    qp_step = compiled_qp_step(control, rk4) if rk4 is not None and not control.closed_form else None
    if method == "casadi" and control.closed_form:
        xs, us = _run_casadi_closed_form(control, start, steps, period, blowup_bound, progress)
    elif qp_step is not None:
        xs, us, statuses = run_compiled_qp(control, qp_step, rk4, start, steps, period, blowup_bound, CHUNK,
                                           progress)
    else:
        advance = _casadi_advance(system, period) if method == "casadi" else _scipy_advance(system, period, *scipy_tol)
        xs, us, statuses = _run_python_steps(control, start, steps, period, blowup_bound, advance, progress)
    if progress is not None:
        progress(len(us) * period, horizon)
    return _summarise(problem, control, method, start, xs, us, period, horizon, statuses, blowup_bound,
                      singular_tol, safety_tol, kappa, time.perf_counter() - started)


def _evaluate(function: casadi.Function, *columns: np.ndarray) -> np.ndarray:
    """A casadi Function on many points at once (columns: (N, k) arrays) -> (N, out) array."""
    count = columns[0].shape[0]
    if count == 0:
        return np.zeros((0, function.size1_out(0)))
    mapped = function.map(count)
    return np.asarray(mapped(*[c.T for c in columns])).T.reshape(count, -1)


def _summarise(problem, control: Controller, method, x0, xs, us, dt, horizon, statuses, bound, singular_tol,
               safety_tol, kappa, wall) -> SimulationResult:
    system = control.system
    nf = system.nf
    steps_run = len(us)
    t = np.arange(steps_run + 1) * dt
    finite = np.all(np.isfinite(xs), axis=1)
    safe_xs = np.where(finite[:, None], xs, 0.0)
    h = _evaluate(system.h, safe_xs)[:, 0]
    h[~finite] = np.nan
    eta = _evaluate(system.eta, safe_xs) if nf.eta else np.zeros((len(xs), 0))
    eta[~finite] = np.nan
    finite_u = np.all(np.isfinite(us), axis=1) & finite[:-1]
    mu = _evaluate(system.mu, safe_xs[:-1], np.where(finite_u[:, None], us, 0.0))[:, 0]
    mu[~finite_u] = np.nan
    lglf = np.linalg.norm(_evaluate(system.LgLf, safe_xs[:-1]), axis=1)

    events: list[str] = []
    blew_up = not finite[-1] or (len(xs) and np.max(np.abs(np.nan_to_num(xs[-1], nan=np.inf))) > bound)
    if blew_up:
        worst = np.nan_to_num(np.abs(xs[-1]), nan=np.inf)
        which = problem.states[int(np.argmax(worst))]
        events.append(f"blow-up at t = {t[-1]:.3f}: |{which}| = {worst.max():.3g} > {bound:g} "
                      "(run stopped)" if np.isfinite(worst.max()) else
                      f"blow-up at t = {t[-1]:.3f}: the state is not finite (run stopped)")
    violated = np.flatnonzero(h < -safety_tol)
    safe = violated.size == 0
    if not safe:
        events.append(f"safety violation: h < -{safety_tol:g} from t = {t[violated[0]]:.3f} "
                      f"({violated.size} samples, min h = {np.nanmin(h):.4g})")
    singular = np.flatnonzero(lglf < singular_tol)
    min_lglf = float(np.min(lglf)) if lglf.size else math.inf
    if singular.size:
        demanded = np.abs(us[singular])
        peak = float(np.nanmax(demanded)) if demanded.size else 0.0
        clamped = int(np.sum(lglf[singular] < SINGULAR_CLAMP))
        events.append(
            f"singular control: |L_g L_f^{nf.relative_degree - 1} h| < {singular_tol:g} at {singular.size} "
            f"control period(s) from t = {t[singular[0]]:.3f} (min {min_lglf:.2e}); max |u| there = {peak:.3g}"
            + (f"; denominator clamped at {clamped} period(s)" if clamped else "; law finite (no clamping)"))
    infeasible = [s for s in statuses if s[1] == "infeasible"]
    failed = [s for s in statuses if s[1] == "failed"]
    if infeasible:
        events.append(f"QP infeasible at {len(infeasible)} control period(s), first t = {infeasible[0][0]:.3f} "
                      "(hard CLF dropped, barrier constraint kept; under input bounds: the admissible u that "
                      "maximises mu used)")
    if failed:
        events.append(f"QP failed at {len(failed)} control period(s), first t = {failed[0][0]:.3f}")

    bounded, reason = _boundedness(problem, xs, t, blew_up)
    converged = False
    if bounded and steps_run >= 10:
        tail = xs[int(0.9 * len(xs)):]
        scale = 1.0 + np.max(np.abs(xs[-1]))
        converged = bool(np.max(np.abs(tail - xs[-1])) < 1e-3 * scale)

    equilibrium, distance, kind = _equilibrium(problem, control, xs[-1], kappa)
    return SimulationResult(
        problem=problem.name, controller=control.name, description=control.description, method=method,
        gamma=control.gamma, dt=dt, t_requested=horizon, states=tuple(map(str, problem.states)),
        inputs=tuple(map(str, problem.inputs)), eta_names=tuple(map(str, nf.eta_symbols)),
        eta_expressions=tuple(sympy.sstr(e) for e in nf.eta), t=t, x=xs, u=us, h=h, eta=eta, mu=mu, lglf=lglf,
        events=tuple(events), blew_up=bool(blew_up), safe=safe, bounded=bounded, converged=converged,
        bounded_reason=reason, equilibrium=equilibrium, distance_to_equilibrium=distance, equilibrium_kind=kind,
        min_lglf=min_lglf, singular_samples=int(singular.size), qp_infeasible=len(infeasible), wall_time=wall,
        x0=tuple(float(v) for v in x0),
    )


ENVELOPE_WINDOWS = 8
"""Equal time windows of a run whose maxima of |x_i| the envelope test compares."""
ENVELOPE_FACTOR = 1.5
"""A growing envelope: the last window's max |x_i| exceeds the one at half time by this factor."""


def window_extremes(xs: np.ndarray, windows: int = ENVELOPE_WINDOWS) -> tuple[np.ndarray, np.ndarray]:
    """min and max of each x_i over ``windows`` equal consecutive parts of the run: two (windows, n) arrays."""
    parts = np.array_split(xs, windows, axis=0)
    empty = np.full(xs.shape[1], np.nan)
    return (np.array([part.min(axis=0) if len(part) else empty for part in parts]),
            np.array([part.max(axis=0) if len(part) else empty for part in parts]))


def growing_envelope(times: np.ndarray, lows: np.ndarray, highs: np.ndarray,
                     scale: float) -> tuple[float, float, float] | None:
    """A growing envelope of one state from its per-window min and max, or None.

    ``times`` are the window centres. The envelope of a window is its range, high_k - low_k:
    twice the amplitude of an oscillation around any offset, and shrinking for a state that
    settles (drift, a range that stays the same, is judged separately). Over the windows of the
    second half of the run, the least-squares slope of log(range) against time must be
    positive. The last window must hold the largest range of the half. It must exceed the
    first one by ENVELOPE_FACTOR, and by 1e-3 ``scale`` in absolute terms, so a converged
    state's round-off never counts. Returns (factor, t_from, rate per unit time) when it grows.
    """
    half = times >= times[-1] / 2 if len(times) > 1 else np.ones(len(times), dtype=bool)
    t, lo, hi = times[half], lows[half], highs[half]
    if len(t) < 3 or not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        return None
    m = hi - lo
    first, last = float(m[0]), float(m[-1])
    if last < m.max() * (1 - 1e-9) or last < ENVELOPE_FACTOR * first or last - first < 1e-3 * scale:
        return None
    rate = float(np.polyfit(t, np.log(np.maximum(m, 1e-300)), 1)[0])
    if rate <= 0:
        return None
    return last / max(first, 1e-300), float(t[0]), rate


def envelope_reason(state: str, growth: tuple[float, float, float], t_end: float, oscillating: bool) -> str:
    factor, t_from, rate = growth
    kind = "growing oscillation" if oscillating else "growing envelope"
    return (f"{kind} of {state} (envelope x{factor:.3g} from t = {t_from:.3g} to {t_end:.3g}, "
            f"growth rate {rate:.3g} per time unit)")


def _boundedness(problem: Problem, xs: np.ndarray, t: np.ndarray, blew_up: bool) -> tuple[bool, str]:
    """Judge boundedness from a finite run: no blow-up, inside the [domain] box, no drift, no growing envelope.

    Drift: over the last half of the run the state's excursion from its final value keeps
    growing, i.e. the max |x_i| over the last quarter exceeds that over the third quarter by more
    than 5 % of its range and 0.05 absolute (a state still moving away at the end of the horizon).
    Growing envelope (``growing_envelope``): the max |x_i| over ENVELOPE_WINDOWS equal windows grows
    over the second half (an oscillation whose amplitude grows is not monotone, so the drift
    test alone misses it).
    """
    if blew_up:
        return False, "blow-up"
    for state, (low, high) in problem.bounds.items():
        i = problem.states.index(state)
        lo, hi = float(low), float(high)
        if np.any(xs[:, i] < lo - 1e-9) or np.any(xs[:, i] > hi + 1e-9):
            return False, f"{state} left the domain [{lo:.4g}, {hi:.4g}]"
    count = len(xs)
    drift = None
    if count >= 8:
        third = xs[count // 2: 3 * count // 4]
        fourth = xs[3 * count // 4:]
        for i, state in enumerate(problem.states):
            before, after = np.max(np.abs(third[:, i])), np.max(np.abs(fourth[:, i]))
            if after > before + max(0.05, 0.05 * before) and _monotone_tail(fourth[:, i]):
                drift = f"{state} still drifting at the end (|{state}| {before:.3g} -> {after:.3g})"
                break
    if count >= 4 * ENVELOPE_WINDOWS:  # before drift: a growing envelope is definite, drift is not
        lows, highs = window_extremes(xs)
        centres = np.array([part.mean() for part in np.array_split(t, ENVELOPE_WINDOWS)])
        scale = 1.0 + float(np.max(np.abs(xs[0])))
        for i, state in enumerate(problem.states):
            growth = growing_envelope(centres, lows[:, i], highs[:, i], scale)
            if growth is not None:
                tail = xs[count // 2:, i]
                turns = int(np.sum(np.diff(np.sign(np.diff(tail))) != 0))
                return False, envelope_reason(str(state), growth, float(t[-1]), turns >= 4)
    if drift:
        return False, drift
    return True, "stays in the domain, no drift or growing envelope at the end"


def _monotone_tail(values: np.ndarray) -> bool:
    changes = np.diff(np.abs(values))
    return bool(np.mean(changes > 0) > 0.9)


def _equilibrium(problem: Problem, control: Controller, final: np.ndarray, kappa) -> tuple:
    """The predicted equilibrium and the distance of the final state to it, when known.

    LQR reference (and filters that leave it inactive near x_e): x_e, distance in x.
    minphase: (phi, eta) = (Gamma kappa(eta_e), eta_e) with eta_e = 0 (Theorem 2's convention),
    distance in (phi, eta) coordinates.
    """
    if not np.all(np.isfinite(final)):
        return None, None, None
    if control.equilibrium is not None:
        x_e = np.asarray(control.equilibrium)
        return tuple(float(v) for v in x_e), float(np.linalg.norm(final - x_e)), "x_e of the LQR reference"
    if control.eta_equilibrium is not None:
        system = control.system
        kappa_expr = problem.kappa if kappa is None else as_kappa_expression(kappa, problem)
        values = {s: v for s, v in zip(system.nf.eta_symbols, control.eta_equilibrium)}
        named = {s.name: s for s in kappa_expr.free_symbols}
        values = {named[s.name]: v for s, v in values.items() if s.name in named}
        if "gamma" in named:
            values[named["gamma"]] = system.gamma_min
        values[GAMMA] = system.gamma_min
        mu_e = float(kappa_expr.subs(values))
        phi_e = np.asarray(system.Gamma) * mu_e
        target = np.concatenate([phi_e, control.eta_equilibrium])
        here = np.concatenate([np.asarray(system.phi(final)).ravel(), np.asarray(system.eta(final)).ravel()])
        return tuple(float(v) for v in target), float(np.linalg.norm(here - target)), \
            "(phi, eta) = (Gamma kappa(eta_e), eta_e), eta_e = 0"
    return None, None, None


def compare(a: SimulationResult, b: SimulationResult) -> dict[str, float]:
    """Agreement of two runs at their common sample times t_k = k dt (same dt required).

    Returns the max absolute state difference, the same relative to max(1, |x|), and the
    number of samples compared.
    """
    if abs(a.dt - b.dt) > 1e-15:
        raise ValueError("compare needs the same dt")
    count = min(len(a.t), len(b.t))
    diff = np.abs(a.x[:count] - b.x[:count])
    scale = np.maximum(1.0, np.maximum(np.abs(a.x[:count]), np.abs(b.x[:count])))
    return {"max_abs": float(np.nanmax(diff)), "max_rel": float(np.nanmax(diff / scale)), "samples": count}
