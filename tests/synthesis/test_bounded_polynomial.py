"""Minimum phase with a bounded barrier input for a polynomial system (S-procedure per slack).

Truths by hand (problems/polynomial-bounded.toml): h = x1, gamma = 1, mu(x, u) = u - z^2, zero dynamics
z' = z - mu z. On the boundary x1 = kappa(z), mu = kappa needs u = kappa + z^2, so with |u| <= u_max:

* constant kappa = mu_e: achievable iff z^2 <= u_max - mu_e (none at all when mu_e > u_max);
* kappa = 2 + z^2 (closed loop z' = -z - z^3, V = z^2 decreases: V' = -2 z^2 - 2 z^4, by hand):
  u = 2 + 2 z^2 <= u_max iff z^2 <= (u_max - 2) / 2, i.e. V <= 1 at u_max = 4.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

from certify.analysis.normal_form import normal_form
from certify.model.certificate import Certificate
from certify.model.problem import load_problem, problem_from_text
from certify.sos import Polynomial
from certify.synthesis.bounded_minphase import bounded_zero_dynamics
from certify.synthesis.verdict import certify_problem
from helpers import PROBLEMS

FILE = PROBLEMS / "polynomial-bounded.toml"


def _run(u_max: float):
    problem = problem_from_text(FILE.read_text(), source=str(FILE), overrides={"u_max": u_max})
    nf = normal_form(problem)
    certificate = certify_problem(problem, nf=nf)
    return nf, certificate, bounded_zero_dynamics(nf, certificate)


def _z_in_sublevel(V: dict, rho: Fraction) -> np.ndarray:
    """The z of a dense grid of the domain |z| <= 1.5 with V(z - z_e) <= rho."""
    z = np.linspace(-1.5, 1.5, 30001)
    values = Polynomial.from_dict(V["polynomial"]).evaluate((z - V["z_e"][0])[:, None])
    return z[np.asarray(values).ravel() <= float(rho)]


@pytest.mark.parametrize("u_max", [4.0, 3.0])
def test_constant_kappa_the_region_is_the_hand_interval(u_max):
    nf, certificate, entry = _run(u_max)
    assert certificate.verdict == "certified" and certificate.kappa["kind"] == "constant"
    mu_e = certificate.mu_e
    assert 1 < mu_e <= 2  # h = x1 <= 2 on the domain
    assert entry["status"] == "computed" and entry["method"] == "sos-s-procedure"
    rho, rho_region = Fraction(entry["rho"]), Fraction(entry["rho_region"])
    assert rho < rho_region  # the bound shrinks the certified region
    z = _z_in_sublevel(certificate.V, rho)
    hand = u_max - mu_e  # z^2 <= u_max - mu_e, exactly where u = mu_e + z^2 <= u_max
    assert np.max(z**2) <= hand + 1e-12  # sound: every z of the set has an admissible u
    assert np.max(z**2) >= 0.97 * hand  # and close to the hand interval
    assert [s["side"] for s in entry["slacks"]] == ["upper", "lower"]
    assert Fraction(entry["slacks"][1]["rho"]) == rho_region  # u >= -u_max never binds


def test_no_set_when_mu_e_itself_needs_more_than_u_max():
    nf, certificate, entry = _run(1.5)  # u = mu_e + z^2 >= mu_e > 1.5 everywhere
    assert certificate.mu_e > 1.5
    assert entry["status"] == "computed" and entry["rho"] == "0"


def _hand_certificate() -> Certificate:
    """kappa = 2 + z^2 with V = z^2 on the domain |z| <= 3/2 (V' = -2 z^2 - 2 z^4 by hand)."""
    V = Polynomial.from_dict({"variables": ["w1"], "exponents": [[2]], "coefficients": [1.0]})
    box = Polynomial.from_dict({"variables": ["w1"], "exponents": [[0], [2]], "coefficients": [2.25, -1.0]})
    return Certificate(problem="polynomial-bounded", verdict="certified", condition="positive-feedback",
                       method="sos-positive-feedback", reason="by hand", mu_e=2.0, eta_e=[0.0],
                       kappa={"kind": "user", "expression": "eta1**2 + 2"},
                       V={"kind": "polynomial", "variables": ["w1"], "z_of_eta": {"w1": "eta1"}, "z_e": [0.0],
                          "polynomial": V.to_dict()},
                       region={"kind": "sublevel", "rho": 2.25, "constraints": [box.to_dict()], "equalities": []})


def test_polynomial_kappa_the_region_is_the_hand_one():
    nf = normal_form(load_problem(FILE))
    entry = bounded_zero_dynamics(nf, _hand_certificate())
    upper = entry["slacks"][0]
    assert upper["side"] == "upper"
    # the slack u_max - 2 - 2 z^2 = 2 - 2 w^2, exactly
    slack = Polynomial.from_dict(upper["polynomial"]).to_sympy()
    assert str(slack.expand()) in ("2.0 - 2.0*w1**2", "-2.0*w1**2 + 2.0")
    assert 0.97 <= Fraction(entry["rho"]) <= 1  # V = z^2 <= 1, the hand set
