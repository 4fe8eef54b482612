"""The standard figure of one closed-loop run, for any problem.

Three kinds of panel, top to bottom, on one time axis:

* h(t) with the safe-set boundary h = 0 (the region h < 0 tinted);
* the internal states eta(t) (the coordinates the zero dynamics are written in);
* each input u_j(t), with the reference pi_ref(x(t)) evaluated along the same trajectory overlaid
  and the intervals where the filter changes the reference shaded ("filter active").

The reference is evaluated on the run's own states, so the gap between the two input curves is
exactly what the filter did at that moment, not a second simulation.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import sympy

from certify.model.problem import Problem
from certify.report.figures import RC, STYLES, _tex, plt
from certify.validation.simulate import SimulationResult

ACTIVE_TOL = 1e-6
"""|u - pi_ref(x)| above ACTIVE_TOL (1 + |pi_ref(x)|) counts as the filter being active."""

ACTIVE_COLOUR = "#f3c969"


def reference_along(problem: Problem, result: SimulationResult) -> np.ndarray | None:
    """pi_ref(x_k) at every control step of ``result`` (steps x m), or None if it needs more than the states."""
    from certify.analysis.reference import reference_expressions

    exprs, _ = reference_expressions(problem)
    states = list(problem.states)
    if any(not expr.free_symbols <= set(states) for expr in exprs):
        return None
    function = sympy.lambdify([states], list(exprs), modules="numpy")  # expressions built by the safe parser
    x = result.x[: len(result.u)]
    values = [np.broadcast_to(np.asarray(v, dtype=float), (len(x),)) for v in function(x.T)]
    return np.stack(values, axis=1) if values else np.zeros((len(x), 0))


def active_intervals(t: np.ndarray, active: np.ndarray) -> list[tuple[float, float]]:
    """Maximal runs of True in ``active`` (one flag per control step starting at t[k]) as (start, end) times."""
    intervals, start = [], None
    for k, flag in enumerate(active):
        if flag and start is None:
            start = t[k]
        elif not flag and start is not None:
            intervals.append((float(start), float(t[k])))
            start = None
    if start is not None:
        intervals.append((float(start), float(t[min(len(active), len(t) - 1)])))
    return intervals


def filter_activity(u: np.ndarray, u_ref: np.ndarray) -> np.ndarray:
    """One flag per control step: the applied input differs from the reference in some component."""
    gap = np.abs(u - u_ref) > ACTIVE_TOL * (1.0 + np.abs(u_ref))
    return gap.any(axis=1) if gap.size else np.zeros(len(u), dtype=bool)


def standard_figure(problem: Problem, result: SimulationResult, path: str | Path, title: str = "") -> Path:
    """Draw the standard figure of ``result`` (see the module docstring) and write it as a PNG to ``path``."""
    u_ref = reference_along(problem, result)
    steps = len(result.u)
    t_u = result.t[:steps]
    active = filter_activity(result.u, u_ref) if u_ref is not None and result.controller != "reference" else None
    panels = 1 + (result.eta.shape[1] > 0) + len(result.inputs)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with plt.rc_context(RC):
        figure, axes = plt.subplots(panels, 1, figsize=(7.0, 1.9 * panels + 0.9), sharex=True, squeeze=False,
                                    layout="constrained")
        axes = list(axes[:, 0])
        _h_panel(axes[0], result)
        if result.eta.shape[1]:
            _eta_panel(axes[1], result)
        for j, name in enumerate(result.inputs):
            _input_panel(axes[-len(result.inputs) + j], result, j, name, t_u, u_ref, active)
        for ax in axes:
            ax.set_xlim(0, result.t_requested)
        axes[-1].set_xlabel("time t")
        blew = f" (run stopped at t = {result.t_final:.3g}: blow-up)" if result.blew_up else ""
        # wrapped: a designed equality in the description can be a few hundred characters long, and a tight
        # bounding box would stretch the canvas to the title's width
        figure.suptitle(textwrap.fill((title or f"{problem.name}: {result.description}") + blew, 110), fontsize=10)
        figure.savefig(path, metadata={"Software": None})
        plt.close(figure)
    return path


def _h_panel(ax, result: SimulationResult) -> None:
    ax.plot(result.t, result.h, label="h(x(t))", **STYLES[2])
    ax.axhline(0.0, color="#c0392b", linewidth=1.0, linestyle="--", label="boundary h = 0")
    low = min(float(np.nanmin(result.h)) if result.h.size else 0.0, 0.0)
    top = ax.get_ylim()[1]
    ax.axhspan(min(low, -0.05 * max(top, 1e-9)), 0.0, color="#c0392b", alpha=0.08, linewidth=0)
    ax.set_ylabel("h")
    ax.legend(loc="best", frameon=True, framealpha=0.85, edgecolor="none", fontsize=8)


def _eta_panel(ax, result: SimulationResult) -> None:
    for i in range(result.eta.shape[1]):
        label = f"$\\eta_{{{i + 1}}}$ = {result.eta_expressions[i]}" if i < len(result.eta_expressions) else \
            f"$\\eta_{{{i + 1}}}$"
        ax.plot(result.t, result.eta[:, i], label=label, linewidth=1.5)
    ax.set_ylabel("internal states")
    ax.legend(loc="upper right", frameon=False, fontsize=8, ncol=min(3, result.eta.shape[1]))


def _input_panel(ax, result: SimulationResult, j: int, name: str, t_u: np.ndarray, u_ref: np.ndarray | None,
                 active: np.ndarray | None) -> None:
    if active is not None:
        for k, (start, end) in enumerate(active_intervals(result.t, active)):
            ax.axvspan(start, end, color=ACTIVE_COLOUR, alpha=0.45, linewidth=0,
                       label="filter active (u differs from the reference)" if k == 0 else None)
    ax.plot(t_u, result.u[:, j], label=f"applied ${_tex(name)}$ ({result.controller})", **STYLES[2])
    if u_ref is not None and result.controller != "reference":
        ax.plot(t_u, u_ref[:, j], label=f"reference $\\pi_{{ref}}(x(t))$", **STYLES[0])
    ax.set_ylabel(f"input ${_tex(name)}$")
    ax.legend(loc="best", frameon=True, framealpha=0.85, edgecolor="none", fontsize=8)
