"""Known answers of the SOS engine: SOS / not SOS, bounds, Lyapunov, S-procedure, cones, parameters."""

import json

import numpy as np
import pytest

from certify.errors import CertifyError
from certify.sos import Polynomial, SOSProgram, verify

V2 = ("x", "y")
x, y = Polynomial.variables_of(V2)
MOTZKIN = x**4 * y**2 + x**2 * y**4 - 3 * x**2 * y**2 + 1


def solve_sos(p, **kw):
    prog = SOSProgram(V2, **kw)
    prog.add_sos(p)
    return prog.solve(time_limit=20)


def test_interior_sos_is_feasible_and_sound():
    r = solve_sos((x**2 + y**2) ** 2)
    assert r.status == "feasible" and r.solver_status == "Solved"
    assert r.verification.passed and r.verification.level == "sound"
    assert r.verification.min_eigenvalue > 0
    assert r.verification.max_residual < 1e-12
    data = r.certificate_data()
    json.dumps(data)
    assert verify(data).passed


def test_boundary_sos_is_feasible_numerically_and_honest_when_sound():
    p = (x**2 - y**2) ** 2 + 1  # every Gram matrix is singular (top form has real zeros)
    r = solve_sos(p, verification="numerical")
    assert r.status == "feasible"
    assert r.verification.numerical_passed
    strict = solve_sos(p)  # the float sound test fails (singular Gram); the kernel facial reduction proves it exactly
    assert strict.status == "feasible" and strict.verification.level == "exact" and not strict.verification.sound_passed


def test_motzkin_not_sos_but_times_multiplier_is():
    assert solve_sos(MOTZKIN).status == "infeasible"
    r = solve_sos((x**2 + y**2 + 1) * MOTZKIN, verification="numerical")
    assert r.status == "feasible"
    # Motzkin has real zeros (+-1, +-1): no positive-definite Gram exists, the sound test must refuse.
    assert not r.verification.sound_passed


def test_lower_bound_recovers_known_minimum():
    # x^4 + y^4 - 4xy + 1 has minimum -1 at (1, 1) and (-1, -1).
    prog = SOSProgram(V2, margin=1e-7)
    g = prog.scalar("gamma")
    prog.add_sos(x**4 + y**4 - 4 * x * y + 1 - g)
    prog.maximize(g)
    r = prog.solve(time_limit=20)
    assert r.status == "feasible" and r.verification.sound_passed
    assert r.objective == pytest.approx(-1.0, abs=1e-5)
    assert r.objective <= -1.0 + 1e-9  # a certified bound is below the true minimum
    assert r.value(g) == pytest.approx(r.objective)
    assert r.verification.margin == 1e-7


def test_quartic_lyapunov_three_states():
    X = ("x1", "x2", "x3")
    x1, x2, x3 = Polynomial.variables_of(X)
    f = [-x1 - x1**3 + x2 * x3 + x2**2, -x2 - x2**3 - x1 * x3 - x1 * x2, -x3 - x3**3]
    prog = SOSProgram(X)
    v = prog.free_poly(4, min_degree=2)
    n2 = x1**2 + x2**2 + x3**2
    prog.add_sos(v - 0.01 * n2)
    vdot = Polynomial.sum([v.diff(s) * fi for s, fi in zip(X, f)], X)
    prog.add_sos(-vdot - 0.01 * n2)
    r = prog.solve(time_limit=30)
    assert r.status == "feasible", r.message
    vn = r.value(v)
    assert vn.degree == 4
    pts = np.random.default_rng(1).uniform(-2, 2, size=(500, 3))
    vdn = Polynomial.sum([vn.diff(s) * fi for s, fi in zip(X, f)], X)
    assert np.all(vn.evaluate(pts) > 0)
    assert np.all(vdn.evaluate(pts) < 0)
    assert verify(r.certificate_data()).passed


def test_s_procedure_on_box_needs_multipliers():
    p = 2.5 - x**2 - y**2  # >= 0.5 on [-1, 1]^2, negative far away
    assert solve_sos(p).status == "infeasible"
    prog = SOSProgram(V2)
    cert = prog.add_nonneg_on(p, ineqs=[1 - x**2, 1 - y**2], multiplier_degree=2)
    r = prog.solve(time_limit=20)
    assert r.status == "feasible" and r.verification.sound_passed
    s1 = r.value(cert.multipliers[0][0])
    assert np.all(s1.evaluate(np.random.default_rng(2).normal(size=(100, 2))) >= -1e-9)
    data = r.certificate_data()
    assert data["identities"][0]["ineq_terms"] and verify(data).passed


