"""No false certificates (issue #8, part 3): inputs that must never come out ``certified``.

* 400 random linear zero dynamics with a real eigenvalue >= 0 (refuted by ``lmi.refute``, and the
  fixed-input Lyapunov LMI must fail on a sample of 50), 12 more through the whole ``certify_problem``
  pipeline (~0.5 s each: the symbolic normal form dominates), and 4 with an unstable complex mode that mu cannot reach (PBH);
* the Motzkin polynomial (nonnegative, not SOS) and a Lyapunov decrease condition equal to the
  homogeneous Motzkin form: the SOS engine must not claim them;
* a zero dynamics whose equilibrium sits on the singular set (documented bug: certified today);
* tampered certificates, including Gram changes that keep the coefficient identity;
* every solve forced to "AlmostSolved"/"InsufficientProgress"/"MaxIterations"/"MaxTime".
"""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from certify.synthesis import lmi
from certify.certificate.check import check_certificate
from certify.model.problem import make_problem
from certify.sos import Polynomial, SOSProgram, verify
from certify.synthesis.verdict import certify_problem

from helpers import bundled, shared_certificate


def _unstable_real(rng, size):
    """A random matrix with a real eigenvalue >= 0 as its rightmost one (0 included)."""
    while True:
        M = rng.normal(size=(size, size))
        eig = np.linalg.eigvals(M)
        real = eig[np.abs(eig.imag) < 1e-9].real
        if real.size:
            shift = float(real.max()) - rng.choice([0.0, rng.uniform(0.01, 2.0)])
            return M - shift * np.eye(size)


def _linear_problem(M, c, d):
    """x1' = x2, x2' = u, z' = M z + c x1 + d x2, h = x1 (zero dynamics z' = M z + b mu)."""
    size = M.shape[0]
    names = [f"z{i + 1}" for i in range(size)]
    f = ["x2", "0"] + [" + ".join([f"({M[i, j]:.17g})*{names[j]}" for j in range(size)]
                                  + [f"({c[i]:.17g})*x1", f"({d[i]:.17g})*x2"]) for i in range(size)]
    return make_problem(name="adversarial", states=["x1", "x2", *names], inputs=["u"], f=f,
                        g=[["0"], ["1"]] + [["0"]] * size, h="x1", gamma=[2, 3])


def test_400_random_real_unstable_zero_dynamics_are_refuted_and_never_get_a_lyapunov_certificate():
    rng = np.random.default_rng(2024)
    refuted = 0
    for trial in range(400):
        size = 1 + trial % 5
        A = _unstable_real(rng, size)
        b = rng.normal(size=size)
        d = rng.normal(size=size) * (trial % 3 == 0)
        refutation = lmi.refute(A, b, d)
        eig = np.linalg.eigvals(A)
        zero_eig = abs(eig[np.abs(eig.imag) < 1e-9].real.max()) < 1e-9
        if refutation is not None:
            refuted += 1
            assert refutation.eigenvalue.real >= -1e-9
        else:  # only the eigenvalue-0 case with v'b > 0, v'd < 0 may escape (an equilibrium exists)
            assert zero_eig
        if trial % 8 == 0:  # the LMI path costs ~20 ms; a sample of 50
            assert lmi.lyapunov_lmi(A, tuple(f"e{i}" for i in range(size))) is None
    assert refuted >= 340  # the rest: eigenvalue exactly 0 with v'b > 0, v'd < 0 (an equilibrium exists)


@pytest.mark.parametrize("block", range(2))
def test_random_non_minimum_phase_problems_through_the_pipeline_are_never_certified(block):
    rng = np.random.default_rng(100 + block)
    for trial in range(6):
        size = 1 + (trial + block) % 3
        M = _unstable_real(rng, size)
        eig = np.linalg.eigvals(M)
        if abs(eig[np.abs(eig.imag) < 1e-9].real.max()) < 1e-6:
            M = M + 0.05 * np.eye(size)  # strictly unstable: the refutation is global
        c, d = rng.normal(size=size), rng.normal(size=size)
        certificate = certify_problem(_linear_problem(M, c, d))
        assert certificate.verdict == "refuted", (M, certificate.reason)


