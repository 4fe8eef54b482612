"""Validation is evidence, and honest (issue 13, build item 4; symptoms 1 and 8).

- The Monte Carlo samples the certified set {V <= rho} for every kind of V (V recomputed here
  from the certificate's numbers with numpy, not with certify's evaluator).
- A divergence inside a claimed region makes `inconclusive` ("internal inconsistency"), never
  `refuted`; a positive-feedback divergence stays a note.
- The step honours [simulation] dt and is fine enough for the gamma simulated; the
  gamma = 250 blow-ups at dt = 0.005 are a sampled-control artefact (scipy's continuous-time
  closed loop stays bounded from the same states).
"""

from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from certify.model.problem import load_problem
from certify.pipeline.run import run_problem
from certify.report.document import render_markdown, _validation_blocks
from certify.validation.montecarlo import monte_carlo
from certify.synthesis.kappa import kappa_expression
from certify.validation.validate import MAX_STEPS, STEP_RATE, region_sampler, step_rule, validate

HERE = Path(__file__).parent / "problems"


@pytest.fixture(scope="module")
def small_basin():
    outcome = run_problem(load_problem(HERE / "small-basin.toml"), validation=False)
    assert outcome.certificate.verdict == "certified" and outcome.certificate.V["kind"] == "polynomial"
    return outcome.certificate, outcome.normal_form


@pytest.fixture(scope="module")
def complex_pair():
    outcome = run_problem(load_problem("problems/linear-complex-pair.toml"), validation=False)
    assert outcome.certificate.V["kind"] == "quadratic"
    return outcome.certificate, outcome.normal_form


Z_BY_HAND = {"eta1": lambda e: e[:, 0], "eta2": lambda e: e[:, 1], "sin(eta1)": lambda e: np.sin(e[:, 0]),
             "cos(eta1)": lambda e: np.cos(e[:, 0])}


def _V_polynomial(certificate, eta: np.ndarray) -> np.ndarray:
    """V(w), w = z(eta) - z_e, from the stored exponents and coefficients (z written by hand above)."""
    V = certificate.V
    z = np.column_stack([Z_BY_HAND[text](eta) for text in V["z_of_eta"].values()])
    w = z - np.array(V["z_e"])
    exponents, coefficients = np.array(V["polynomial"]["exponents"]), np.array(V["polynomial"]["coefficients"])
    return np.array([sum(c * np.prod(p ** e) for e, c in zip(exponents, coefficients)) for p in w])


def _zero_dynamics_converge(eta0, h_e: float, eta_e) -> bool:
    """eta1' = -eta1 + eta1^3 + eta2, eta2' = -eta2 + h_e, by scipy (stops if |eta| > 100)."""
    def escape(_t, y):
        return 100.0 - np.max(np.abs(y))
    escape.terminal = True
    solution = solve_ivp(lambda _t, y: [-y[0] + y[0] ** 3 + y[1], -y[1] + h_e], (0.0, 60.0), eta0,
                         method="DOP853", rtol=1e-10, atol=1e-12, events=escape)
    return solution.status == 0 and np.linalg.norm(solution.y[:, -1] - eta_e) < 1e-6


def test_polynomial_V_samples_lie_in_the_region(small_basin):
    certificate, nf = small_basin
    rho = certificate.region["rho"]
    sample, _ = region_sampler(certificate, nf)
    x, eta, V = sample(np.random.default_rng(1), 24, True)
    assert len(x) == 24
    independent = _V_polynomial(certificate, x[:, 1:])        # eta = (e1, e2) of the state x
    assert np.all(independent <= rho) and np.allclose(independent, V)
    h_e = certificate.mu_e / 2.0                               # Gamma_1 mu_e, gamma = 2: on the manifold h = x
    assert np.allclose(x[:, 0], h_e)
    for start in x[:, 1:]:                                     # the truth: every inside sample converges
        assert _zero_dynamics_converge(start, h_e, certificate.eta_e)
    outside, _, V_out = sample(np.random.default_rng(2), 6, False)
    assert len(outside) == 6
    assert np.all(_V_polynomial(certificate, outside[:, 1:]) > rho) and np.all(V_out <= 3 * rho + 1e-12)


def test_recast_polynomial_V_samples_lie_in_the_region():
    """The pendulum's V is a polynomial in w = (sin eta1, cos eta1, eta2) - z_e (recast coordinates)."""
    outcome = run_problem(load_problem("problems/pendulum-internal.toml"), validation=False)
    certificate, nf = outcome.certificate, outcome.normal_form
    assert list(certificate.V["z_of_eta"].values()) == ["sin(eta1)", "cos(eta1)", "eta2"]
    assert [str(e) for e in nf.eta] == ["theta", "omega"]
    sample, _ = region_sampler(certificate, nf)
    x, _, _ = sample(np.random.default_rng(4), 24, True)
    assert len(x) == 24 and np.all(_V_polynomial(certificate, x[:, 2:]) <= certificate.region["rho"])
    assert np.all((0 <= x[:, 0]) & (x[:, 0] <= 1) & (np.abs(x[:, 2]) <= 1.5) & (np.abs(x[:, 3]) <= 2))   # [domain]
    outside, _, _ = sample(np.random.default_rng(5), 6, False)
    assert len(outside) and np.all(_V_polynomial(certificate, outside[:, 2:]) > certificate.region["rho"])


def test_quadratic_V_samples_lie_in_the_region(complex_pair):
    certificate, nf = complex_pair
    P, centre, rho = np.array(certificate.V["P"]), np.array(certificate.V["center"]), certificate.region["rho"]
    sample, _ = region_sampler(certificate, nf)
    x, _, _ = sample(np.random.default_rng(3), 24, True)
    d = x[:, 2:] - centre                                      # eta = (x3, x4)
    assert [str(e) for e in nf.eta] == ["x3", "x4"]
    assert len(x) == 24 and np.all(np.einsum("ki,ij,kj->k", d, P, d) <= rho)


