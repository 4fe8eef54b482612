"""The solver portfolio: every back end on every cone kind, the automatic choice, the first-order safety net."""

import numpy as np
import pytest

from certify.errors import CertifyError
from certify.sos import Polynomial, SOSProgram, monomials
from certify.sos.lowering import run_solver
from certify.sos.sdpa import sdpa_available

V2 = ("x", "y")
x, y = Polynomial.variables_of(V2)
MOTZKIN = x**4 * y**2 + x**2 * y**4 - 3 * x**2 * y**2 + 1
SOLVERS = ("clarabel", "cvxopt", "scs") + (("sdpa",) if sdpa_available() else ())  # sdpa-python: optional


def every_cone_program(cone: str, margin: float = 1e-6) -> SOSProgram:
    """Scalars (free, nonneg), add_le, a parameter, a 3x3+ Gram, 2x2 / 1x1 Gram blocks, objective."""
    prog = SOSProgram(V2, margin=margin)
    g = prog.scalar("g")
    t = prog.scalar("t", nonneg=True)
    th = prog.parameter("th", 0.7)
    prog.add_le(t, 2.0)
    prog.add_sos(x**4 + x**2 * y**2 + y**4 - 3 * x**2 * y + th * (x**2 + y**2) + 1 - g - 0.1 * t, cone=cone)
    s, _ = prog.sos_poly(1, cone=cone)  # basis (1, x, y): 1x1 and 2x2 blocks after sign symmetry elsewhere
    prog.add_sos(x**2 + y**2 + 2 - s, cone=cone)
    prog.maximize(g + 0.01 * t)
    return prog


@pytest.mark.parametrize("cone", ["sos", "sdsos", "dsos"])
def test_every_back_end_agrees_on_every_cone_kind(cone):
    kinds = {kind for kind, _ in _form_of(every_cone_program(cone)).cones}
    assert {"zero", "nonneg"} <= kinds and ({"psd", "soc"} & kinds if cone == "sos" else True)
    raw, final = {}, {}
    for solver in SOLVERS:
        prog = every_cone_program(cone)
        first = prog.solve(time_limit=20, solver=solver)
        prog.set_parameters(th=0.2)
        second = prog.solve(time_limit=20, solver=solver)
        final[solver] = (first, second)
        # the solver's own optimum, before any safety net (the same conic form, the same parameters)
        raw[solver] = run_solver(prog._compiled, prog._theta(), time_limit=20, verbose=False, options={},
                                 solver=solver)
    for solver in SOLVERS:
        assert raw[solver].cvx_status == "optimal", (solver, raw[solver].solver_status)
        assert raw[solver].objective == pytest.approx(raw["clarabel"].objective, rel=1e-6, abs=1e-7)
        for res, ref in zip(final[solver], final["clarabel"]):
            assert res.status == "feasible", (solver, res.message)
            assert res.objective == pytest.approx(ref.objective, rel=1e-6, abs=1e-7)
    for solver in ("clarabel", "cvxopt"):  # interior point: no fallback needed
        assert all(r.solver_choice.solver == solver for r in final[solver])
    # the parameter changes the optimum (th multiplies x^2 + y^2): all back ends saw it
    assert final["cvxopt"][0].objective != pytest.approx(final["cvxopt"][1].objective, rel=1e-3) or cone != "sos"


def _form_of(prog):
    from certify.sos.conic import conic_form

    return conic_form(prog)


@pytest.mark.parametrize("solver", SOLVERS)
def test_known_minimum_with_every_solver(solver):
    # x^4 + y^4 - 4xy + 1 has minimum -1 at (1, 1): every solver's certified bound is -1 (just below).
    prog = SOSProgram(V2, margin=1e-7)
    g = prog.scalar("gamma")
    prog.add_sos(x**4 + y**4 - 4 * x * y + 1 - g)
    prog.maximize(g)
    r = prog.solve(time_limit=20, solver=solver)
    assert r.status == "feasible" and r.verification.sound_passed, r.message
    assert r.objective == pytest.approx(-1.0, abs=1e-5) and r.objective <= -1.0 + 1e-9


@pytest.mark.parametrize("solver", SOLVERS)
def test_infeasible_only_from_an_interior_point_certificate(solver):
    prog = SOSProgram(V2)
    prog.add_sos(MOTZKIN)
    r = prog.solve(time_limit=20, solver=solver)
    assert r.status == "infeasible"
    assert r.solver_choice.solver in ("clarabel", "cvxopt")  # SCS's claim was re-decided by an IPM
    if solver == "scs":
        assert "scs" in r.message and "re-solved" in r.solver_choice.reason


