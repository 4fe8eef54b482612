"""Closed-loop steps per second: compiled casadi (RK4 + closed-form filter in one mapaccum graph)
vs scipy solve_ivp with a Python-callback controller, on the cart-pole filter loop; and the filter
QP per control period: Clarabel at every period (certify's path before the active set) against
the exact active-set step compiled into the loop (certify/validation/qp_loop.py), same run.

Run from the repo root: ``python -m benchmarks.bench_simulate``. Both paths simulate the same
sampled-data loop (u from the min-norm CBF filter at t_k, held over dt = 1 ms) from the paper's
x0 = [0.1, pi/6, 0, 0]; the normal form and the graph construction are timed separately.
"""

from __future__ import annotations

import contextlib
import time

import numpy as np

import certify.validation.filters as filters
import certify.validation.simulate as simulate_module
from benchmarks._report import machine_line, write_section
from certify.validation.active_set import active_set_filter_qp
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


def timed(run):
    """(wall seconds, CPU seconds of this process, result): CPU time is what a loaded machine does not inflate."""
    wall, cpu = time.perf_counter(), time.process_time()
    result = run()
    return time.perf_counter() - wall, time.process_time() - cpu, result


@contextlib.contextmanager
def clarabel_every_period():
    """certify's QP path before the active set: Python steps, Clarabel's solve at every control period."""
    solve, compiled = filters._solve_filter_qp, simulate_module.compiled_qp_step
    filters._solve_filter_qp, simulate_module.compiled_qp_step = filters._clarabel_filter_qp, lambda *_: None
    try:
        yield
    finally:
        filters._solve_filter_qp, simulate_module.compiled_qp_step = solve, compiled


QP_LOOPS = (("linear-mimo", "filter", 20.0), ("cartpole-mimo", "designed", 15.0), ("cartpole-mimo", "clf-cbf-qp", 15.0))
"""(problem, controller, horizon): the QP filters `certify run problems/` simulates, at their run's horizon."""


def qp_step_rows() -> list[str]:
    """One QP alone (at the states of a run) and the whole closed loop: Clarabel per period vs the active set."""
    rows = []
    for name, law, horizon in QP_LOOPS:
        problem = load_problem(f"problems/{name}.toml")
        control = build_controller(problem, law)
        simulate(problem, control, t_final=0.01)  # builds (and caches) the graphs
        new_wall, new_cpu, new = timed(lambda: simulate(problem, control, t_final=horizon))
        with clarabel_every_period():
            old_wall, old_cpu, old = timed(lambda: simulate(problem, control, t_final=horizon))
        states = new.x[:: max(1, new.steps // 2000)][:2000]
        datas = [control.unpack(np.asarray(control.qp_data(x)).ravel()) for x in states]
        rate, relaxed, weight = control.clf_rate, control.clf_relaxed, control.slack_weight
        _, clarabel_cpu, _ = timed(lambda: [filters._clarabel_filter_qp(d, rate, relaxed, weight) for d in datas])
        _, active_cpu, solutions = timed(lambda: [active_set_filter_qp(d, rate, relaxed, weight) for d in datas])
        passed = sum(ok for _, ok in solutions)
        agreement = compare(new, old)
        rows.append(
            f"| {name} `{law}` | {new.steps} | {old_wall:.2f} / {old_cpu:.2f} | {new_wall:.3f} / {new_cpu:.3f} | "
            f"{old_cpu / new_cpu:,.0f}x | {agreement['max_rel']:.1e} | {1e6 * clarabel_cpu / len(datas):,.0f} | "
            f"{1e6 * active_cpu / len(datas):,.0f} | {clarabel_cpu / active_cpu:,.1f}x | {passed}/{len(datas)} |")
    return rows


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
        f"| casadi RK4 + active-set QP in one graph (cart-pole MIMO CLF-CBF-QP) | {qp_run.steps} | "
        f"{qp_time:.3f} | {qp_run.steps / qp_time:,.0f} |",
        "",
        f"**Speed-up casadi / scipy: {casadi_rate / scipy_rate:,.0f}x** (target >= 50x). "
        f"Agreement over the first {agreement['samples']} samples: max |x_casadi - x_scipy| = "
        f"{agreement['max_abs']:.2e}.",
        "",
        "### The filter QP per control period: Clarabel vs the exact active-set step",
        "",
        "Same run, same prebuilt controller, dt = 1 ms. Closed loop: `simulate()` with Clarabel's solve at every "
        "period, stepped from Python (certify's path before the active set), against the default path (QP data, "
        "the active-set solution and RK4 in one casadi graph, `mapaccum` over 2000-step chunks; "
        "certify/validation/qp_loop.py); wall / CPU seconds of this process; agreement = max |x_new - x_old| "
        "relative to max(1, |x|) over every sample. One QP: the QPs at up to 2000 states of that run, solved one "
        "call at a time from Python (numeric evaluation of the same active-set graph vs Clarabel), CPU "
        "microseconds per QP; 'passed' = QPs whose active set passed its KKT check (the others go to Clarabel).",
        "",
        "| QP filter | steps | Clarabel per period: wall / CPU [s] | active set compiled: wall / CPU [s] | "
        "CPU ratio | agreement | one QP, Clarabel [us] | one QP, active set [us] | ratio | passed |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
        *qp_step_rows(),
    ]
    markdown = "\n".join(lines)
    write_section("simulate", markdown)
    print(markdown)


if __name__ == "__main__":
    main()
