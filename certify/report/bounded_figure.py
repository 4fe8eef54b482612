"""The input-bounds figure: the declared filter from x0 with and without the problem's input bounds.

Drawn into the results folder of every problem with [inputs] bounds (``input-bounds.png``, embedded
in the report like every figure there). Panels: h (the barrier), the velocity-like state the
barrier sees (every state is drawn), every input with its limits, and the applied barrier input
mu(x, u), whose negative stretches are where no admissible u met the CBF condition. It shows how
a bound breaks what holds without it; the claims about it are in the certificate's input_bounds
section, not in this picture.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from certify.model.input_bounds import box_json
from certify.model.problem import Problem
from certify.report.figures import Signal, _tex, plot_comparison

FIGURE = "input-bounds.png"


def bounded_figure(problem: Problem, path: str | Path, *, t_final: float | None = None) -> Path | None:
    """Simulate the filter from x0 without and with the input bounds and plot both (None: no bounds or no x0)."""
    from certify.validation.simulate import simulate

    if not problem.input_bounds or problem.x0 is None:
        return None
    unbounded = replace(problem, input_bounds={})
    runs = [simulate(unbounded, "filter", t_final=t_final, blowup_bound=1e3),
            simulate(problem, "filter", t_final=t_final, blowup_bound=1e3)]
    box = box_json(problem.input_bounds)
    limits = ", ".join(f"{u} in [{lo}, {hi}]" for u, (lo, hi) in box.items())
    signals = [Signal("h", None, "$h(x)$", lines=((0.0, "h = 0"),))]
    signals += [Signal("state", str(s), f"${_tex(str(s))}$") for s in problem.states]
    for u in problem.inputs:
        low, high = problem.input_bounds.get(u, (None, None))
        lines = tuple((float(v), f"{u} limit") for v in (low, high) if v is not None and v.is_finite)
        signals.append(Signal("input", str(u), f"${_tex(str(u))}$", lines=lines))
    signals.append(Signal("mu", None, r"applied $\mu(x, u)$", lines=((0.0, "mu = 0"),)))
    return plot_comparison(runs, ["CBF filter, inputs unbounded", f"CBF filter, {limits}"], path, signals=signals,
                           title=f"{problem.name}: the filter from x0 with and without the input bounds")
