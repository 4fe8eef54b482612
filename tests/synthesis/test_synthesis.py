"""Certification verdicts: the paper's examples, the complex-pair counterexample to Prop. 1,
randomised linear systems, and the nonlinear problems."""

import numpy as np
import pytest
import sympy

from certify.model.problem import make_problem
from certify.synthesis.verdict import certify_problem

from helpers import bundled, shared_certificate, spiral_one_shot


@pytest.fixture(scope="module")
def verdicts():
    names = ["linear-siso-minphase", "linear-siso-nonminphase", "linear-complex-pair", "linear-mimo", "acc",
             "cartpole-drag", "polynomial-duffing", "unicycle-wall", "cartpole-mimo"]
    return {name: shared_certificate(bundled(name)) for name in names}


def test_linear_siso_minphase_is_certified_with_the_paper_equilibrium(verdicts):
    c = verdicts["linear-siso-minphase"]
    assert (c.verdict, c.condition, c.method) == ("certified", "fixed-input", "lmi-fixed-input")
    assert c.mu_e == pytest.approx(7.5)
    assert c.x_e == pytest.approx([1.25, 0.0, 3.75])  # eta_e = x3 - x1 = 2.5 in h-only coordinates
    assert c.eta_e == pytest.approx([2.5])
    assert c.region["kind"] == "global"
    assert c.constants["alpha4"] > 0 and c.constants["alpha1"] > 0


def test_linear_siso_nonminphase_is_refuted_by_the_eigenvalue_1(verdicts):
    c = verdicts["linear-siso-nonminphase"]
    assert c.verdict == "refuted"
    assert c.proof["eigenvalue"] == pytest.approx([1.0, 0.0])
    assert "eigenvalue 1" in c.reason


def test_complex_pair_is_certified_under_positive_feedback(verdicts):
    c = verdicts["linear-complex-pair"]
    assert (c.verdict, c.condition) == ("certified", "positive-feedback")
    assert c.kappa["kind"] == "saturated-linear"
    assert c.region["kind"] == "sublevel" and c.region["rho"] > 0
    assert "Prop. 1 is too strict" in c.reason
    assert c.verification["sampling_passed"]


def test_complex_pair_full_system_bounded_for_large_gamma(verdicts):
    """Every constant mu diverges; the certified saturated kappa keeps the full CBF system bounded."""
    from certify.analysis.normal_form import normal_form
    from certify.validation.simulate import simulate
    from certify.validation.validate import kappa_expression

    problem = bundled("linear-complex-pair")
    c = verdicts["linear-complex-pair"]
    nf = normal_form(problem)
    kappa = kappa_expression(c, nf)
    x0 = [0.01, 0.0, c.eta_e[0] + 0.01, c.eta_e[1]]
    good = simulate(problem, "minphase", kappa=kappa, gamma=20, x0=x0, t_final=40, dt=0.002)
    assert good.bounded and good.converged and good.min_h >= -1e-6
    constant = simulate(problem, "minphase", kappa=sympy.Float(c.mu_e), gamma=20, x0=x0, t_final=40, dt=0.002)
    assert not constant.converged  # mu = mu_e constant: the unstable pair grows


def test_linear_mimo_policies(verdicts):
    c = verdicts["linear-mimo"]
    assert (c.verdict, c.condition) == ("certified", "closed-loop")
    assert np.allclose(c.zero_dynamics["A"], [[-1.0]])  # eta' = -eta: the paper's equality design
    by_policy = {a["policy"].split(":")[0]: a for a in c.alternatives}
    plain = next(a for a in c.alternatives if a["policy"].startswith("the plain"))
    assert plain["verdict"] == "refuted"
    design = next(a for a in c.alternatives if a["policy"].startswith("certify's design"))
    assert design["verdict"] == "certified"
    assert "add [filter] equalities" in design["policy"]
    assert len(by_policy) == 2


def test_cartpole_drag_is_never_certified_and_says_why(verdicts):
    c = verdicts["cartpole-drag"]
    assert c.verdict != "certified"
    assert "singular set" in c.reason and "theta = 0" in c.reason


