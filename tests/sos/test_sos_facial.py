"""Facial reduction (certify/sos/facial.py): Gram rows the identities force to zero leave the program.

Truths by hand: a PSD Gram matrix with a zero diagonal entry has a zero row, so a multiplier of degree 4
whose quartic part is constrained to vanish is an SOS of degree 2 (same optimum); and
max gamma s.t. 1 + x^2 - gamma - s SOS, s SOS, has gamma* = 1 (at x = 0: gamma <= 1 - s(0) <= 1; s = 0 attains it).
"""

import numpy as np
import pytest

from certify.sos import Polynomial, SOSProgram, verify
from certify.sos.conic import conic_form
from certify.sos.facial import reduce_form

V1 = ("x",)
V2 = ("x", "y")
(X1,) = Polynomial.variables_of(V1)
x, y = Polynomial.variables_of(V2)
SOLVERS = ["clarabel", "cvxopt", "scs"]


def quartic_part_zero(prog, s, names):
    """add_equal: every degree-4 coefficient of s is 0, each read off as a 4th derivative at the origin."""
    n = len(names)
    exps = [(a, 4 - a) for a in range(5)] if n == 2 else [(4,)]
    for e in exps:
        d = s
        for var, times in zip(names, e):
            for _ in range(times):
                d = d.diff(var)
        prog.add_equal(d.subs({v: 0.0 for v in names}), Polynomial.zero(names))


def univariate(margin=None, gamma=None):
    """max gamma (or, with ``gamma`` given, feasibility) s.t. 1 + x^2 - gamma - s SOS, s of degree 4, quartic part 0."""
    prog = SOSProgram(V1)
    g = prog.scalar("gamma") if gamma is None else gamma
    s, _ = prog.sos_poly(4, name="s", margin=margin)  # basis 1, x, x^2: one 3 x 3 PSD block
    quartic_part_zero(prog, s, V1)
    prog.add_sos(1 + X1**2 - g - s, name="main")
    if gamma is None:
        prog.maximize(g)
    return prog


def vdp(degree):
    """Van der Pol ROA, (V - rho)|x|^2 - s Vdot SOS; s of degree 4 has its quartic part forced to 0."""
    f = [-y, x + (x**2 - 1) * y]
    v = 1.5 * x**2 - x * y + y**2
    vdot = Polynomial.sum([v.diff(i) * fi for i, fi in enumerate(f)], V2)
    prog = SOSProgram(V2)
    rho = prog.scalar("rho")
    s, _ = prog.sos_poly(degree, name="s")
    if degree == 4:
        quartic_part_zero(prog, s, V2)
    prog.add_sos((v - rho) * (x**2 + y**2) - s * vdot, name="roa")
    prog.maximize(rho)
    return prog


def test_forced_rows_are_found_to_a_fixed_point():
    prog = univariate()
    _, red = reduce_form(prog, conic_form(prog))
    s_block = next(b for b in prog.blocks if b.name.startswith("s"))
    # x^4: Q22 = 0 forces the row of x^2; nothing forces 1 or x
    assert red.kept[s_block.index].tolist() == [True, True, False]
    # the 2D case needs the fixed point: Q[xy,xy] appears only with Q[x^2,y^2] until x^2 is gone
    prog = vdp(4)
    _, red = reduce_form(prog, conic_form(prog))
    s_block = next(b for b in prog.blocks if b.name.startswith("s"))
    assert s_block.size == 6 and np.count_nonzero(red.kept[s_block.index]) <= 3


@pytest.mark.parametrize("solver", SOLVERS)
def test_reduced_program_has_the_hand_optimum_and_a_sound_certificate(solver):
    r = univariate().solve(time_limit=30, solver=solver)
    assert r.status == "feasible", r.message
    assert r.objective == pytest.approx(1.0, abs=1e-5)
    # an interior point (gamma = 1/2): the float sound test passes on the reduced basis
    r = univariate(gamma=0.5).solve(time_limit=30, solver=solver)
    assert r.status == "feasible" and r.verification.sound_passed, r.message
    data = r.certificate_data()
    assert verify(data).passed  # re-checked from the plain numbers (the dropped row is not in the basis)
    s_gram = next(g for g in data["grams"] if g["name"].startswith("s"))
    assert len(s_gram["basis"]) == 2


@pytest.mark.parametrize("solver", SOLVERS)
def test_degree_four_multiplier_with_zero_quartic_part_equals_degree_two(solver):
    four = vdp(4).solve(time_limit=30, solver=solver)
    two = vdp(2).solve(time_limit=30, solver="clarabel")
    assert four.status == two.status == "feasible", (four.message, two.message)
    assert four.objective == pytest.approx(two.objective, rel=1e-5)
    assert four.objective == pytest.approx(2.30448, rel=1e-4)


def test_no_reduction_when_a_sign_mix_or_a_margin_or_a_parameter_is_involved():
    prog = SOSProgram(V1)
    s, _ = prog.sos_poly(4, name="s")
    # Q00 - Q22 = 0: terms of both signs force nothing
    d4 = s.diff("x").diff("x").diff("x").diff("x").subs({"x": 0.0}) / 24.0  # Q22
    d0 = s.subs({"x": 0.0})  # Q00
    prog.add_equal(d0 - d4, Polynomial.zero(V1))
    prog.add_sos(1 + X1**2 + X1**4 - s)  # x^4: 1 - Q22 - M22 = 0 has a constant, forces nothing
    _, red = reduce_form(prog, conic_form(prog))
    assert not red.kept
    # a margin on the block: Q22 >= margin, the identity makes the program infeasible, not reducible
    _, red = reduce_form(univariate(margin=1e-3), conic_form(univariate(margin=1e-3)))
    assert not red.kept
    # a parameter in the forcing identity: left alone (the form is reduced once for all parameter values)
    prog = SOSProgram(V1)
    t = prog.parameter("t", 1.0)
    s, _ = prog.sos_poly(4, name="s")
    prog.add_equal(t * s.diff("x").diff("x").diff("x").diff("x").subs({"x": 0.0}), Polynomial.zero(V1))
    prog.add_sos(1 + X1**2 + X1**4 - s)
    _, red = reduce_form(prog, conic_form(prog))
    assert not red.kept


def test_margin_program_stays_infeasible():
    # Q22 >= 1e-3 and Q22 = 0: infeasible, and the reduction must not hide it
    r = univariate(margin=1e-3).solve(time_limit=30, solver="clarabel")
    assert r.status == "infeasible", r.message


def test_proof_margin_holds_on_the_face():
    # the portfolio's margin re-solve (Q >= margin I to move a boundary optimum inside the cone) applies the
    # margin on the kept rows only: rows the identities force to 0 cannot be >= margin
    prog = univariate(margin=1e-3)
    _, red = reduce_form(prog, conic_form(prog), face_margins=True)
    s_block = next(b for b in prog.blocks if b.name.startswith("s"))
    assert red.kept[s_block.index].tolist() == [True, True, False]


def test_first_order_solution_of_a_reduced_program_is_proved():
    from certify.sos.portfolio import proven

    prog = vdp(4)
    prog.verification_level = "numerical"
    r = prog.solve(time_limit=30, solver="scs")
    assert proven(r), r.message
    assert r.objective == pytest.approx(2.30448, rel=1e-3)
