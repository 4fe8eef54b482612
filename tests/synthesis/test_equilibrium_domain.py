"""An equilibrium whose full state leaves the domain is no candidate (certify.synthesis.nonlinear._domain_test).

zero-input-outside-domain: h = x1, x1' = u, x2' = -x2 + x2^3/10 + x1, domain x1 in [1/10, 2]. On the manifold
phi = Gamma mu_e the CBF state is x1 = mu_e / gamma = mu_e, so mu_e = 0 (preferred since issue 14) has x1 = 0
outside the domain; `certify run` used to stop with "the equilibrium has x1 = 0 outside the domain".
"""
from pathlib import Path

import numpy as np

from certify.model.problem import load_problem
from certify.pipeline.run import run_problem

HERE = Path(__file__).parent / "problems"


def test_the_zero_input_outside_the_domain_is_skipped_not_fatal():
    certificate = run_problem(load_problem(HERE / "zero-input-outside-domain.toml"), validation=False).certificate
    assert certificate.verdict == "certified", certificate.reason
    mu_e, (eta_e,) = certificate.mu_e, certificate.eta_e
    assert 0.1 <= mu_e <= 2.0                              # x1 = mu_e on the manifold, inside [1/10, 2]
    assert abs(-eta_e + eta_e ** 3 / 10 + mu_e) < 1e-9      # the hand equilibrium equation
    assert -1 + 3 * eta_e ** 2 / 10 < 0                      # and it is the stable root (by hand)
    assert "in the domain" in certificate.reason            # why mu_e = 0 was not taken
    # our own RK4 of the zero dynamics from the region's far side converges to eta_e
    eta, dt = eta_e + 1.0, 0.01
    f = lambda e: -e + e ** 3 / 10 + mu_e                    # noqa: E731
    for _ in range(2000):
        k1 = f(eta); k2 = f(eta + dt / 2 * k1); k3 = f(eta + dt / 2 * k2); k4 = f(eta + dt * k3)  # noqa: E702
        eta += dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert abs(eta - eta_e) < 1e-6 and np.isfinite(eta)
