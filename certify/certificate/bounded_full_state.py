"""Re-prove ``input_bounds.full_state`` (the admissible gammas under input bounds) from the file alone.

For every grid gamma the entry claims admissible (certify/gamma/bounded.py): its composite certificate
W is re-checked like the gamma section's (``check_composite``: exact identities and Gram matrices;
``check_composite_system``: every flow rebuilt from the problem text), and in exact rationals, with
the law's input u(z) = u_0 + g'z and x0's coordinates z0 rebuilt from the problem at that gamma:
rho_u = min over U's finite sides of (side - u_0)^2 / (g' P^-1 g) with lo < u_0 < hi (P = W's exact
matrix) equals the stored rho_u, W(z0) = z0' P z0 equals the stored W_x0, and W_x0 <= rho_u. The
interval's ends are the first and last claimed gammas, every grid gamma between them is claimed,
and the grid is GRID times the loop's gamma_ref. Outcomes outside the interval claim nothing. A
``continuum`` record (every gamma of an interval, not only grid gammas) is re-proved piece by piece
with the exact root counts of certify/gamma/bounded_interval.py, each piece with its own stored exact P
(P > 0 by Sylvester), the pieces tiling the interval from the smallest claimed gamma. A polynomial system's
entry (method ``composite-input-sprocedure``, certify/gamma/bounded_nonlinear.py) has the same frame; its
steps' S-procedure proofs are re-proved by certify/certificate/bounded_nonlinear.py (no continuum).
"""

from __future__ import annotations

from typing import Any

import sympy

from certify.certificate.bounded_minphase import computed_entry
from certify.certificate.bounded_nonlinear import check_nonlinear_step
from certify.certificate.check_report import CheckReport
from certify.certificate.exact_composite import rebuild_composite_flows
from certify.certificate.numbers import check_composite_system, rebuilt_loop
from certify.certificate.proofs import check_regional_kappa
from certify.certificate.robust_composite import check_robust_composite
from certify.gamma.bounded import GRID, input_map, slab_rho
from certify.gamma.bounded_nonlinear import KINDS, METHOD
from certify.gamma.bounded_interval import check_pieces
from certify.gamma.checks import check_composite


def check_bounded_full_state(section, data: dict[str, Any], derived, report: CheckReport) -> None:
    """The ``full_state`` entry of the input_bounds section (module docstring)."""
    entry = computed_entry(section, "full_state", "full state", report)
    if entry is None:
        return
    problem = derived.problem
    steps, interval = entry["steps"], entry.consume("gamma_interval")
    claimed = [i for i, step in enumerate(steps) if interval and interval[0] <= step["gamma"] <= interval[1]]
    kind = (data.get("kappa") or {}).get("kind")
    linear = entry.get("method") == "composite-input-slab"
    ok = len(problem.inputs) == 1 and problem.x0 is not None and (
        problem.is_linear and kind == "constant" if linear else
        entry.get("method") == METHOD and not problem.is_linear and kind in KINDS)
    ok = ok and (not interval or (bool(claimed) and steps[claimed[0]]["gamma"] == interval[0]
                                  and steps[claimed[-1]]["gamma"] == interval[1]))
    for step in steps:
        step.consume("outcome")
        step.consume("detail")
    for i in claimed:
        ok = (_check_step(steps[i], data, derived, report) if linear else
              _check_nonlinear_step(steps[i], data, derived, report)) and ok
    gamma_ref = None
    if claimed:
        gamma_ref = float(steps[claimed[0]]["composite"]["gamma_ref"])
    grid = entry.consume("grid")
    ok = ok and (gamma_ref is None or grid == [gamma_ref * f for f in GRID]) and [s["gamma"] for s in steps] == grid
    report.add("input bounds, full state: the admissible gammas form the stated interval of the grid, each with "
               "its proof", bool(ok), f"interval {interval}, {len(claimed)} claimed gamma(s)")
    if entry.get("continuum") is not None:
        if not linear:
            report.add("input bounds, full state: a continuum is claimed for linear systems only", False, "")
            return
        _check_continuum(entry["continuum"], [steps[i] for i in claimed], data, derived, report)


