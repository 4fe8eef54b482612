"""Filter feasibility of the cart-pole with a force limit on S_phi: the hand threshold F* = 769/6.

problems/cartpole-drag-bounded.toml states the analysis: mu_max = a + F |b| depends on (theta, thetadot)
only; over S_phi = {h >= 0, psi_1 >= 0} within |thetadot| <= 5 the largest force needed, -a / |b|, is at
cos(theta) = 4/5, sin(theta) = -+3/5, thetadot = -+5, where mu_max = (6 F - 769) / 17. So F = 129 is feasible
everywhere on S_phi (certified by the interval subdivision), F = 128 is not (refuted, mu_max = -1/17 at
the corner). A saturated min-norm filter simulated here (own RK4) from that corner keeps mu >= 0 and
psi_1 >= 0 for F = 150 and loses both for F = 100.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from certify.analysis.normal_form import normal_form
from certify.model.problem import load_problem
from certify.synthesis.filter_feasibility import feasibility_section
from helpers import PROBLEMS

FILE = PROBLEMS / "cartpole-drag-bounded.toml"


def _section(F: float) -> dict:
    return feasibility_section(normal_form(load_problem(FILE, {"F": F})))


def test_above_the_threshold_the_interval_proof_covers_S_phi():
    section = _section(129.0)
    assert section["verdict"] == "certified" and section["method"] == "interval-cover"
    assert section["set"] == "cascade" and section["variables"] == ["theta", "thetadot"]


def test_below_the_threshold_the_witness_is_the_hand_corner():
    section = _section(128.0)
    assert section["verdict"] == "refuted" and section["set"] == "cascade"
    theta, thetadot = (float(eval_fraction(v)) for v in (section["witness"][1], section["witness"][3]))
    assert abs(abs(theta) - math.asin(3 / 5)) < 1e-3 and abs(abs(thetadot) - 5) < 1e-3 and theta * thetadot > 0
    # the stored bound is half the (irrational) value there, a rational number above it and below 0
    assert 2 * float(eval_fraction(section["mu_max_at_witness"])) == pytest.approx(-1 / 17, abs=2e-3)


def eval_fraction(text: str):
    from fractions import Fraction

    return Fraction(text)


def _rhs(x, u, b=4.0):
    _, th, sd, td = x
    sn, cs = math.sin(th), math.cos(th)
    den = 1 + sn**2
    return np.array([sd, td, (-td**2 * sn + cs * sn - b * sd / cs * (1 + sn**2) + u) / den,
                     (-td**2 * cs * sn + 2 * sn + cs * u) / den])


def _barrier(x):
    """(a, b) of mu = a + b u at gamma = (10, 10), h = cos(theta) - 1/2 (the problem file's hand formulas)."""
    th, td = x[1], x[3]
    sn, cs = math.sin(th), math.cos(th)
    return -20 * td * sn - (td**2 * cs + 2 * sn**2) / (1 + sn**2) + 100 * cs - 50, -sn * cs / (1 + sn**2)


def simulate(F: float, t_final: float = 2.0, dt: float = 1e-4) -> tuple[float, float]:
    """(min mu, min psi_1) of the saturated min-norm filter (u_ref = 0) from the corner state."""
    x = np.array([0.0, math.atan2(-0.6, 0.8), 0.0, -5.0])
    low_mu = low_psi = math.inf
    for _ in range(int(t_final / dt)):
        a, b = _barrier(x)
        u = float(np.clip(0.0 if a >= 0 else -a / b, -F, F))
        low_mu = min(low_mu, a + b * u)
        low_psi = min(low_psi, -x[3] * math.sin(x[1]) + 10 * (math.cos(x[1]) - 0.5))
        k1 = _rhs(x, u)
        k2 = _rhs(x + dt / 2 * k1, u)
        k3 = _rhs(x + dt / 2 * k2, u)
        k4 = _rhs(x + dt * k3, u)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return low_mu, low_psi


def test_a_simulation_agrees_with_the_threshold():
    mu, psi = simulate(150.0)
    assert mu >= -1e-9 and psi >= -1e-9
    mu, psi = simulate(100.0)
    assert mu == pytest.approx((6 * 100 - 769) / 17, rel=1e-9) and psi < -0.05
