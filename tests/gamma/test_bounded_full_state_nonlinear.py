"""The full state under input bounds for a polynomial system (certify/gamma/bounded_nonlinear.py).

Truths by hand and by a small RK4 integrator written here (tests/gamma/problems/polynomial-bounded-interior.toml):
h = x1, k = gamma, mu(x, u) = u - z^2 + (gamma - 1) x1, and the law mu = gamma mu_e needs

    u(x) = gamma mu_e + (1 - gamma) x1 + z^2,

so in the loop's coordinates (w = x1 - mu_e, e = z) u_max - u = u_max - mu_e - (1 - gamma) w - e^2. From
x0 = (1/2, 1/2), u(x0) = gamma (mu_e - 1/2) + 3/4 > u_max above gamma* = (u_max - 3/4) / (mu_e - 1/2): there the
law leaves U at once, so no gamma above gamma* can be admissible. At every claimed gamma the integrator runs the
system itself under that u from x0 and finds |u| <= u_max all the way and the state converging to (mu_e, 0).
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy

from certify.analysis.normal_form import normal_form
from certify.gamma.bounded import bounded_full_state
from certify.model.problem import load_problem
from certify.sos import Polynomial
from certify.synthesis.verdict import certify_problem
from helpers import PROBLEMS, TESTS

FILE = TESTS / "gamma" / "problems" / "polynomial-bounded-interior.toml"


def law(x: np.ndarray, gamma: float, mu_e: float) -> float:
    """The input that makes mu = gamma mu_e (by hand, module docstring)."""
    return gamma * mu_e + (1 - gamma) * x[0] + x[1] ** 2


def run_law(gamma: float, mu_e: float, t_final: float = 60.0, dt: float = 2e-3) -> tuple[float, float, np.ndarray]:
    """(max u, min u, final state) of the system x1' = -x1 - z^2 + u, z' = z (x1^2 - 3 x1 + 7/4) from x0 (own RK4)."""
    def flow(x):
        return np.array([-x[0] - x[1] ** 2 + law(x, gamma, mu_e), x[1] * (x[0] ** 2 - 3 * x[0] + 1.75)])

    x, inputs = np.array([0.5, 0.5]), []
    for _ in range(int(t_final / dt)):
        inputs.append(law(x, gamma, mu_e))
        a = flow(x)
        b = flow(x + dt / 2 * a)
        c = flow(x + dt / 2 * b)
        d = flow(x + dt * c)
        x = x + dt / 6 * (a + 2 * b + 2 * c + d)
    return max(inputs), min(inputs), x


def _entry(u_max: float):
    problem = load_problem(FILE, {"u_max": u_max})
    nf = normal_form(problem)
    certificate = certify_problem(problem, nf=nf)
    return certificate, bounded_full_state(nf, certificate)


@pytest.mark.parametrize("u_max, interval", [(4.0, [1.0, 2.0]), (2.5, [1.0, 1.0])])
def test_the_admissible_gammas_are_truly_admissible(u_max, interval):
    certificate, entry = _entry(u_max)
    mu_e = certificate.mu_e
    assert certificate.kappa["kind"] == "constant" and abs(mu_e - 1.5) < 0.05  # the fastest decay, on the design grid
    assert entry["status"] == "computed" and entry["method"] == "composite-input-sprocedure"
    assert entry["gamma_interval"] == interval
    threshold = (u_max - 0.75) / (mu_e - 0.5)
    assert interval[1] < threshold  # above it x0 itself needs u > u_max
    claimed = [s for s in entry["steps"] if s["outcome"] == "admissible"]
    assert [s["gamma"] for s in claimed] == [g for g in entry["grid"] if interval[0] <= g <= interval[1]]
    for step in claimed:
        high, low, final = run_law(step["gamma"], mu_e)
        assert -u_max <= low and high <= u_max  # the integrator agrees: u stays in U from x0
        assert np.allclose(final, [mu_e, 0.0], atol=1e-3)  # and the state converges
    for step in entry["steps"]:
        if step["gamma"] > threshold:
            assert step["outcome"] == "not admissible" and "x0" in step["detail"]


def test_the_upper_slack_is_the_hand_one():
    certificate, entry = _entry(4.0)
    mu_e = sympy.Rational(certificate.mu_e)
    w, e = sympy.symbols("w1 e1")
    for step in (s for s in entry["steps"] if s["outcome"] == "admissible"):
        slacks = {s["side"]: s for s in step["input_proof"]["slacks"]}
        assert set(slacks) == {"upper", "lower", "x1 >= 1/4", "x1 <= 11/4", "z >= -1", "z <= 1"}
        g = sympy.Rational(step["gamma"])
        hand = 4 - mu_e - (1 - g) * w - e**2
        stored = Polynomial.from_dict(slacks["upper"]["polynomial"]).to_sympy()
        gap = sympy.expand(stored.subs({sympy.Symbol("w1"): w, sympy.Symbol("e1"): e}) - hand)
        assert all(abs(float(c)) < 1e-9 for c in sympy.Poly(gap, w, e).coeffs())


def test_the_edge_equilibrium_of_polynomial_bounded_says_why():
    """polynomial-bounded: x0 = (2, 1/2) lies on the domain edge x1 = 2, which the box composite needs to keep."""
    problem = load_problem(PROBLEMS / "polynomial-bounded.toml")
    nf = normal_form(problem)
    entry = bounded_full_state(nf, certify_problem(problem, nf=nf))
    assert entry["status"] == "computed" and entry["gamma_interval"] is None
    assert all(s["outcome"] == "not admissible" and "x1 <= 2" in s["detail"] for s in entry["steps"])