def _check_continuum(record, claimed: list, data: dict[str, Any], derived, report: CheckReport) -> None:
    """Every piece of the continuum re-proved exactly with its own P (certify/gamma/bounded_interval.py)."""
    if not claimed:
        report.add("input bounds, full state: the continuum starts at a claimed grid gamma", False, "no claimed gamma")
        return
    loop = rebuilt_loop(composite_view(claimed[0], data))
    (u,) = derived.problem.inputs
    failures = check_pieces(derived.nf, loop, derived.problem.input_bounds[u], record)
    starts = sympy.Rational(record["interval"][0]) == sympy.Rational(claimed[0]["gamma"])
    report.add("input bounds, full state: admissible at every gamma of the continuum (one W per piece: decrease and "
               "x0 in {W <= rho_u} for all gamma of the piece, exact Sturm root counts)", starts and not failures,
               f"interval {record['interval']}, {len(record['pieces'])} piece(s)" + (f"; {failures}" if failures else ""))


def composite_view(step, data: dict[str, Any]) -> dict[str, Any]:
    """The certificate as the gamma section's checks read it, with this step's composite in place of its own."""
    return {**{k: data.get(k) for k in ("verdict", "condition", "method", "kappa", "eta_e", "mu_e", "V", "problem",
                                        "meta", "proof")},
            "gamma": {"composite": step["composite"], "profile": (data.get("gamma") or {}).get("profile")}}


def check_step_composite(step, data: dict[str, Any], derived, report: CheckReport):
    """One claimed gamma's composite re-checked like the gamma section's: ((the rebuilt loop, its exact link), all
    passed?), or (None, False) when the step is not an admissible one at its own gamma. At a Krawczyk-boxed
    equilibrium the identities are proved about the loop's true rest point z* (certify.certificate.robust_composite)."""
    composite = step["composite"]
    gamma = step["gamma"]
    if step["outcome"] != "admissible" or float(composite["gamma"]) != float(gamma):
        report.add(f"input bounds, full state at gamma = {gamma}: claimed admissible", False, step["outcome"])
        return None, False
    view = composite_view(step, data)
    loop = rebuilt_loop(view)
    link = rebuild_composite_flows(view, loop)  # the step's flows, half-spaces and box from exact numbers
    exact = link.flows is not None
    checks = check_composite(composite, *((link.flows, link.box, link.halfspaces, link.denominator) if exact else ()),
                             less_offset=exact and link.offsets is not None)
    for name, passed, detail in checks:
        report.add(f"input bounds, full state at gamma = {gamma}: {name}", passed, detail)
    check_regional_kappa(data, composite, report, f"input bounds, full state at gamma = {gamma}: ")
    robust = CheckReport()
    if exact and link.offsets is not None:  # a Krawczyk-boxed equilibrium: W about the loop's true rest point
        check_robust_composite(view, link, robust)
        for name, passed, detail in robust.checks:
            report.add(f"input bounds, full state at gamma = {gamma}: {name}", passed, detail)
    check_composite_system(view, derived, report, link)
    return (loop, link), all(passed for _, passed, _ in checks + robust.checks)


def _check_nonlinear_step(step, data: dict[str, Any], derived, report: CheckReport) -> bool:
    """One claimed gamma (polynomial system): its composite re-checked, then its S-procedures re-proved."""
    built, ok = check_step_composite(step, data, derived, report)
    return built is not None and check_nonlinear_step(step, *built, composite_view(step, data), derived, report) and ok


def _check_step(step, data: dict[str, Any], derived, report: CheckReport) -> bool:
    """One claimed gamma (linear system): its composite re-checked, rho_u and W(z0) recomputed exactly."""
    built, ok = check_step_composite(step, data, derived, report)
    if built is None:
        return False
    loop = built[0]
    gamma, composite = step["gamma"], step["composite"]
    u0, g, z0 = input_map(derived.nf, loop, float(gamma))
    (u,) = derived.problem.inputs
    P = sympy.Matrix([[sympy.Rational(v) for v in row] for row in composite["P_exact"]])
    rho_u = slab_rho(derived.problem.input_bounds[u], u0, g, P)
    Z0 = sympy.Matrix(z0)
    W_x0 = (Z0.T * P * Z0)[0, 0]
    ok = (step.consume("rho_u") == sympy.sstr(rho_u) and step.consume("W_x0") == sympy.sstr(W_x0)
          and bool(W_x0 <= rho_u) and ok)
    report.add(f"input bounds, full state at gamma = {gamma}: x0 in {{W <= rho_u}}, where the law's input stays in U "
               "(exact)", ok, f"u = {sympy.sstr(u0)} + g'z, rho_u = {float(rho_u):.6g}, W(z0) = {float(W_x0):.6g}")
    return ok
