"""The report's input-bounds section and figure (problems with [inputs] bounds).

``input_bounds_blocks``: the verdicts without and with the bounds side by side, rendered from the
certificate (its verdict and its ``input_bounds`` section) only.

``bounded_figure``: the declared filter from x0 with and without the problem's input bounds.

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

from certify.model.certificate import Certificate
from certify.model.input_bounds import box_json
from certify.model.problem import Problem
from certify.report.figures import Signal, _tex, plot_comparison

FIGURE = "input-bounds.png"


def input_bounds_blocks(c: Certificate) -> list[dict]:
    """Without / with the bounds, side by side: minimum phase (bounds ignored) and filter feasibility.

    Plain dicts of ``report.document.Block`` fields (document.py builds the Blocks; importing it here
    would make a cycle)."""
    section = c.input_bounds
    if not section:
        return []
    box = ", ".join(f"{u} in [{lo}, {hi}]" for u, (lo, hi) in section["box"].items())
    feasibility = {"certified": "yes at every state (proved: " + f"mu_max >= {section.get('lower_bound')})",
                   "refuted": "no: infeasible at x = (" + ", ".join(section.get("witness") or []) + ") (proved)",
                   }.get(section["verdict"], f"not decided ({section.get('reason')})")
    rows = (("", "without the input bounds", f"with {box}"),
            ("CBF minimum phase", f"{c.verdict}" + (f" ({c.condition})" if c.condition else ""),
             "not analysed under the bounds yet: the minimum-phase claims ignore them"),
            ("CBF condition satisfiable on {h >= 0} within the domain", "(no input limit)", feasibility))
    return [{"kind": "h2", "text": "Input bounds"}, {"kind": "table", "rows": rows},
            {"kind": "p", "text": "Figure input-bounds.png (simulation evidence, not proof) runs the declared filter from x0 "
                       "with and without the bounds; every controller is saturated to the bounds."}]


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
