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
from fractions import Fraction
from pathlib import Path

from certify.model.certificate import Certificate
from certify.model.bounded_claims import input_set_text
from certify.model.input_bounds import box_json, polytope_json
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
    box = input_set_text(section)
    certified = (f"yes at every state of S_phi (proved by an interval subdivision, {section.get('leaves')} cells)"
                 if section.get("method") == "interval-cover" else
                 "yes at every state of S_phi (proved: " + f"mu_max >= {section.get('lower_bound')})")
    feasibility = {"certified": certified,
                   "refuted": "no: infeasible at x = (" + ", ".join(section.get("witness") or []) + ") (proved)",
                   }.get(section["verdict"], f"not decided ({section.get('reason')})")
    rows = (("", "without the input bounds", f"with {box}"),
            ("CBF minimum phase: zero dynamics", f"{c.verdict}" + (f" ({c.condition})" if c.condition else "") +
             f", region: {_region_text(c.region)}", _zero_dynamics_text(section.get("zero_dynamics"))),
            ("full state from x0 (law mu = kappa)", _gamma_text(c.gamma), _full_state_text(section.get("full_state"))),
            ("CBF condition satisfiable on " + ("S_phi" if section.get("set") == "cascade" else "{h >= 0}") +
             " within the domain", "(no input limit)", feasibility))
    return [{"kind": "h2", "text": "Input bounds"}, {"kind": "table", "rows": rows},
            {"kind": "p", "text": "Figure input-bounds.png (simulation evidence, not proof) runs the declared filter from x0 "
                       "with and without the bounds; every controller is saturated to the bounds."}]


def _region_text(region: dict | None) -> str:
    region = region or {}
    return "all of eta" if region.get("kind") == "global" else (
        f"V <= {region['rho']:.6g}" if region.get("kind") == "sublevel" else "none")


def _zero_dynamics_text(entry: dict | None) -> str:
    """The bounded zero-dynamics set (input_bounds.zero_dynamics), from its numbers."""
    entry = entry or {}
    if entry.get("status") != "computed":
        return f"not analysed ({entry.get('reason', 'no entry')})"
    if entry["rho"] == "oo":
        return "kappa achievable with u in U everywhere: region unchanged (proved)"
    if entry["rho"] == "0":
        return "no sublevel set of V on which kappa is achievable with u in U"
    return f"kappa achievable with u in U on V <= {float(Fraction(entry['rho'])):.6g} (proved)"


def _gamma_text(gamma: dict | None) -> str:
    gamma = gamma or {}
    return f"composite certified from gamma_min = {gamma['gamma_min']:.4g}" if gamma.get("gamma_min") else "-"


def _full_state_text(entry: dict | None) -> str:
    """The admissible gammas (input_bounds.full_state), from its numbers."""
    entry = entry or {}
    if entry.get("status") != "computed":
        return f"not analysed ({entry.get('reason', 'no entry')})"
    interval = entry.get("gamma_interval")
    if not interval:
        return "no grid gamma at which x0 is proved inside {W <= rho_u}"
    text = (f"admissible gamma in [{interval[0]:.4g}, {interval[1]:.4g}] on the grid (x0 proved inside a set where the "
            "law's input stays in U, at each grid gamma of that range")
    whole = entry.get("continuum")
    if not whole:
        return text + "; nothing claimed at other gammas)"
    low, high = (float(Fraction(v)) for v in whole["interval"])
    return text + f"), and at every gamma in [{low:.4g}, {high:.4g}] (exact root counts in gamma)"


def bounded_figure(problem: Problem, path: str | Path, *, t_final: float | None = None) -> Path | None:
    """Simulate the filter from x0 without and with the input bounds and plot both (None: no bounds or no x0)."""
    from certify.validation.simulate import simulate

    if not problem.has_input_bounds or problem.x0 is None:
        return None
    unbounded = replace(problem, input_bounds={}, input_polytope=())
    runs = [simulate(unbounded, "filter", t_final=t_final, blowup_bound=1e3),
            simulate(problem, "filter", t_final=t_final, blowup_bound=1e3)]
    limits = input_set_text({"box": box_json(problem.input_bounds),
                             "polytope": polytope_json(problem.input_polytope, problem.inputs)})
    signals = [Signal("h", None, "$h(x)$", lines=((0.0, "h = 0"),))]
    signals += [Signal("state", str(s), f"${_tex(str(s))}$") for s in problem.states]
    for u in problem.inputs:
        low, high = problem.input_bounds.get(u, (None, None))
        lines = tuple((float(v), f"{u} limit") for v in (low, high) if v is not None and v.is_finite)
        signals.append(Signal("input", str(u), f"${_tex(str(u))}$", lines=lines))
    signals.append(Signal("mu", None, r"applied $\mu(x, u)$", lines=((0.0, "mu = 0"),)))
    return plot_comparison(runs, ["CBF filter, inputs unbounded", f"CBF filter, {limits}"], path, signals=signals,
                           title=f"{problem.name}: the filter from x0 with and without the input bounds")