def test_lying_first_order_solution_is_never_feasible(monkeypatch):
    # SCS claims optimality (or an inaccurate optimum) on an infeasible program with garbage numbers:
    # the sound check rejects it and the interior-point fallback decides.
    import certify.sos.backends as backends

    real = backends.run_scs

    for claim in ("optimal", "optimal_inaccurate"):
        def lying(comp, theta, time_limit, verbose, options, warm=None, claim=claim):
            out = real(comp, theta, time_limit, verbose, options)
            out.cvx_status, out.solver_status = claim, "solved"
            out.z = np.random.default_rng(0).normal(size=comp.form.nz)
            return out

        monkeypatch.setattr(backends, "run_scs", lying)
        prog = SOSProgram(V2)
        prog.add_sos(MOTZKIN)
        r = prog.solve(time_limit=20, solver="scs")
        assert r.status == "infeasible" and r.solver_choice.solver != "scs", (claim, r.message)
        prog2 = SOSProgram(V2, verification="numerical")
        prog2.add_sos((x**2 + y**2 + 1) * MOTZKIN)
        r2 = prog2.solve(time_limit=20, solver="scs")
        assert r2.status == "feasible" and r2.solver_choice.solver == "clarabel"  # decided by the IPM


def test_first_order_time_box_leaves_time_for_the_certificate(monkeypatch):
    import certify.sos.backends as backends

    seen = {}
    real = backends.run_scs

    def slow(comp, theta, time_limit, verbose, options, warm=None):
        seen["limit"] = time_limit
        out = real(comp, theta, time_limit, verbose, options)
        out.cvx_status, out.solver_status, out.z = "user_limit", "solved (inaccurate - reached time_limit_secs)", None
        return out

    monkeypatch.setattr(backends, "run_scs", slow)
    prog = SOSProgram(V2)
    prog.add_sos(MOTZKIN)
    r = prog.solve(time_limit=8.0, solver="scs")
    assert seen["limit"] <= 4.0  # at most half the time limit
    assert r.status == "infeasible" and "time limit" in r.message


def dense_bound_program(nvars: int, half_degree: int) -> SOSProgram:
    names = tuple(f"x{i}" for i in range(nvars))
    xs = Polynomial.variables_of(names)
    base = Polynomial.constant(1.0, names) + sum((v * v for v in xs), Polynomial.zero(names))
    mons = monomials(nvars, 2 * half_degree - 1)
    pert = Polynomial.from_terms(mons, np.random.default_rng(0).normal(scale=0.3, size=mons.shape[0]), names)
    prog = SOSProgram(names, verification="numerical")
    g = prog.scalar("g")
    prog.add_sos(base**half_degree + pert - g)
    prog.maximize(g)
    return prog


def test_automatic_choice_follows_the_shape_and_is_explained(monkeypatch):
    import certify.sos.portfolio as portfolio

    small = every_cone_program("sos").solve(time_limit=20)
    assert small.solver_choice.solver == "clarabel" and small.solver_choice.requested == "auto"
    assert small.solver_choice.largest_block <= portfolio.CLARABEL_MAX_BLOCK
    mid = dense_bound_program(2, 8).solve(time_limit=60)  # one 45 x 45 Gram block: interior point, moment form
    choice = mid.solver_choice
    assert choice.largest_block == 45 > portfolio.CLARABEL_MAX_BLOCK and choice.solver == "cvxopt" and "45" in choice.reason
    assert choice.equations == choice.moment_size == 153  # monomials of degree <= 16 in 2 variables
    assert 0 < choice.cvxopt_seconds <= portfolio.CVXOPT_MAX_SECONDS
    monkeypatch.setattr(portfolio, "CVXOPT_MAX_SECONDS", 0.0)  # as if CVXOPT were too slow: first-order
    big = dense_bound_program(2, 8).solve(time_limit=60)
    assert big.solver_choice.solver == "scs" and big.status == mid.status == "feasible"
    ipm = dense_bound_program(2, 8).solve(time_limit=60, solver="clarabel")
    assert ipm.solver_choice.solver == "clarabel" and ipm.solver_choice.reason == "requested"
    assert big.objective == pytest.approx(ipm.objective, rel=1e-7) and mid.objective == pytest.approx(ipm.objective, rel=1e-7)
    data = big.to_json()
    assert data["solver_choice"]["solver"] == "scs" and data["solver_choice"]["largest_block"] == 45
    # Clarabel settings select Clarabel; unknown names are refused
    assert dense_bound_program(2, 8).solve(time_limit=20, max_iter=50).solver_choice.solver == "clarabel"
    with pytest.raises(CertifyError, match="unknown solver"):
        every_cone_program("sos").solve(solver="mosek")
    with pytest.raises(CertifyError, match="no back end"):
        every_cone_program("sos").solve(solver="cvxopt", backend="cvxpy")