def test_unreachable_unstable_complex_mode_is_never_certified():
    """An unstable complex pair that mu cannot reach (PBH): not positively stabilisable."""
    rng = np.random.default_rng(7)
    for _ in range(4):
        sigma, omega = rng.uniform(0.01, 1.0), rng.uniform(0.5, 3.0)
        M = np.array([[sigma, omega, 0.0], [-omega, sigma, 0.0], [0.0, 0.0, -1.0]])
        c = np.array([0.0, 0.0, rng.normal()])
        d = np.array([0.0, 0.0, rng.normal()])
        certificate = certify_problem(_linear_problem(M, c, d))
        assert certificate.verdict != "certified", certificate.reason


# ---------------------------------------------------------------------------------------------
# Motzkin-type traps


def _motzkin(x, y, z=None):
    if z is None:
        return x**4 * y**2 + x**2 * y**4 - 3 * x**2 * y**2 + 1
    return x**4 * y**2 + x**2 * y**4 + z**6 - 3 * x**2 * y**2 * z**2


@pytest.mark.parametrize("level", ["sound", "numerical"])
def test_motzkin_polynomial_is_not_claimed_sos(level):
    prog = SOSProgram(("x", "y"), verification=level)
    x, y = Polynomial.variables_of(prog.variables)
    prog.add_sos(_motzkin(x, y))
    result = prog.solve(time_limit=20)
    assert result.status != "feasible", result.message


def test_motzkin_lower_bound_is_not_certified_above_its_sos_bound():
    """max gamma with M - gamma SOS: the SOS bound is far below min M = 0 (known: -inf, unbounded/unknown)."""
    prog = SOSProgram(("x", "y"))
    x, y = Polynomial.variables_of(prog.variables)
    gamma = prog.scalar("gamma")
    prog.add_sos(_motzkin(x, y) - gamma)
    prog.add_le(gamma, 0.0)
    prog.maximize(gamma)
    result = prog.solve(time_limit=20)
    assert not (result.feasible and result.objective > -1e-3), (result.status, result.objective)


def test_lyapunov_decrease_that_needs_the_motzkin_form_is_not_certified():
    """V = |e|^2/2 and a flow with -V' = homogeneous Motzkin form (>= 0, not SOS): no SOS certificate."""
    names = ("e1", "e2", "e3")
    prog = SOSProgram(names)
    x, y, z = Polynomial.variables_of(names)
    flow = [-(x**3) * y**2 + 1.5 * x * y**2 * z**2, -(x**2) * y**3 + 1.5 * x**2 * y * z**2, -1.0 * z**5]
    V = 0.5 * (x * x + y * y + z * z)
    V_dot = sum((V.diff(n) * f for n, f in zip(names, flow)), Polynomial.zero(names))
    assert np.allclose((-V_dot - _motzkin(x, y, z)).coefficients, 0.0)
    prog.add_sos(-V_dot)
    assert prog.solve(time_limit=20).status != "feasible"


