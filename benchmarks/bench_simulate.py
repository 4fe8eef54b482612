"""Closed-loop steps per second: compiled casadi (RK4 + closed-form filter in one mapaccum graph)
vs scipy solve_ivp with a Python-callback controller, on the cart-pole filter loop.

Run from the repo root: ``python -m benchmarks.bench_simulate``. Both paths simulate the same
sampled-data loop (u from the min-norm CBF filter at t_k, held over dt = 1 ms) from the paper's
x0 = [0.1, pi/6, 0, 0]; the normal form and the graph construction are timed separately.
"""

from __future__ import annotations

import time

import numpy as np

from benchmarks._report import machine_line, write_section
from certify.validation.filters import build_controller
from certify.model.problem import load_problem
from certify.validation.simulate import compare, simulate

CASADI_HORIZON = 20.0   # 20 000 steps
SCIPY_HORIZON = 2.0     # 2 000 steps (scipy is slow; steps/s is per step)


def best_of(repeats: int, run):
    best, result = float("inf"), None
    for _ in range(repeats):
        start = time.perf_counter()
        result = run()
        best = min(best, time.perf_counter() - start)
    return best, result


def main() -> None:
    problem = load_problem("problems/cartpole-drag.toml")
    start = time.perf_counter()
    controller = build_controller(problem, "filter")
    setup = time.perf_counter() - start

    casadi_time, fast = best_of(3, lambda: simulate(problem, controller, t_final=CASADI_HORIZON))
    scipy_time, slow = best_of(1, lambda: simulate(problem, controller, t_final=SCIPY_HORIZON, method="scipy"))
    fast_steps, slow_steps = fast.steps, slow.steps
    casadi_rate, scipy_rate = fast_steps / casadi_time, slow_steps / scipy_time
    short = simulate(problem, controller, t_final=SCIPY_HORIZON)
    agreement = compare(short, slow)
    minphase = build_controller(problem, "minphase", gamma=10.0)
    mp_time, _ = best_of(3, lambda: simulate(problem, minphase, t_final=CASADI_HORIZON))

    mimo = load_problem("problems/cartpole-mimo.toml")
    qp = build_controller(mimo, "clf-cbf-qp")
    qp_time, qp_run = best_of(1, lambda: simulate(mimo, qp, t_final=2.0))

    lines = [
        "## simulate: closed-loop steps per second",
        "",
        machine_line(),
        "",
        "Cart-pole with drag, min-norm CBF filter (closed form), x0 = [0.1, pi/6, 0, 0], dt = 1 ms, "
        "u held over each period. Wall time of `simulate()` with a prebuilt controller (best of 3 for casadi), "
        f"normal form + controller construction excluded ({setup:.2f} s, once per problem).",
        "",
        "| path | steps | wall time [s] | steps/s |",
        "|---|---:|---:|---:|",
        f"| casadi RK4 + filter, one mapaccum graph per 2000 steps | {fast_steps} | {casadi_time:.3f} | "
        f"{casadi_rate:,.0f} |",
        f"| scipy solve_ivp (DOP853, rtol 1e-10) per period, Python-callback filter | {slow_steps} | "
        f"{scipy_time:.3f} | {scipy_rate:,.0f} |",
        f"| casadi, min-phase law gamma = 10 (same loop) | {fast_steps} | {mp_time:.3f} | "
        f"{fast_steps / mp_time:,.0f} |",
        f"| casadi RK4 + Clarabel QP stepped from Python (cart-pole MIMO CLF-CBF-QP) | {qp_run.steps} | "
        f"{qp_time:.3f} | {qp_run.steps / qp_time:,.0f} |",
        "",
        f"**Speed-up casadi / scipy: {casadi_rate / scipy_rate:,.0f}x** (target >= 50x). "
        f"Agreement over the first {agreement['samples']} samples: max |x_casadi - x_scipy| = "
        f"{agreement['max_abs']:.2e}.",
    ]
    markdown = "\n".join(lines)
    write_section("simulate", markdown)
    print(markdown)


if __name__ == "__main__":
    main()