def test_moment_form_recovers_the_gram_solution():
    # CVXOPT's multipliers of the moment form, mapped back, satisfy the Gram form A x + s = b, s in K.
    from certify.sos.conic import conic_form
    from certify.sos.lowering import compile_program

    prog = every_cone_program("sos")
    comp = compile_program(prog, "cvxopt")
    out = run_solver(comp, prog._theta(), time_limit=20, verbose=False, options={})
    form = conic_form(prog)
    xfull = np.zeros(form.nx)
    xfull[: form.nz] = out.z
    out_c = run_solver(comp, prog._theta(), time_limit=20, verbose=False, options={}, solver="clarabel")
    s = form.rhs(prog._theta()) - form.matrix(prog._theta()) @ xfull
    zero_rows = form.cone_slices()[0][2]
    assert np.abs(s[zero_rows]).max() < 1e-7  # identities (auxiliary columns are 0 here only for "sos")
    assert out.objective == pytest.approx(out_c.objective, rel=1e-7)


def test_solver_output_is_captured_not_printed(capfd):
    prog = every_cone_program("sos")
    r = prog.solve(time_limit=20, solver="cvxopt", verbose=True)
    out, err = capfd.readouterr()
    assert out == "" and err == ""
    assert "pcost" in r.solver_log  # CVXOPT's progress table went into the result
    r2 = every_cone_program("sos").solve(time_limit=20, solver="scs", verbose=True)
    out, err = capfd.readouterr()
    assert out == "" and err == "" and "SCS" in r2.solver_log


def roa_program_with_forced_top_degree():
    """Van der Pol ROA, (V - rho)|x|^2 - s Vdot SOS with s of degree 4 whose quartic part is forced to 0."""
    f = [-y, x + (x**2 - 1) * y]
    v = 1.5 * x**2 - x * y + y**2
    vdot = Polynomial.sum([v.diff(i) * fi for i, fi in enumerate(f)], V2)
    prog = SOSProgram(V2, verification="numerical")
    rho = prog.scalar("rho")
    s, _ = prog.sos_poly(4, name="s")
    for a in range(5):  # the coefficient of x^a y^(4-a), as a 4th derivative at 0
        d = s
        for var, times in (("x", a), ("y", 4 - a)):
            for _ in range(times):
                d = d.diff(var)
        prog.add_equal(d.subs({"x": 0.0, "y": 0.0}), Polynomial.zero(V2), name=f"s_top_{a}")
    prog.add_sos((v - rho) * (x**2 + y**2) - s * vdot, name="roa")
    prog.maximize(rho)
    return prog


@pytest.mark.parametrize("solver", ["clarabel", "cvxopt"])
def test_post_processing_does_not_spoil_a_good_solution(solver):
    # Regression: Clarabel's raw solution had residual ~1e-10 and lambda_min ~-1e-8, and dropping the
    # numerically-zero Gram rows made them 1.3e-4 / -2.9e-4 (status unknown even at the numerical level).
    r = roa_program_with_forced_top_degree().solve(time_limit=20, solver=solver)
    assert r.status == "feasible", r.message
    assert r.verification.max_residual < 1e-9 and r.verification.min_eigenvalue > -1e-7
    assert r.objective == pytest.approx(2.30448, rel=1e-4)


def test_size_guard_follows_the_chosen_solver():
    # One 210 x 210 Gram block (degree 8 in 6 variables): Clarabel would need ~27 GB, CVXOPT ~2 GB,
    # SCS little. Explicit Clarabel is refused with the other solvers suggested; "auto" is not refused.
    from certify.sos.lowering import compile_program
    from certify.sos.portfolio import MAX_BYTES, choose_solver
    from certify.sos.program import ProgramTooLarge

    prog = dense_bound_program(6, 4)
    with pytest.raises(ProgramTooLarge) as error:
        prog.solve(solver="clarabel")
    message = str(error.value)
    assert "clarabel would need about" in message and "solver='scs' (~" in message and "solver='cvxopt' (~" in message
    assert message.index("solver='scs'") < message.index("solver='cvxopt'")  # the fastest first
    assert "dsos" in message and "lower degree" in message and "sparsity='term'" in message
    form = compile_program(prog).form
    for solver, refused in (("clarabel", True), ("cvxopt", False), ("scs", False), ("auto", False)):
        choice = choose_solver(form, solver)
        assert (choice.clarabel_bytes if choice.solver == "clarabel" else 0) > MAX_BYTES or not refused
        if refused:
            with pytest.raises(ProgramTooLarge):
                prog.check_size(choice)
        else:
            prog.check_size(choice)
    assert choose_solver(form).solver == "scs"