def test_fake_motzkin_certificate_with_an_indefinite_gram_is_rejected():
    """A Gram matrix that reproduces the Motzkin coefficients exactly must be indefinite; verify says so."""
    basis = np.array([[0, 0], [1, 0], [0, 1], [2, 1], [1, 2], [1, 1]])
    Q = np.zeros((6, 6))
    Q[0, 0] = 1.0      # 1
    Q[3, 3] = 1.0      # x^4 y^2
    Q[4, 4] = 1.0      # x^2 y^4
    Q[5, 5] = -3.0     # -3 x^2 y^2: the only way to produce it with this basis is a negative diagonal
    motzkin = {"exponents": [[0, 0], [4, 2], [2, 4], [2, 2]], "coefficients": [1.0, 1.0, 1.0, -3.0]}
    data = {"format": "certify.sos.certificate/1", "variables": ["x", "y"], "margin": 0.0, "parameters": {},
            "scalars": {}, "objective": None,
            "grams": [{"name": "g", "cone": "sos", "role": "absorbing", "margin": 0.0, "basis": basis.tolist(),
                       "gram": Q.tolist()}],
            "identities": [{"name": "motzkin", "kind": "sos", "p": motzkin, "ineq_terms": [], "eq_terms": [],
                            "grams": ["g"]}], "inequalities": []}
    report = verify(copy.deepcopy(data))
    assert report.identity_residuals["motzkin"] == 0.0  # the identity holds exactly ...
    assert not report.passed  # ... but the Gram is indefinite
    assert any("lambda_min" in failure for failure in report.failures)


# ---------------------------------------------------------------------------------------------
# the singular set


SINGULAR = dict(states=["x1", "x2", "x3"], inputs=["u"], g=[["0"], ["x3"], ["0"]], h="x1", gamma=[2, 3],
                internal={"eta": ["x3"]}, domain={"bounds": {"x3": [-2, 2]}})


def test_equilibrium_on_the_singular_set_is_not_certified():
    certificate = certify_problem(make_problem(name="singular", f=["x2", "0", "-x3"], **SINGULAR))
    assert certificate.verdict != "certified", certificate.reason


def test_region_crossing_the_singular_set_is_not_certified():
    certificate = certify_problem(make_problem(name="singular", f=["x2", "0", "0.5 - x3"], **SINGULAR))
    assert certificate.verdict != "certified", certificate.reason


# ---------------------------------------------------------------------------------------------
# tampered certificates


@pytest.fixture(scope="module")
def saved():
    names = ["linear-siso-minphase", "linear-complex-pair", "polynomial-duffing", "linear-siso-nonminphase"]
    return {name: json.loads(json.dumps(shared_certificate(bundled(name)).to_json())) for name in names}


def _decrease_gram(data):
    return next(g for g in data["proof"]["sos"]["grams"] if g["name"].startswith("V_decrease")
                and len(g["basis"]) >= 3)


def test_identity_preserving_gram_perturbation_that_makes_it_indefinite_fails(saved):
    """Move weight between Gram entries that produce the same monomial: identity intact, Gram indefinite."""
    data = copy.deepcopy(saved["polynomial-duffing"])
    gram = _decrease_gram(data)
    basis = [tuple(b) for b in gram["basis"]]
    Q = np.array(gram["gram"])
    # find i, j, k with m_i + m_j = 2 m_k, i != j (e.g. e1^2 * e2^2 = (e1 e2)^2)
    found = None
    for i in range(len(basis)):
        for j in range(i + 1, len(basis)):
            total = tuple(a + b for a, b in zip(basis[i], basis[j]))
            for k in range(len(basis)):
                if k not in (i, j) and tuple(2 * a for a in basis[k]) == total:
                    found = (i, j, k)
    assert found is not None, basis
    i, j, k = found
    t = 10.0 * (abs(Q).max() + 1.0)
    Q[i, j] += t / 2
    Q[j, i] += t / 2
    Q[k, k] -= t  # m' Q m unchanged: t m_i m_j - t m_k^2 = 0
    assert np.linalg.eigvalsh(Q).min() < 0
    gram["gram"] = Q.tolist()
    report = check_certificate(data)
    assert not report.passed
    assert any("PSD" in f or "Gram" in f for f in report.failures())


