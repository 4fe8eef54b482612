"""Cost of the gamma_min bisection: each re-solve of the compiled composite program vs the first solve.

Run from the repo root: ``python -m benchmarks.bench_gamma``. Writes the ``gamma`` section of
results/benchmarks.md. Per step (best of REPEATS identical solves, the machine is shared):
the solver's own time; the re-solve proper (applying the new parameters to the assembled
conic data + the solver call); certify.sos's post-processing and sound verification; and the
wall time of ``prog.solve()``. Target: re-solve <= 1.5 x solver for every step after the first
(structure reused, no rebuild).

A second table per problem is the bisection itself (``find_gamma_min``): its composite program is a
``certify.sos.ProgramFamily`` (``ProgramFamily.of`` in certify.gamma.search), whose history gives every
solve's wall and solver time and whether SCS started warm; beside it, what the shared structure saves
per step: rebuilding the program (``build_program``) and assembling its conic form, as a bisection that
built a fresh program per gamma would.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from benchmarks._report import machine_line, write_section
import certify.gamma.search as search
from certify.gamma.closed_loop import closed_loop
from certify.gamma.composite import build_program, decay_rate
from certify.gamma.search import find_gamma_min
from certify.gamma.loop import param_name
from certify.gamma.settings import TAU2_GRID
from certify.analysis.normal_form import normal_form
from certify.model.problem import load_problem
from certify.synthesis.verdict import certify_problem


def measure(name: str, gammas, global_: bool, x0: bool):
    problem = load_problem(f"problems/{name}.toml")
    nf = normal_form(problem)
    certificate = certify_problem(problem, nf=nf)
    loop = closed_loop(nf, certificate)
    cp = build_program(loop, x0=x0, global_=global_)
    x_0 = np.array(problem.x0, dtype=float)
    rows = []
    for gamma in gammas:
        s = gamma / loop.gamma_ref
        values = {param_name(k): s**k for k in loop.powers if k} | {"lambda": decay_rate(loop, 0.2, gamma)}
        if x0:
            z0 = loop.z_of_x(x_0, gamma)
            values |= {f"z0_{i}_{j}": float(z0[i] * z0[j]) for i in range(len(z0)) for j in range(i, len(z0))}
        if cp.has_region:
            values["tau2"] = TAU2_GRID[1]
        cp.prog.set_parameters(**values)
        runs = []
        for _ in range(1 if not rows else REPEATS):  # the first solve (assembly included) happens once
            started = time.perf_counter()
            result = cp.prog.solve()
            runs.append((time.perf_counter() - started, result))
        wall, result = min(runs, key=lambda run: run[0])
        t = result.timings
        resolve = t["compile"] + t["solver_call"] + t["assemble"]
        rows.append((gamma, result.status, wall, result.solve_time, resolve, t["postprocess"]))
    return rows


REPEATS = 5


def rebuild_cost(loop, global_: bool, x0: bool) -> tuple[float, float]:
    """(build_program seconds, conic assembly seconds) of a fresh composite program: the per-step cost
    a bisection without a shared structure would add (best of REPEATS)."""
    from certify.sos.lowering import compile_program

    best = (float("inf"), float("inf"))
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        cp = build_program(loop, x0=x0, global_=global_)
        built = time.perf_counter() - t0
        comp = compile_program(cp.prog)
        best = min(best, (built, comp.assemble_time))
    return best


def bisection_family(name: str):
    """find_gamma_min on ``name``; returns (the ProgramFamily of each composite program it solved, GammaResult).

    The search builds its programs inside; they are captured by wrapping build_program (instrumentation
    of this benchmark only)."""
    problem = load_problem(f"problems/{name}.toml")
    nf = normal_form(problem)
    certificate = certify_problem(problem, nf=nf)
    built, original = [], search.build_program
    search.build_program = lambda *args, **kwargs: built.append(original(*args, **kwargs)) or built[-1]
    try:
        result = find_gamma_min(nf, certificate)
    finally:
        search.build_program = original
    loop = closed_loop(nf, certificate)
    return [cp.prog.family for cp in built if cp.prog.family is not None], result, loop


def _gamma_of(values: dict, loop) -> float:
    """gamma from the program parameters s^k = (gamma / gamma_ref)^k (certify.gamma.composite.solve_at)."""
    k = next(k for k in loop.powers if k and param_name(k) in values)
    return loop.gamma_ref * values[param_name(k)] ** (1.0 / k)


def family_lines(name: str, global_: bool, x0: bool) -> list[str]:
    """The bisection's solves from its ProgramFamily history (one row per gamma step: a step solves the
    program once per setting of its grid, e.g. the x0 target's doublings or the S-procedure's tau2 values),
    and the rebuild each solve avoids."""
    families, result, loop = bisection_family(name)
    build_s, assemble_s = rebuild_cost(loop, global_, x0)
    history = [h for fam in families for h in fam.history]
    steps: list[list] = []
    for h in history:
        gamma = _gamma_of(h.values, loop)
        if not steps or abs(steps[-1][0] - gamma) > 1e-12 * max(1.0, gamma):
            steps.append([gamma, []])
        steps[-1][1].append(h)
    lines = [f"#### {name}: the bisection itself (find_gamma_min: gamma_min = {result.gamma_min:.4g}), from its "
             "ProgramFamily's history", "",
             "| step | gamma | solves | feasible | solver | solver (ms, sum) | wall (ms, sum) | wall / solver (median solve) |",
             "|---|---|---|---|---|---|---|---|"]
    for i, (gamma, hs) in enumerate(steps):
        ratios = sorted(h.wall / max(h.solver_time, 1e-9) for h in hs)
        lines.append(f"| {i} | {gamma:.4g} | {len(hs)} | {sum(h.status == 'feasible' for h in hs)} | "
                     f"{', '.join(sorted({h.solver for h in hs}))} | {sum(h.solver_time for h in hs) * 1e3:.2f} | "
                     f"{sum(h.wall for h in hs) * 1e3:.2f} | {ratios[len(ratios) // 2]:.2f} |")
    rest = history[1:]
    if rest:
        walls = sorted(h.wall for h in rest)
        solvers = sorted(h.solver_time for h in rest)
        ratios = sorted(h.wall / max(h.solver_time, 1e-9) for h in rest)
        median_wall = walls[len(walls) // 2]
        lines += ["", f"{len(history)} solves of one structure ({', '.join(sorted({h.solver for h in history}))}); after "
                  f"the first: median wall {median_wall * 1e3:.2f} ms, median solver {solvers[len(solvers) // 2] * 1e3:.2f} "
                  f"ms, median wall / solver {ratios[len(ratios) // 2]:.2f} (wall: prog.solve, post-processing and sound "
                  f"verification included). A fresh program per solve would add {build_s * 1e3:.1f} ms (build_program) + "
                  f"{assemble_s * 1e3:.1f} ms (conic assembly), {(build_s + assemble_s) / median_wall:.1f}x the median "
                  f"re-solve's wall: what the shared structure saves. SCS warm starts: {sum(h.warm for h in rest)} of "
                  f"{len(rest)} (Clarabel, the solver here, has no warm start)."]
    return lines + [""]


def _ratio(value: float) -> str:
    """A worst ratio, or "- (no such step)" when no step of that kind ran (the worst starts at 0)."""
    return f"{value:.2f}" if value > 0 else "- (no such step)"


def main(argv=None) -> None:
    """``--out PATH``: write the section to PATH (a scratch copy) instead of results/benchmarks.md."""
    argv = sys.argv[1:] if argv is None else argv
    out = Path(argv[argv.index("--out") + 1]) if "--out" in argv else None
    lines = ["## gamma: bisection re-solves of the compiled composite program", "", machine_line(), ""]
    worst = 0.0
    worst_wall = {"feasible": 0.0, "other": 0.0}
    for name, gammas, global_, x0 in [
        ("linear-complex-pair", [5, 10, 7.07, 8.41, 9.17, 9.58, 9.37, 9.47, 20, 40], False, True),
        ("polynomial-duffing", [0.25, 0.5, 1, 2, 4, 8, 16], False, False),
    ]:
        rows = measure(name, gammas, global_, x0)
        first_wall, first_solver = rows[0][2], rows[0][3]
        lines += [f"### {name}", "", "| step | gamma | status | solver (ms) | re-solve (ms) | re-solve / solver | "
                  "post-processing + verification (ms) | wall (ms) | wall / solver |", "|---|---|---|---|---|---|---|---|---|"]
        for i, (gamma, status, wall, solver, resolve, post) in enumerate(rows):
            ratio = resolve / solver if solver > 0 else float("inf")
            if i:
                worst = max(worst, ratio)
                key = "feasible" if status == "feasible" else "other"
                worst_wall[key] = max(worst_wall[key], wall / solver)
            lines.append(f"| {i} | {gamma:g} | {status} | {solver * 1e3:.2f} | {resolve * 1e3:.2f} | {ratio:.2f} | "
                         f"{post * 1e3:.2f} | {wall * 1e3:.2f} | {wall / solver:.2f} |")
        lines += ["", f"first solve (assembly included): wall {first_wall * 1e3:.1f} ms, solver {first_solver * 1e3:.2f} ms", ""]
        lines += family_lines(name, global_, x0)
    lines += [f"Worst re-solve / solver ratio after the first step: {worst:.2f} (target <= 1.5).", "",
              f"Worst wall / solver ratio: {_ratio(worst_wall['other'])} on infeasible steps, {_ratio(worst_wall['feasible'])} on "
              "feasible ones, where certify.sos post-processes the solution (projection onto the identities) and "
              "re-verifies it soundly from plain numbers (Gram eigenvalues, residuals absorbed) before saying feasible.", "",
              "Re-solve = applying the new parameters to the assembled conic data (A(theta) = A_0 + sum theta_k A_k on "
              "a fixed sparsity pattern) + the Clarabel call; every step is the best of "
              f"{REPEATS} identical solves (the 2 cores are shared). The independent sampling + ipopt check of "
              "certify.gamma.search runs only after a feasible solve and is not part of these figures."]
    write_section("gamma", "\n".join(lines), **({"path": out} if out else {}))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
