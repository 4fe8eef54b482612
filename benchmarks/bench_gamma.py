"""Cost of the gamma_min bisection: each re-solve of the compiled composite program vs the first solve.

Run from the repo root: ``python -m benchmarks.bench_gamma``. Writes the ``gamma`` section of
results/benchmarks.md. Per step (best of REPEATS identical solves, the machine is shared):
the solver's own time; the re-solve proper (applying the new parameters to the assembled
conic data + the solver call); certify.sos's post-processing and sound verification; and the
wall time of ``prog.solve()``. Target: re-solve <= 1.5 x solver for every step after the first
(structure reused, no rebuild).
"""

from __future__ import annotations

import time

import numpy as np

from benchmarks._report import machine_line, write_section
from certify.gamma.closed_loop import closed_loop
from certify.gamma.composite import build_program, decay_rate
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


def main() -> None:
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
    lines += [f"Worst re-solve / solver ratio after the first step: {worst:.2f} (target <= 1.5).", "",
              f"Worst wall / solver ratio: {worst_wall['other']:.2f} on infeasible steps, {worst_wall['feasible']:.2f} on "
              "feasible ones, where certify.sos post-processes the solution (projection onto the identities) and "
              "re-verifies it soundly from plain numbers (Gram eigenvalues, residuals absorbed) before saying feasible.", "",
              "Re-solve = applying the new parameters to the assembled conic data (A(theta) = A_0 + sum theta_k A_k on "
              "a fixed sparsity pattern) + the Clarabel call; every step is the best of "
              f"{REPEATS} identical solves (the 2 cores are shared). The independent sampling + ipopt check of "
              "certify.gamma.search runs only after a feasible solve and is not part of these figures."]
    write_section("gamma", "\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