@pytest.mark.parametrize("tamper", ["alpha4", "P_scale", "P_offdiag", "mu_negative", "eta_e", "method"])
def test_more_tampering_of_the_linear_certificate_fails(saved, tamper):
    data = copy.deepcopy(saved["linear-siso-minphase"])
    if tamper == "alpha4":
        data["V"]["alpha4"] = data["V"]["alpha4"] * 1e6
    elif tamper == "P_scale":
        data["V"]["P_exact"] = [[f"-{v}" if not v.startswith("-") else v[1:] for v in row] for row in data["V"]["P_exact"]]
        data["V"]["P"] = [[-v for v in row] for row in data["V"]["P"]]
    elif tamper == "P_offdiag":
        data["zero_dynamics"]["A"] = [[-v + 10.0 for v in row] for row in data["zero_dynamics"]["A"]]
    elif tamper == "mu_negative":
        data["mu_e"] = -1.0
    elif tamper == "eta_e":
        data["eta_e"] = [v + 1.0 for v in data["eta_e"]]
    elif tamper == "method":
        data["method"] = "made-up"
    assert not check_certificate(data).passed


def test_saturated_certificate_with_a_different_gain_fails(saved):
    data = copy.deepcopy(saved["linear-complex-pair"])
    data["kappa"]["K"] = [-k for k in data["kappa"]["K"]]
    assert not check_certificate(data).passed


def test_refutation_with_a_wrong_eigenvector_fails(saved):
    data = copy.deepcopy(saved["linear-siso-nonminphase"])
    data["proof"]["left_eigenvector"] = [-v for v in data["proof"]["left_eigenvector"]]
    data["zero_dynamics"]["b"] = [abs(v) for v in data["zero_dynamics"]["b"]]
    assert not check_certificate(data).passed


def test_sos_certificate_with_an_inflated_region_fails(saved):
    data = copy.deepcopy(saved["polynomial-duffing"])
    data["region"]["rho"] = 1e6
    assert not check_certificate(data).passed


# ---------------------------------------------------------------------------------------------
# solver statuses forced to "inaccurate" / limits


FORCED = {"AlmostSolved": "optimal_inaccurate", "InsufficientProgress": "solver_error",
          "MaxIterations": "user_limit", "MaxTime": "user_limit", "AlmostPrimalInfeasible": "infeasible_inaccurate"}


@pytest.fixture
def force_status(monkeypatch):
    import certify.sos.lowering as lowering

    real = lowering.run_solver
    seen = []

    def install(raw_status):
        def forced(comp, theta, *, time_limit, verbose, options):
            outcome = real(comp, theta, time_limit=time_limit, verbose=verbose, options=options)
            seen.append(time_limit)
            outcome.cvx_status, outcome.solver_status = FORCED[raw_status], raw_status
            return outcome
        monkeypatch.setattr(lowering, "run_solver", forced)
        return seen
    return install


@pytest.mark.parametrize("raw_status", sorted(FORCED))
def test_forced_inaccurate_solver_never_certifies(force_status, raw_status):
    seen = force_status(raw_status)
    names = ["linear-siso-minphase", "linear-complex-pair", "polynomial-duffing", "acc", "linear-mimo"]
    for name in names if raw_status in ("AlmostSolved", "MaxTime") else names[:3]:
        certificate = certify_problem(bundled(name))
        if certificate.verdict == "certified":
            # allowed only when no solver answer is part of the proof: the complex pair's region then stops
            # below the saturation level and the unsaturated piece is proved in exact arithmetic
            report = check_certificate(json.loads(json.dumps(certificate.to_json())))
            assert name == "linear-complex-pair" and report.passed, (name, raw_status, certificate.reason)
            assert any(check.startswith("saturated piece outside the region") and ok for check, ok, _ in report.checks)
            assert certificate.proof["saturated_piece"]["tau1"] == 0.0
    assert seen and all(0 < limit <= 600 for limit in seen)  # every solve had a finite time limit


def test_forced_status_reaches_the_sos_result(force_status):
    force_status("AlmostSolved")
    prog = SOSProgram(("x",))
    (x,) = Polynomial.variables_of(prog.variables)
    prog.add_sos(x**2 + 1)
    result = prog.solve()
    assert result.status == "unknown" and "inaccurate" in result.message
