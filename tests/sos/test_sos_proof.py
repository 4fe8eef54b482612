"""A CVXOPT or SCS solution becomes a proof only through the sound test, the exact rounding or the
margin re-solve (certify/sos/portfolio.py: ``_prove``); infeasibility only from an interior point.

Truths from outside certify: bounds worked by hand (39/16 on the line y = -x; the Motzkin
polynomial's minimum 0 at (1, 1)); x^4 - 1 < 0 at x = 0; x^4 + y^4 - 4xy + 1 = -1 at (1, 1).
"""

import time
from fractions import Fraction

import pytest

from certify.sos import Polynomial, SOSProgram, verify_exact
from certify.sos.portfolio import proven

x, y = Polynomial.variables_of(("x", "y"))


@pytest.mark.parametrize("solver", ["scs", "cvxopt"])
def test_boundary_solution_is_proved_by_the_margin_re_solve(solver):
    # max t with (x^2 + y^2 - 1)^2 + x y + 3 - t SOS: the optimal Gram is singular with a kernel that is
    # not a coordinate direction, so neither the float test nor the zero-diagonal rounding proves the
    # optimum; the kernel facial reduction or the margin re-solve does.
    prog = SOSProgram(("x", "y"))
    t = prog.scalar("t")
    prog.add_sos((x * x + y * y - 1) ** 2 + x * y + 3 - t, name="p")
    prog.maximize(t)
    r = prog.solve(time_limit=30, solver=solver)
    assert proven(r) and r.solver_choice.solver == solver, r.message
    data = r.certificate_data()
    # the kernel facial reduction (certify/sos/facial.py) proves the optimum itself; else the margin re-solve
    kernel = any("kernel direction" in n for n in data["exact"]["facial_reduction"])
    assert kernel or ("Gram margin" in r.message and "Gram margin" in r.solver_choice.reason)
    assert verify_exact(data).passed
    # by hand: on y = -x, p = 4u^2 - 5u + 4 (u = x^2), minimum 39/16, so every valid bound is <= 39/16
    bound = Fraction(data["exact"]["scalars"]["t"])
    assert 39 / 16 - 1e-4 < bound <= Fraction(39, 16)
    # the program itself is unchanged: a plain solve again has no margin
    assert all(b.margin == 0 for b in prog._blocks)


def test_first_order_numerical_pass_is_not_enough():
    # verification="numerical" accepts a toolbox-tolerance Gram; from SCS that is only a candidate: the
    # result must carry the sound test or an exact certificate. Motzkin's minimum is 0 (at (1, 1)).
    motzkin = x**4 * y**2 + x**2 * y**4 - 3 * x**2 * y**2 + 1
    prog = SOSProgram(("x", "y"), verification="numerical")
    g = prog.scalar("gamma")
    prog.add_sos((motzkin - g) * (x * x + y * y + 1))
    prog.maximize(g)
    r = prog.solve(time_limit=30, solver="scs")
    assert proven(r), r.message
    if r.verification.level == "exact":
        data = r.certificate_data()
        assert verify_exact(data).passed
        assert -1e-4 < Fraction(data["exact"]["scalars"]["gamma"]) <= 0
        assert r.objective == float(Fraction(data["exact"]["scalars"]["gamma"]))  # the bound proved, not the float one
    else:
        assert -1e-4 < r.objective <= 1e-9


@pytest.mark.parametrize("case", ["x^4 - 1", "bound exceeded"])
def test_infeasible_first_order_program_is_decided_in_bounded_time(case):
    prog = SOSProgram(("x", "y"))
    if case == "x^4 - 1":
        prog.add_sos(x**4 - 1)  # -1 at x = 0: not even nonnegative
    else:
        g = prog.scalar("gamma")  # min of x^4 + y^4 - 4xy + 1 is -1 (at (1, 1)), so gamma >= -1/2 is infeasible
        prog.add_sos(x**4 + y**4 - 4 * x * y + 1 - g)
        prog.add_ge(g, -0.5)
        prog.maximize(g)
    start = time.process_time()  # CPU time, so a loaded machine or a parallel test worker does not count
    r = prog.solve(time_limit=20, solver="scs")
    assert r.status == "infeasible" and r.solver_choice.solver in ("clarabel", "cvxopt"), r.message
    assert time.process_time() - start < 15
