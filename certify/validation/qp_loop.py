"""The closed loop of a QP filter compiled into one casadi graph (``simulate(method="casadi")``).

One control period x_k -> x_{k+1} is: the QP data at x_k (the controller's ``qp_data``), the
exact active-set solution of the filter QP (certify.validation.active_set), and one RK4 step with
u_k held. The horizon runs as ``Function.mapaccum`` over chunks, as for closed-form laws. The graph
also returns ``ok`` per period: 1 when an active set passed its KKT check, which is exactly when
the controller's own ``solve_qp`` takes that solution. At a period with ``ok = 0`` (an infeasible
QP, a dropped hard CLF, a degenerate one) the run steps from Python from there, calling the
controller's ``solve_qp`` (Clarabel and the controller's fallbacks, unchanged) whenever the
active set does not pass, and returns to the compiled chunks after RESUME_AFTER periods in a row
that it passed.
"""

from __future__ import annotations

from collections.abc import Callable

import casadi
import numpy as np

from certify.validation.active_set import QPShape, box_pattern, filter_qp_function, stack_data
from certify.validation.bounded import SaturatedController
from certify.validation.filters import Controller

RESUME_AFTER = 20
"""Periods in a row solved by the active set after which a Python stretch returns to the compiled chunks."""


def compiled_qp_step(controller: Controller, rk4: casadi.Function) -> casadi.Function | None:
    """x_k -> (x_{k+1}, u_k, ok) for a QP controller (None for a closed-form law or another kind of QP).

    Only the two QP kinds whose first solve is the plain filter QP are compiled: ``Controller`` (the
    [filter] equalities, a CLF; no box) and ``SaturatedController`` (the same with the input box)."""
    if controller.qp_data is None or type(controller) not in (Controller, SaturatedController):
        return None
    box = (np.array(controller.low), np.array(controller.high)) if isinstance(controller, SaturatedController) \
        else None
    system = controller.system
    m = system.problem.m
    x = system.x_sx
    stacked = controller.qp_data(x)
    part = {key: stacked[lo:hi] for key, (lo, hi) in controller.qp_layout.items()}
    clf = "V" in part
    p = part["e0"].numel()
    shape = QPShape(m, p, clf, clf and controller.clf_relaxed, box_pattern(box))

    def entries(key: str) -> list:
        return [part[key][i] for i in range(part[key].numel())]

    values = stack_data(entries("u_ref"), part["mu0"][0], entries("a"), entries("E"), entries("e0"),
                        part["V"][0] if clf else None, part["LfV"][0] if clf else None,
                        entries("LgV") if clf else None, controller.clf_rate, controller.slack_weight, box)
    function = filter_qp_function(shape)
    if function is None:  # too many active sets to enumerate: Clarabel at every period, from Python
        return None
    z, ok = function(casadi.vertcat(*values))
    u = z[:m]
    return casadi.Function("qp_closed_loop", [x], [rk4(x, u), u, ok])


def run_compiled_qp(controller: Controller, step: casadi.Function, rk4: casadi.Function, x0: np.ndarray, steps: int,
                    dt: float, bound: float, chunk: int, progress: Callable[[float, float], None] | None,
                    ) -> tuple[np.ndarray, np.ndarray, list[tuple[float, str]]]:
    """(xs, us, statuses) as ``simulate._run_python_steps`` returns them, with compiled chunks where possible."""
    n, m = controller.system.problem.n, controller.system.problem.m
    xs = np.empty((steps + 1, n))
    us = np.empty((steps, m))
    xs[0] = x0
    statuses: list[tuple[float, str]] = []
    compiled: dict[int, casadi.Function] = {}
    k = 0
    while k < steps:
        size = min(chunk, steps - k)
        if size not in compiled:
            compiled[size] = step.mapaccum(size)
        X, U, OK = compiled[size](xs[k])
        passed = np.asarray(OK).ravel() > 0.5
        good = int(np.argmin(passed)) if not passed.all() else size
        xs[k + 1:k + 1 + good] = np.asarray(X).T[:good]
        us[k:k + good] = np.asarray(U).T.reshape(size, m)[:good]
        bad = _first_bad(xs[k + 1:k + 1 + good], bound)
        if bad is not None:
            return xs[:k + bad + 2], us[:k + bad + 1], statuses
        k += good
        if k < steps and good < size:
            k, stop = _python_stretch(controller, step, rk4, xs, us, k, steps, dt, bound, statuses)
            if stop is not None:
                return xs[:stop + 1], us[:stop], statuses
        if progress is not None:
            progress(k * dt, steps * dt)
    return xs, us, statuses


def _python_stretch(controller, step, rk4, xs, us, k, steps, dt, bound, statuses) -> tuple[int, int | None]:
    """Periods from k stepped one by one until RESUME_AFTER in a row pass the active set: (next k, stop or None).

    ``stop`` is the length of the run when it ends here (a non-finite input, or a blow-up)."""
    streak = 0
    while k < steps and streak < RESUME_AFTER:
        x = xs[k]
        x_next, u, ok = step(x)
        if float(ok) > 0.5:
            streak += 1
            u = np.asarray(u, dtype=float).ravel()
            xs[k + 1] = np.asarray(x_next, dtype=float).ravel()
        else:
            streak = 0
            outcome = controller.solve_qp(x)
            u = outcome.u
            if outcome.status != "solved":
                statuses.append((k * dt, outcome.status))
                if not np.all(np.isfinite(u)):
                    return k, k
            xs[k + 1] = np.asarray(rk4(x, u), dtype=float).ravel()
        us[k] = u
        if not np.all(np.isfinite(xs[k + 1])) or np.max(np.abs(xs[k + 1])) > bound:
            return k + 1, k + 1
        k += 1
    return k, None


def _first_bad(block: np.ndarray, bound: float) -> int | None:
    """Index of the first row of ``block`` that is not finite or beyond ``bound`` (None: all fine)."""
    bad = ~np.all(np.isfinite(block), axis=1) | (np.max(np.abs(np.nan_to_num(block, nan=np.inf)), axis=1) > bound)
    index = np.flatnonzero(bad)
    return int(index[0]) if index.size else None
