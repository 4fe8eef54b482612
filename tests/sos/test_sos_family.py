"""ProgramFamily: one structure, many parameter values; SCS warm-started and its factorisation kept.

Truth by hand: x^4 + y^4 - 4xy + 1 - gamma = (x^2 - 1)^2 + (y^2 - 1)^2 + 2(x - y)^2 + (-1 - gamma), so it is
SOS for gamma <= -1 and not for gamma > -1 (its value at (1, 1) is -1 - gamma < 0).
"""

import pytest

from certify.sos import Polynomial, ProgramFamily, SOSProgram

V2 = ("x", "y")
x, y = Polynomial.variables_of(V2)
P = x**4 + y**4 - 4 * x * y + 1
LEVELS = [-3.0, -2.0, -1.5, -1.1, -0.5]
EXPECTED = ["feasible"] * 4 + ["infeasible"]


def level_program():
    prog = SOSProgram(V2)
    g = prog.parameter("gamma", LEVELS[0])
    prog.add_sos(P - g)
    return prog


@pytest.mark.parametrize("solver", ["scs", "clarabel", "auto"])
def test_family_decides_each_level_as_the_hand_analysis(solver):
    fam = ProgramFamily(level_program(), solver=solver, time_limit=30)
    statuses = [fam.solve(gamma=v).status for v in LEVELS]
    assert statuses == EXPECTED
    assert fam.prog._compiled.solves >= len(LEVELS)  # one structure: compiled once, solved per level
    t = fam.timings()
    assert t["solves"] == len(LEVELS) and t["resolve_wall"] > 0
    if solver == "scs":  # every SCS re-solve after a SCS solution started warm
        assert all(h.warm for h in fam.history[1:4])
        assert fam.history[-1].solver != "scs"  # infeasibility decided by an interior-point method


def test_scs_keeps_its_factorisation_when_only_b_and_c_change():
    prog = level_program()
    fam = ProgramFamily(prog, solver="scs", time_limit=30)
    fam.solve(gamma=-3.0)
    first = prog._compiled.cache["scs_solver"][1]
    fam.solve(gamma=-2.0)
    assert prog._compiled.cache["scs_solver"][1] is first


def test_a_parameter_in_the_matrix_rebuilds_scs_and_stays_correct():
    # t multiplies the decision polynomial s: A depends on t, so no reuse; t * s - (x^2 + 1) SOS with s SOS of
    # degree 2 is feasible for every t > 0 (s = (x^2 + 1) / t), so each level is feasible.
    prog = SOSProgram(("x",))
    (x1,) = Polynomial.variables_of(("x",))
    t = prog.parameter("t", 1.0)
    s, _ = prog.sos_poly(2)
    prog.add_sos(t * s - (x1**2 + 1))
    prog.add_sos(10 - s.subs({"x": 0.0}))  # keeps s bounded at 0
    fam = ProgramFamily(prog, solver="scs", time_limit=30)
    assert [fam.solve(t=v).status for v in (1.0, 2.0, 0.5)] == ["feasible"] * 3
    assert "scs_solver" not in prog._compiled.cache


@pytest.mark.parametrize("solver", ["scs", "clarabel"])
def test_an_attached_program_records_every_solve_whoever_calls_it(solver):
    # a caller that re-solves through prog.solve with its own settings (as certify.gamma's bisection does)
    prog = level_program()
    fam = ProgramFamily.attach(prog)
    assert ProgramFamily.of(prog) is fam  # attached once, found again
    statuses = []
    for v in LEVELS:
        prog.set_parameters(gamma=v)
        statuses.append(prog.solve(time_limit=30, solver=solver).status)
    assert statuses == EXPECTED
    assert [h.values["gamma"] for h in fam.history] == LEVELS
    assert [h.status for h in fam.history] == EXPECTED
    if solver == "scs":
        assert all(h.warm for h in fam.history[1:4])
    else:  # Clarabel has no warm start
        assert not any(h.warm for h in fam.history)
    fam.solve(gamma=-2.0)  # the family's own solve is recorded once, not twice
    assert len(fam.history) == len(LEVELS) + 1


def test_attaching_changes_no_clarabel_result():
    plain, attached = level_program(), level_program()
    ProgramFamily.attach(attached)
    for v in LEVELS:
        plain.set_parameters(gamma=v)
        attached.set_parameters(gamma=v)
        a, b = plain.solve(solver="clarabel"), attached.solve(solver="clarabel")
        assert a.status == b.status and a.solver_status == b.solver_status
        assert (a.objective is None) == (b.objective is None)
        if a.objective is not None:
            assert abs(a.objective - b.objective) <= 1e-12