def test_equality_multiplier_on_circle():
    # x + 1.5 >= 0 on the circle x^2 + y^2 = 1 (needs the free multiplier l(x, y)).
    prog = SOSProgram(V2)
    prog.add_nonneg_on(x + 1.5, eqs=[x**2 + y**2 - 1], eq_multiplier_degree=2)
    r = prog.solve(time_limit=20)
    assert r.status == "feasible", r.message


def test_dsos_sdsos_sos_bound_ordering():
    p = x**4 + y**4 + x**2 + y**2 + 0.8 * x**3 * y - 0.6 * x * y**3 + 1.5 * x * y + x - y
    bounds = {}
    for cone in ("dsos", "sdsos", "sos"):
        prog = SOSProgram(V2, verification="numerical")
        g = prog.scalar("g")
        prog.add_sos(p - g, cone=cone)
        prog.maximize(g)
        r = prog.solve(time_limit=20)
        assert r.status == "feasible", (cone, r.message)
        bounds[cone] = r.objective
    assert bounds["dsos"] < bounds["sdsos"] - 1e-3
    assert bounds["sdsos"] < bounds["sos"] - 1e-3
    pts = np.random.default_rng(3).normal(size=(2000, 2))
    assert bounds["sos"] <= p.evaluate(pts).min() + 1e-9


def test_parameter_resolve_without_rebuild():
    # p_gamma = x^4 + y^4 + 1 - gamma * (x^2 + y^2) is nonnegative (and SOS) iff gamma <= sqrt(2).
    prog = SOSProgram(V2)
    gam = prog.parameter("gamma", 1.0)
    prog.add_sos(x**4 + y**4 + 1 - gam * (x**2 + y**2))
    r1 = prog.solve(time_limit=20)
    assert r1.status == "feasible"
    compiled = prog._compiled
    outcomes = {}
    for val in (1.2, 1.4, 1.5, 3.0):
        prog.set_parameters(gamma=val)
        r = prog.solve(time_limit=20)
        assert prog._compiled is compiled and r.timings["assemble"] == 0.0
        outcomes[val] = r.status
    assert outcomes[1.2] == "feasible" and outcomes[1.4] == "feasible"
    assert outcomes[1.5] == "infeasible" and outcomes[3.0] == "infeasible"
    assert r1.certificate_data()["parameters"] == {"gamma": 1.0}


def test_time_limit_is_unknown_with_message():
    prog = SOSProgram(V2)
    prog.add_sos((x**2 + y**2 + 1) ** 3)
    r = prog.solve(time_limit=1e-9)
    assert r.status == "unknown"
    assert "time limit" in r.message and r.solver_status == "MaxTime"
    with pytest.raises(CertifyError, match="no numeric solution"):
        r.value(x)


def test_scalar_constraints_and_missing_parameter():
    prog = SOSProgram(V2)
    t = prog.scalar("t", nonneg=True)
    prog.add_le(t, 3.0)
    prog.add_sos(x**2 + t)
    prog.maximize(t)
    r = prog.solve(time_limit=20)
    assert r.status == "feasible" and r.objective == pytest.approx(3.0, abs=1e-6)
    prog2 = SOSProgram(V2)
    th = prog2.parameter("th")
    prog2.add_sos(x**2 + th)
    with pytest.raises(CertifyError, match="no value"):
        prog2.solve()


def test_certificate_json_round_trip_and_gram_values():
    prog = SOSProgram(V2, margin=1e-6)
    s, hs = prog.sos_poly(2, name="s")
    prog.add_equal(s, x**2 + x * y + y**2 + 1)
    h = prog.add_sos((x**2 + y**2) ** 2 + s)
    r = prog.solve(time_limit=20)
    assert r.status == "feasible", r.message
    q = r.value(hs)[0]
    assert q.shape == (3, 3) and np.linalg.eigvalsh(q).min() >= 1e-6 - 1e-9
    assert len(r.gram(h)) == len(h.blocks)
    data = json.loads(json.dumps(r.certificate_data()))
    rep = verify(data)
    assert rep.passed and rep.margin == 1e-6
    assert type(rep).from_json(rep.to_json()) == rep
    assert json.dumps(r.to_json())


def test_scs_backend_reports_a_status():
    prog = SOSProgram(V2, verification="numerical")
    prog.add_sos(x**2 + y**2 + 1)
    r = prog.solve(time_limit=20, solver="scs")
    assert r.status in {"feasible", "unknown"} and r.solver_status
    with pytest.raises(CertifyError, match="unknown solver"):
        SOSProgram(V2).solve(solver="mosek")


