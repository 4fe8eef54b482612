"""The SDPA back end (optional sdpa-python): a child process that a bad program cannot take down, and
no verdict from SDPA's infeasibility claims. Agreement with the other back ends on every cone kind, with
parameters, and the hand minimum are in test_sos_portfolio.py (SOLVERS includes "sdpa" when installed)."""

import os
import time

import numpy as np
import pytest

from certify.errors import CertifyError
from certify.sos import Polynomial, SOSProgram
from certify.sos.lowering import check_solver, run_solver

pytest.importorskip("sdpap")

from certify.sos.sdpa import DEFAULT_OPTIONS, sdpa_problem, solve_in_child  # noqa: E402

V2 = ("x", "y")
x, y = Polynomial.variables_of(V2)
MOTZKIN = x**4 * y**2 + x**2 * y**4 - 3 * x**2 * y**2 + 1


def _exits(conn, *args):
    os._exit(3)  # what SDPA's exit() on malformed input does to its process


def _hangs(conn, *args):
    time.sleep(30)


def quartic():
    prog = SOSProgram(V2)
    g = prog.scalar("gamma")
    prog.add_sos(x**4 + y**4 - 4 * x * y + 1 - g)
    prog.maximize(g)
    prog.solve(solver="clarabel")  # compiles the conic form
    return prog


def test_a_child_that_exits_or_hangs_leaves_certify_running():
    a, b, c, _, dims, _ = sdpa_problem(quartic()._compiled.form, np.zeros(0))
    answer, code, _ = solve_in_child(a, b, c, dims, DEFAULT_OPTIONS, 10.0, target=_exits)
    assert answer is None and code == 3
    t0 = time.perf_counter()
    answer, _, seconds = solve_in_child(a, b, c, dims, DEFAULT_OPTIONS, 0.5, target=_hangs)
    assert answer is None and seconds < 5 and time.perf_counter() - t0 < 5


def test_malformed_input_is_an_error_message_not_a_crash():
    a, b, c, _, (nf, nl, blocks), _ = sdpa_problem(quartic()._compiled.form, np.zeros(0))
    answer, _, _ = solve_in_child(a, b, c, (nf, nl, blocks + (3,)), DEFAULT_OPTIONS, 10.0)  # K larger than A
    assert answer is None or "error" in answer


def test_sdpa_infeasibility_claim_is_not_a_verdict():
    prog = SOSProgram(V2)
    prog.add_sos(MOTZKIN)  # not SOS (Motzkin): infeasible
    r = prog.solve(time_limit=30, solver="sdpa")
    assert r.status == "infeasible" and r.solver_choice.solver in ("clarabel", "cvxopt"), r.message
    raw = run_solver(prog._compiled, np.zeros(0), time_limit=30, verbose=False, options={}, solver="sdpa")
    assert raw.cvx_status != "infeasible" and raw.z is None


def test_sdpa_solution_is_the_conic_form_solution():
    prog = quartic()
    raw = run_solver(prog._compiled, np.zeros(0), time_limit=30, verbose=False, options={}, solver="sdpa")
    form = prog._compiled.form
    x_full = np.zeros(form.nx)
    x_full[: form.nz] = raw.z
    s = form.rhs(np.zeros(0)) - form.matrix(np.zeros(0)) @ x_full
    zero = form.cones[0][1]
    assert np.abs(s[:zero]).max() < 1e-7  # the identities hold at SDPA's point
    assert raw.objective == pytest.approx(1.0, abs=1e-6)  # min -gamma = 1: the quartic's minimum is -1


def test_missing_package_is_a_clear_message(monkeypatch):
    import certify.sos.sdpa as sdpa

    monkeypatch.setattr(sdpa, "sdpa_available", lambda: False)
    with pytest.raises(CertifyError, match="sdpa-python"):
        check_solver("sdpa", None)
