"""Minimum phase with a bounded barrier input: the sublevel set on which kappa(eta) is achievable with u in U.

Truths by hand. HAND: x1' = x2, x2' = x3 + u, x3' = x1 - x3, h = x1, k = [6, 5] (gamma = 2, 3), LQR
target x_e = (1, 0, 1). eta = x3 sees phi only through h, A_eta = -1 (fixed input), mu_e = 6 and
eta_e = mu_e / 6 = 1. On the boundary phi = Gamma mu_e: x1 = mu_e / 6, x2 = 0, so mu(x, u) = u + 6 x1
+ 5 x2 + x3 = u + mu_e + eta, and mu = mu_e needs u = -eta: with |u| <= u_max, kappa is achievable iff
|eta| <= u_max. The largest interval around eta_e inside it is |eta - eta_e| <= u_max - |eta_e|, i.e.
V = P (eta - eta_e)^2 <= P (u_max - 1)^2 whatever P is; for u_max < 1 even the equilibrium needs
|u| = 1 > u_max: no set. linear-siso-bounded has L_f^2 h = 0: on the boundary u = 0, never restricted.
"""

from __future__ import annotations

import pytest
import sympy

from certify.analysis.normal_form import normal_form
from certify.model.problem import load_problem, problem_from_text
from certify.synthesis.bounded_minphase import bounded_zero_dynamics
from certify.synthesis.verdict import certify_problem
from helpers import PROBLEMS

HAND = """
[problem]
name = "hand-bounded"
[system]
states = ["x1", "x2", "x3"]
inputs = ["u"]
[parameters]
u_max = 2.0
[inputs]
bounds = {{ u = ["-u_max", "u_max"] }}
[dynamics]
f = ["x2", "x3", "x1 - x3"]
g = [["0"], ["1"], ["0"]]
[cbf]
h = "x1"
k = [6, 5]
[reference]
lqr = {{ Q = [1, 1, 1], R = [1], x_e = [1, 0, 1] }}
"""


def _entry(problem):
    nf = normal_form(problem)
    certificate = certify_problem(problem, nf=nf)
    return certificate, bounded_zero_dynamics(nf, certificate)


@pytest.mark.parametrize("u_max, half_width", [(2, 1), (sympy.Rational(3, 2), sympy.Rational(1, 2)), (5, 4)])
def test_the_interval_is_the_hand_one(u_max, half_width):
    problem = problem_from_text(HAND.format(), source="hand.toml", overrides={"u_max": float(u_max)})
    certificate, entry = _entry(problem)
    assert certificate.method == "lmi-fixed-input" and certificate.eta_e == [1.0] and certificate.mu_e == 6.0
    P = sympy.Rational(certificate.V["P_exact"][0][0])
    assert entry["status"] == "computed" and entry["rho_region"] == "oo"
    assert sympy.Rational(entry["rho"]) / P == half_width**2  # |eta - 1| <= u_max - 1, exactly


def test_no_set_when_the_equilibrium_itself_needs_more_than_u_max():
    problem = problem_from_text(HAND.format(), source="hand.toml", overrides={"u_max": 0.5})
    _, entry = _entry(problem)
    assert entry["rho"] == "0"


def test_a_boundary_that_needs_no_input_is_never_restricted():
    certificate, entry = _entry(load_problem(PROBLEMS / "linear-siso-bounded.toml"))
    assert entry["rho"] == "oo" and all(p["rho_upper"] == p["rho_lower"] == "oo" for p in entry["pieces"])


def test_saturated_feedback_takes_both_pieces():
    text = (PROBLEMS / "linear-complex-pair.toml").read_text().replace(
        "[dynamics]", '[inputs]\nbounds = { u = [-1, 1] }\n\n[dynamics]').replace('f = ["x2", "0",', 'f = ["x2", "x3",')
    certificate, entry = _entry(problem_from_text(text, source="pair.toml"))
    assert certificate.kappa["kind"] == "saturated-linear"
    assert [p["piece"] for p in entry["pieces"]] == ["kappa = 0 (saturated piece)", "kappa = mu_e - K (eta - eta_e)"]
    rho = sympy.Rational(entry["rho"])
    assert 0 < rho < sympy.Rational(certificate.region["rho"])  # |u| = |x3| <= 1 cuts the region