def test_region_of_attraction_bisection_with_parameter_in_set():
    # Time-reversed Van der Pol, V from the linearisation; {V <= rho} is certified for rho <= ~2.3.
    f = [-y, x + (x**2 - 1) * y]
    v = 1.5 * x**2 - x * y + y**2
    vdot = Polynomial.sum([v.diff(i) * fi for i, fi in enumerate(f)], V2)
    prog = SOSProgram(V2)
    rho = prog.parameter("rho", 1.0)
    prog.add_nonneg_on(-vdot - 1e-3 * (x**2 + y**2), ineqs=[rho - v], multiplier_degree=2)
    status = {}
    for val in (1.0, 2.0, 4.0):
        prog.set_parameters(rho=val)
        status[val] = prog.solve(time_limit=20).status
    assert status[1.0] == "feasible" and status[2.0] == "feasible"
    assert status[4.0] == "infeasible"


def _every_cone_program(cone: str, margin: float) -> SOSProgram:
    """Scalars (free, nonneg), add_le, a parameter, a 3x3+ Gram, 2x2 / 1x1 Gram blocks, objective."""
    prog = SOSProgram(V2, margin=margin)
    g = prog.scalar("g")
    t = prog.scalar("t", nonneg=True)
    th = prog.parameter("th", 0.7)
    prog.add_le(t, 2.0)
    prog.add_sos(x**4 + x**2 * y**2 + y**4 - 3 * x**2 * y + th * (x**2 + y**2) + 1 - g - 0.1 * t, cone=cone)
    s, _ = prog.sos_poly(1, cone=cone)
    prog.add_sos(x**2 + y**2 + 2 - s, cone=cone)
    prog.maximize(g + 0.01 * t)
    return prog


@pytest.mark.parametrize("cone", ["sos", "sdsos", "dsos"])
def test_direct_clarabel_and_cvxpy_back_ends_agree(cone):
    # The same conic form reaches Clarabel directly or through cvxpy: same status and optimum, and
    # a parameter change re-solves both without re-assembly.
    out = {}
    for backend in ("clarabel", "cvxpy"):
        prog = _every_cone_program(cone, 1e-6)
        first = prog.solve(time_limit=20, backend=backend)
        compiled = prog._compiled
        prog.set_parameters(th=0.2)
        second = prog.solve(time_limit=20, backend=backend)
        assert prog._compiled is compiled and compiled.backend == backend
        out[backend] = (first, second)
    for a, b in zip(out["clarabel"], out["cvxpy"]):
        assert a.status == b.status == "feasible", (a.message, b.message)
        assert a.objective == pytest.approx(b.objective, rel=1e-7, abs=1e-9)
    # DSOS is the most conservative cone: its optimum is the smallest.
    assert out["clarabel"][0].objective <= 1.0 + 1e-6


def test_back_end_choice_is_checked():
    prog = _every_cone_program("sos", 0.0)
    with pytest.raises(CertifyError, match="no back end"):
        prog.solve(solver="scs", backend="clarabel")
    with pytest.raises(CertifyError, match="no setting"):
        prog.solve(not_a_clarabel_setting=1)


def test_conic_form_rows_match_the_program():
    # Zero rows = identity coefficients; one PSD cone per Gram block of size >= 3 with N(N+1)/2 rows.
    from certify.sos.conic import conic_form

    prog = SOSProgram(V2)
    prog.add_sos((x**2 + y**2 + 1) ** 2, symmetry=False)
    form = conic_form(prog)
    (kind, size, sl), *rest = form.cone_slices()
    assert kind == "zero" and size == form.n_identity_rows == prog._identities[0].expr.nterms
    psd = [c for c in rest if c[0] == "psd"]
    assert [c[1] for c in psd] == [b.size for b in prog.blocks if b.size >= 3]
    assert sum(c[2].stop - c[2].start for c in form.cone_slices()) == form.nrows
    # At the solution, A z + s = b with s in the cones (the PSD slice is svec of the Gram matrix).
    r = prog.solve(time_limit=20)
    z = np.concatenate([r._z, np.zeros(form.nx - form.nz)])
    s = form.rhs(np.zeros(0)) - form.matrix(np.zeros(0)) @ z
    assert np.abs(s[sl]).max() < 1e-9
    q = prog.blocks[0].matrix(r._z)
    i, j = np.triu_indices(q.shape[0])
    svec_sorted = sorted(np.where(i == j, 1.0, np.sqrt(2.0)) * q[i, j])
    assert np.allclose(sorted(s[psd[0][2]]), svec_sorted)
