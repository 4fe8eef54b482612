"""Clarabel reads A and P from plain lists (certify.sos.lowering._CscLists), not from a scipy matrix.

Truths established outside the code under test: scipy's own canonical-format check on the same pattern,
and Clarabel's solve of the scipy matrix, which the list path must reproduce bit for bit.
"""

from __future__ import annotations

import clarabel
import numpy as np
import pytest
import scipy.sparse as sp

from certify.sos import Polynomial, SOSProgram
from certify.sos.lowering import _clarabel_matrix, _clarabel_settings, compile_program


def _motzkin():
    names = ("x", "y")
    x, y = Polynomial.variables_of(names)
    prog = SOSProgram(names, verification="numerical")
    g = prog.scalar("g")
    m = x**4 * y**2 + x**2 * y**4 - 3.0 * x**2 * y**2 + 1.0
    prog.add_sos((m - g) * (x * x + y * y + 1.0))
    prog.maximize(g)
    return prog


def _roa_top():
    """A degree-4 multiplier whose quartic part is fixed at 0: the facial reduction restricts the form."""
    names = ("x", "y")
    x, y = Polynomial.variables_of(names)
    prog = SOSProgram(names, verification="numerical")
    v = 1.5 * x * x - x * y + y * y
    vdot = v.diff("x") * (-1.0 * y) + v.diff("y") * (x + (x * x - 1.0) * y)
    g = prog.scalar("g")
    s, _ = prog.sos_poly(4)
    for a in range(5):
        d = s
        for var, times in (("x", a), ("y", 4 - a)):
            for _ in range(times):
                d = d.diff(var)
        prog.add_equal(d.subs({"x": 0.0, "y": 0.0}), Polynomial.zero(names))
    prog.add_sos((v - g) * (x * x + y * y) - s * vdot)
    prog.maximize(g)
    return prog


def _mixed_cones():
    """Nonnegative, second-order and PSD cones and a parameter in one form."""
    names = ("x", "y")
    x, y = Polynomial.variables_of(names)
    prog = SOSProgram(names, verification="numerical")
    t = prog.parameter("t", 0.5)
    g = prog.scalar("g")
    prog.add_sos(x**4 + y**4 + 1.0 - g * t, cone="dsos")
    prog.add_sos(x * x + y * y + 2.0 - g, cone="sdsos")
    prog.add_sos(x**4 - x * x * y + y**4 + 1.0 - g)
    prog.maximize(g)
    return prog


@pytest.mark.parametrize("build", [_motzkin, _roa_top, _mixed_cones])
def test_clarabel_on_lists_solves_exactly_as_on_the_scipy_matrix(build):
    prog = build()
    comp = compile_program(prog)
    assert (comp.reduction.removed > 0) == (build is _roa_top)  # the restricted form is covered too
    form, theta = comp.form, prog._theta()
    a = form.matrix(theta)
    assert sp.csc_matrix(a).has_canonical_format  # scipy's own check of what _CscLists declares
    lists = _clarabel_matrix(form, theta)
    assert lists.nnz == a.nnz and lists.shape == a.shape
    assert lists.indptr == a.indptr.tolist() and lists.indices == a.indices.tolist()
    assert np.array_equal(np.array(lists.data), a.data)
    q, _ = form.cost(theta)
    b = form.rhs(theta)
    cones = comp.cache["clarabel_cones"]
    settings = _clarabel_settings(10.0, False, {})
    ref = clarabel.DefaultSolver(sp.csc_matrix((form.nx, form.nx)), q, a, b, cones, settings).solve()
    got = clarabel.DefaultSolver(comp.cache["p_zero"], q.tolist(), lists, b.tolist(), cones, settings).solve()
    assert str(ref.status) == str(got.status) == "Solved"
    assert ref.iterations == got.iterations
    assert np.array_equal(np.array(ref.x), np.array(got.x))
    assert np.array_equal(np.array(ref.z), np.array(got.z))


def test_the_program_solves_through_the_list_path():
    r = _motzkin().solve(solver="clarabel")
    assert r.status == "feasible"
    assert r.objective == pytest.approx(0.0, abs=1e-6)  # the Motzkin polynomial's minimum is 0 (at |x| = |y| = 1)


def _lyapunov_3state():
    """Quartic Lyapunov V of a 3-state cubic system: PSD blocks 9 and 19, under CLARABEL_SERIAL_BLOCK."""
    names = ("x1", "x2", "x3")
    x1, x2, x3 = Polynomial.variables_of(names)
    f = [-x1 - x1**3 + x2 * x3 + x2**2, -x2 - x2**3 - x1 * x3 - x1 * x2, -x3 - x3**3]
    prog = SOSProgram(names, verification="numerical")
    v = prog.free_poly(4, min_degree=2)
    n2 = x1 * x1 + x2 * x2 + x3 * x3
    prog.add_sos(v - 0.01 * n2)
    prog.add_sos(-(v.diff("x1") * f[0] + v.diff("x2") * f[1] + v.diff("x3") * f[2]) - 0.01 * n2)
    return prog


def test_small_blocks_run_clarabel_on_one_thread_with_the_same_iterates():
    from certify.sos.lowering import CLARABEL_SERIAL_BLOCK

    assert _clarabel_settings(10.0, False, {}, CLARABEL_SERIAL_BLOCK).max_threads == 1
    assert _clarabel_settings(10.0, False, {}, CLARABEL_SERIAL_BLOCK + 1).max_threads == clarabel.DefaultSettings().max_threads
    assert _clarabel_settings(10.0, False, {"max_threads": 2}, 5).max_threads == 2  # the caller's option wins
    prog = _lyapunov_3state()
    comp = compile_program(prog)
    assert max(n for kind, n in comp.form.cones if kind == "psd") == 19
    form, theta = comp.form, prog._theta()
    q, _ = form.cost(theta)
    args = (comp.cache["p_zero"], q.tolist(), _clarabel_matrix(form, theta), form.rhs(theta).tolist(), comp.cache["clarabel_cones"])
    every_core = clarabel.DefaultSolver(*args, _clarabel_settings(10.0, False, {"max_threads": 0}, 19)).solve()
    one = clarabel.DefaultSolver(*args, _clarabel_settings(10.0, False, {}, 19)).solve()
    assert str(one.status) == "Solved" and one.iterations == every_core.iterations
    assert np.array_equal(np.array(one.x), np.array(every_core.x))  # the thread count changes the time, not the iterates
    r = prog.solve(solver="clarabel")
    assert r.status == "feasible"
