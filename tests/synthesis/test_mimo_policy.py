"""certify's design of the free input directions (nonlinear, several inputs; paper Def. 6).

Truths by hand: the paper's cart-pole with force and torque (eq. cart-pole-mimo) has
(1 + sin^2 th) s'' = -th'^2 sin th + cos th sin th + u1 + cos th u2, so the equality
(1 + sin^2 th)(s'' + k1 s + k2 s') = 0 written in x and u makes s'' = -k1 s - k2 s' whatever the
torque u2 is. The LQR gain of the double integrator (Q = I, R = 1) is K = [1, sqrt(3)]. Both are
re-established here: the first with an RK4 of the paper's equations written in this file (u2 an
arbitrary torque, u1 solved from the stored equality), compared with the matrix exponential of the
linear law; the second in closed form.
"""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
import sympy

from certify.certificate.check import check_certificate
from certify.model.expressions import parse_expression
from certify.model.problem import load_problem
from certify.synthesis.verdict import certify_problem

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def cartpole() -> dict:
    return json.loads(certify_problem(load_problem(ROOT / "problems" / "cartpole-mimo.toml")).dumps())


def _cartpole_xdot(x: np.ndarray, u1: float, u2: float) -> np.ndarray:
    """The paper's eq. cart-pole-mimo (no drag), written here independently of certify."""
    s, th, sd, thd = x
    d = 1 + math.sin(th) ** 2
    sdd = (-thd**2 * math.sin(th) + math.cos(th) * math.sin(th) + u1 + math.cos(th) * u2) / d
    thdd = (-thd**2 * math.cos(th) * math.sin(th) + 2 * math.sin(th) + math.cos(th) * u1 + 2 * u2) / d
    return np.array([sd, thd, sdd, thdd])


def test_cartpole_mimo_is_certified_under_the_designed_equality(cartpole):
    assert cartpole["verdict"] == "certified" and cartpole["condition"] == "closed-loop"
    assert cartpole["method"] == "lmi-designed-policy"
    K = [float(sympy.Rational(k)) for k in cartpole["zero_dynamics"]["design"]["K"][0]]
    assert K == pytest.approx([1.0, math.sqrt(3)], abs=1e-3)  # LQR of the double integrator, by hand
    assert np.array(cartpole["zero_dynamics"]["A"]) == pytest.approx(np.array([[0, 1], [-K[0], -K[1]]]))
    assert cartpole["zero_dynamics"]["b"] == [0.0, 0.0]  # the designed zero dynamics do not see mu
    assert np.max(np.linalg.eigvals(np.array(cartpole["zero_dynamics"]["A"])).real) == pytest.approx(-math.sqrt(3) / 2,
                                                                                                      abs=1e-3)
    report = check_certificate(copy.deepcopy(cartpole))
    assert report.passed, [c for c in report.checks if not c.ok]


def test_the_stored_equality_makes_the_cart_follow_the_linear_law_exactly(cartpole):
    """RK4 of the true cart-pole, u2 an arbitrary torque, u1 from the stored equality (solved by sympy here)."""
    design = cartpole["zero_dynamics"]["design"]
    names = {n: sympy.Symbol(n) for n in ("s", "theta", "sdot", "thetadot", "u1", "u2")}
    equality = parse_expression(design["equalities"][0], names, key="test")
    u1_of = sympy.lambdify([names[n] for n in ("s", "theta", "sdot", "thetadot", "u2")],
                           sympy.solve(equality, names["u1"])[0])
    A = np.array(cartpole["zero_dynamics"]["A"])
    x, dt = np.array([0.3, 0.4, -0.2, 0.1]), 1e-3

    def field(x, t):
        u2 = 2 * math.sin(3 * t) - x[1]  # any torque: the equality takes care of the cart
        return _cartpole_xdot(x, float(u1_of(*x, u2)), u2)

    t = 0.0
    for _ in range(3000):
        k1 = field(x, t)
        k2 = field(x + dt / 2 * k1, t + dt / 2)
        k3 = field(x + dt / 2 * k2, t + dt / 2)
        k4 = field(x + dt * k3, t + dt)
        x, t = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), t + dt
    expected = scipy.linalg.expm(A * t) @ np.array([0.3, -0.2])
    assert [x[0], x[2]] == pytest.approx(expected, abs=1e-8)


@pytest.mark.parametrize("mutation", ["gain", "equality", "A"])
def test_a_tampered_design_breaks_the_check(cartpole, mutation):
    data = copy.deepcopy(cartpole)
    design = data["zero_dynamics"]["design"]
    if mutation == "gain":
        design["K"] = [["1", "2"]]
    elif mutation == "equality":
        old = design["equalities"][0]
        design["equalities"][0] = old.replace("433*sdot/250", "433*sdot/251")
        data["zero_dynamics"]["policy"] = data["zero_dynamics"]["policy"].replace(old, design["equalities"][0])
        for claim in data["claims"]:
            claim["statement"] = claim["statement"].replace(old, design["equalities"][0])
    else:
        data["zero_dynamics"]["A"][1][1] = -2.0
    assert not check_certificate(data).passed