def test_nonlinear_certified_and_refuted(verdicts):
    duffing = verdicts["polynomial-duffing"]
    assert (duffing.verdict, duffing.method) == ("certified", "sos-fixed-input")
    assert duffing.mu_e > 1  # the damping 1/2 - mu/2 must be negative
    assert duffing.verification["passed"] and duffing.verification["falsification_min"] >= 0
    assert duffing.region["rho"] > 0
    unicycle = verdicts["unicycle-wall"]
    assert unicycle.verdict == "refuted" and "no equilibrium" in unicycle.reason


def test_acc_affine_terms(verdicts):
    c = verdicts["acc"]
    assert c.verdict == "certified"
    T_h, v0 = 1.8, 13.89
    assert c.eta_e == pytest.approx([T_h * v0 + 2.0 * c.mu_e])  # eta_e = T_h v0 + mu_e / gamma (gamma = 0.5)


def _random_linear_problem(rng, size, kind):
    """x1' = x2, x2' = u, z' = A z + c x1 + d x2 with A of the requested kind."""
    while True:
        M = rng.normal(size=(size, size))
        eig = np.linalg.eigvals(M)
        if kind == "hurwitz":
            M = M - (np.max(eig.real) + rng.uniform(0.2, 2.0)) * np.eye(size)
        elif kind == "real-unstable":
            M = M - np.max(eig.real) * np.eye(size)  # shift so the largest real part is 0 ...
            real = eig.real == eig.real.max()
            if not np.any(np.abs(eig.imag[real]) < 1e-9):
                continue
            M = M + rng.uniform(0.05, 1.0) * np.eye(size)  # ... then make that real eigenvalue positive
        break
    c = rng.normal(size=size)
    d = rng.normal(size=size)
    names = [f"z{i + 1}" for i in range(size)]
    f = ["x2", "0"] + [" + ".join([f"({M[i, j]:.6f})*{names[j]}" for j in range(size)] + [f"({c[i]:.6f})*x1",
                                                                                       f"({d[i]:.6f})*x2"])
                       for i in range(size)]
    g = [["0"], ["1"]] + [["0"]] * size
    return make_problem(name="random", states=["x1", "x2", *names], inputs=["u"], f=f, g=g, h="x1",
                        gamma=[2, 3]), M


@pytest.mark.parametrize("seed", range(12))
def test_random_linear_verdicts_agree_with_the_eigenvalue_test(seed):
    rng = np.random.default_rng(seed)
    kind = ("hurwitz", "real-unstable")[seed % 2]
    problem, M = _random_linear_problem(rng, 1 + seed % 3, kind)
    c = certify_problem(problem)
    if kind == "hurwitz":
        assert c.verdict == "certified" and c.condition == "fixed-input"
    else:
        assert c.verdict == "refuted"
        assert c.proof["eigenvalue"][0] >= 0


def test_trig_problem_certified_through_recasting():
    c = shared_certificate(bundled("pendulum-internal"))
    assert (c.verdict, c.method) == ("certified", "sos-fixed-input")
    assert "arc constraint" in c.reason
    assert c.verification["passed"] and c.verification["falsification_min"] >= 0


def test_nonlinear_positive_feedback_designed_kappa():
    # kappa_alternations = 0: the designed square, no escalation (tests/synthesis/test_kappa_alternation.py)
    c = shared_certificate(spiral_one_shot())
    assert (c.verdict, c.condition, c.method) == ("certified", "positive-feedback", "sos-positive-feedback")
    assert c.kappa["kind"] == "polynomial" and "square" in c.kappa["nonnegative"]
    assert c.region["rho"] > 0


def test_user_kappa_is_refused_when_not_polynomial():
    """The paper's cart-pole kappa uses max/min/asin: certify says why it cannot certify it as given."""
    from certify.synthesis.feedback import user_feedback
    from certify.analysis.normal_form import normal_form
    from certify.analysis.zero_dynamics import zero_dynamics

    nf = normal_form(bundled("linear-complex-pair"))
    problem = nf.problem
    # a non-polynomial kappa on a problem whose zero dynamics are polynomial
    import dataclasses

    eta1 = problem.eta_symbols[0]
    with_kappa = dataclasses.replace(problem, kappa=sympy.Max(0, 1 - eta1))
    nf = normal_form(with_kappa)
    certificate, why = user_feedback(nf, zero_dynamics(nf), ({}, [], []), lambda m: None)
    assert certificate is None and "cannot" in why or "could not" in why