def test_small_basin_is_not_refuted_and_honours_dt(small_basin):
    certificate, nf = small_basin
    validated, summary = validate(certificate, nf)
    assert validated.verdict == "certified"                    # before: "BUG OR FALSE CERTIFICATE ... refuted"
    mc = summary["monte_carlo"]
    assert not mc["diverged"] and mc["inside"]["fraction_bounded"] == 1.0 and mc["inside_V_max"] <= mc["rho"]
    assert mc["dt"] == 0.001 and summary["filter_from_x0"]["dt"] == 0.001    # [simulation] dt, not 0.005
    assert "[simulation] dt = 0.001" in mc["dt_rule"]


def test_a_divergence_inside_a_claimed_region_is_inconclusive_never_refuted(small_basin):
    certificate, nf = small_basin
    false = certificate.with_(region=dict(certificate.region, rho=40 * certificate.region["rho"]))
    validated, summary = validate(false, nf, t_final=10.0)
    assert validated.verdict == "inconclusive"
    assert validated.reason.startswith("internal inconsistency: ")
    assert "inside the certified region" in validated.reason and certificate.reason in validated.reason
    found = summary["inconsistency"]
    assert found["V"] <= found["rho"] and f"{found['x0'][0]:.6g}"[:4] in validated.reason
    # the truth (scipy): from that state the zero dynamics do not converge, the edited rho was false
    assert not _zero_dynamics_converge(found["eta"], certificate.mu_e / 2.0, certificate.eta_e)


def test_a_positive_feedback_divergence_at_a_low_gamma_is_a_note(complex_pair):
    certificate, nf = complex_pair
    low = certificate.with_(gamma=dict(certificate.gamma, gamma_min=0.5))
    validated, summary = validate(low, nf, t_final=15.0)
    assert validated.verdict == "certified" and "Theorem 2" in summary["note"]
    assert summary["monte_carlo"]["diverged"] and "inconsistency" not in summary


def test_step_rule():
    assert step_rule(0.001, 30.0, [5.0, 5.0], why_rates="")[:2] == (0.001, 30.0)
    dt, horizon, why = step_rule(0.005, 30.0, [250.0, 250.0], why_rates="the gammas simulated")
    assert dt == pytest.approx(STEP_RATE / 250) and horizon == 30.0 and "too coarse" in why
    dt, horizon, why = step_rule(0.001, 1000.0, [1e4], why_rates="")
    assert dt == pytest.approx(5e-6) and horizon == pytest.approx(MAX_STEPS * 5e-6) and "shortened" in why


def _continuous_loop_bounded(certificate, x0, gamma: float, t_final: float) -> bool:
    """The min-phase loop in continuous time, by hand: x1'' = u, u = kappa_gamma(x3, x4) - gamma^2 x1 - 2 gamma x2."""
    kappa = certificate.kappa
    K, mu_e, eta_e = np.array(kappa["K"]), kappa["mu_e"], np.array(kappa["eta_e"])
    scale = (gamma / kappa["gamma_scaling"]["gamma_min"]) ** 2

    def rhs(_t, x):
        u = scale * max(0.0, mu_e - K @ (x[2:] - eta_e)) - gamma**2 * x[0] - 2 * gamma * x[1]
        return [x[1], u, 0.2 * x[2] + x[3] + x[0], -x[2] + 0.2 * x[3]]

    solution = solve_ivp(rhs, (0.0, t_final), x0, method="LSODA", rtol=1e-9, atol=1e-11)
    return solution.success and np.max(np.abs(solution.y)) < 1e3 and solution.y[0].min() > -1e-6


def test_gamma_250_blow_ups_at_dt_0005_are_a_sampled_control_artefact(complex_pair):
    certificate, nf = complex_pair
    problem, gamma, t_final = nf.problem, 250.0, 20.0
    sample, _ = region_sampler(certificate, nf, gamma)
    x0, _, _ = sample(np.random.default_rng(0), 4, True)
    for start in x0:                                           # the truth: bounded and safe
        assert _continuous_loop_bounded(certificate, start, gamma, t_final)
    kappa = kappa_expression(certificate, nf)

    def batch(dt):
        return monte_carlo(problem, "minphase", kappa=kappa, gamma=gamma, inside_sampler=lambda _r, n: x0[:n],
                           runs=len(x0), t_final=t_final, dt=dt)

    coarse = batch(0.005)                                      # dt * gamma = 1.25: the old step
    assert coarse.inside.blew_up.all()                         # the artefact that was blamed on the problem
    dt, _, _ = step_rule(problem.dt, t_final, [gamma, gamma], why_rates="")
    fine = batch(dt)
    assert not fine.diverged and fine.inside.safe.all()


def test_report_shows_monte_carlo_safety(small_basin):
    certificate, nf = small_basin
    _, summary = validate(certificate, nf, t_final=5.0)
    mc = summary["monte_carlo"]
    text = render_markdown(_validation_blocks(certificate.with_(validation=summary)))
    assert "| safe (h >= -1e-6) | 100 % |" in text and f"| min h | {mc['inside']['min_h']:.4g} |" in text
    unsafe = dict(summary, monte_carlo=dict(mc, inside=dict(mc["inside"], fraction_safe=0.5, min_h=-0.25)))
    text = render_markdown(_validation_blocks(certificate.with_(validation=unsafe)))
    assert "Safety failures" in text and "min h = -0.25" in text and "| safe (h >= -1e-6) | 50 % |" in text
