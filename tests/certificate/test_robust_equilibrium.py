"""An SOS proof about an irrational (Krawczyk-boxed) equilibrium, re-proved about the TRUE equilibrium (issue 14).

Hand truths. u1^2 + u2^2 + d u1 u2 is SOS iff |d| <= 2, so a perturbation of the u1 u2 coefficient within
[-1, 1] must be absorbed by the identity Gram and one within [-5/2, 5/2] must not; a linear term cannot be
absorbed by a Gram in the monomials (u1, u2). (u + s)^2 = u^2 + 2 s u + s^2 for every s. System cases:
eta2' = 2 - eta2^2 (equilibrium sqrt(2), mu cannot move it) and the recast pendulum eta2' = -eta2 - sin(eta1)
+ 3/10 (equilibrium asin(3/10)): the certificate's V, centred at the true equilibrium computed here with
math.sqrt / math.asin, decreases along the true vector field (evaluated here with numpy), and ``certify check``
proves it exactly (no "sampled" flow line); a proved but wide box, or an edited Gram entry, must fail.
"""

from __future__ import annotations

import copy
import json
import math
from fractions import Fraction

import mpmath
import numpy as np
import pytest

from certify.analysis.enclosure import exact_of
from certify.certificate.check import check_certificate
from certify.certificate.robust_equilibrium import IntervalPolynomial, robust_absorb
from certify.model.problem import problem_from_text
from certify.synthesis.verdict import certify_problem

from helpers import INTERNAL_STATE_PROBLEM

IDENTITY = {"name": "p", "basis": [[1, 0], [0, 1]], "gram": [["1", "0"], ["0", "1"]]}


def _interval(lo: float, hi: float):
    return mpmath.iv.mpf([lo, hi])


def test_a_perturbation_inside_the_gram_margin_is_absorbed_and_one_outside_is_not():
    small = IntervalPolynomial(2, {(1, 1): _interval(-1, 1)})
    large = IntervalPolynomial(2, {(1, 1): _interval(-2.5, 2.5)})  # d = 2.5: u1^2 + u2^2 + 2.5 u1 u2 is not SOS
    linear = IntervalPolynomial(2, {(1, 0): _interval(-1e-20, 1e-20)})
    assert robust_absorb(small, [IDENTITY]) == ""
    assert "not PSD" in robust_absorb(large, [IDENTITY])
    assert "no Gram entry" in robust_absorb(linear, [IDENTITY])


def test_shift_by_an_interval_holds_every_shifted_polynomial():
    square = IntervalPolynomial(1, {(2,): mpmath.iv.mpf(1)})
    shifted = square.shifted([_interval(1, 2)])
    for s in (1.0, 1.5, 2.0):  # (u + s)^2 = u^2 + 2 s u + s^2
        assert 2 * s in shifted.terms[(1,)] and s * s in shifted.terms[(0,)] and shifted.terms[(2,)] == 1
    assert (0,) not in square.shifted([_interval(1, 2)], keep_constant=False).terms
    assert exact_of(mpmath.iv.mpf(0.25).a) == Fraction(1, 4)


SQRT2 = ("sqrt2-fixed", '"a", "b"', '"-a + x1", "2 - b**2"', '["0"], ["0"]', "a = [-1, 1], b = [0.5, 3]", "0.1, 1.5")
PENDULUM = ("pendulum-offset", '"a", "b", "c"', '"b", "-sin(a) - b + 0.3", "-c + x1"', '["0"], ["0"], ["0"]',
            "a = [-1, 1], b = [-1, 1], c = [-1, 3]", "0.1, 0.1, 0.5")


@pytest.fixture(scope="module")
def sqrt2() -> dict:
    name, states, f, g, bounds, x0 = SQRT2
    text = INTERNAL_STATE_PROBLEM.format(name=name, states=states, f=f, g=g, bounds=bounds, x0=x0)
    return json.loads(certify_problem(problem_from_text(text, source=name)).dumps())


def _checks(data) -> dict[str, tuple[bool, str]]:
    return {name: (ok, detail) for name, ok, detail in check_certificate(copy.deepcopy(data)).checks}


def _robust(checks) -> tuple[bool, str]:
    return next(v for k, v in checks.items() if k.startswith("SOS identities hold for the true flow about the true"))


def _V(data):
    poly = data["V"]["polynomial"]
    return [(np.array(e), float(c)) for e, c in zip(poly["exponents"], poly["coefficients"])]


def _decrease_margin(data, z_of, flow_of, states) -> float:
    """min over the states of -grad V(u) . dz/dt - eps |u|^2, u = z(eta) - z(e*), computed here with numpy."""
    terms, eps = _V(data), float(data["proof"]["epsilon"])
    worst = np.inf
    for eta, z_star in states:
        u, zdot = z_of(eta) - z_star, flow_of(eta)
        grad = np.zeros(len(u))
        for e, c in terms:
            for i in range(len(u)):
                if e[i]:
                    k = e.copy(); k[i] -= 1
                    grad[i] += c * e[i] * np.prod(u ** k)
        worst = min(worst, float(-grad @ zdot - eps * u @ u))
    return worst


def test_the_certificate_V_centred_at_sqrt2_decreases_and_check_proves_it_exactly(sqrt2):
    assert sqrt2["verdict"] == "certified" and sqrt2["proof"]["equilibrium"]["kind"] == "enclosure"
    mu = float(Fraction(sqrt2["proof"]["equilibrium"]["mu"]))
    e_star = np.array([mu, math.sqrt(2)])  # a' = -a + mu, b' = 2 - b^2: the true equilibrium by hand
    rng = np.random.default_rng(3)
    states = [(e_star + rng.uniform(-0.4, 0.4, 2), e_star) for _ in range(300)]
    margin = _decrease_margin(sqrt2, lambda x: x, lambda x: np.array([-x[0] + mu, 2 - x[1] ** 2]), states)
    assert margin >= -1e-12  # D = 1 here: -V' >= eps |u|^2 about the true equilibrium
    checks = _checks(sqrt2)
    assert all(ok for ok, _ in checks.values()), [k for k, (ok, _) in checks.items() if not ok]
    assert _robust(checks)[0] and "V_decrease" in _robust(checks)[1] and "sublevel0" in _robust(checks)[1]
    flow = next(k for k in checks if k.startswith("proof.flow is"))
    assert "(exact)" in flow and "sampled" not in flow and "offset" in flow
    assert "e* ~" in sqrt2["claims"][0]["statement"]


def test_a_proved_but_wide_box_or_an_edited_gram_fails_the_robust_test(sqrt2):
    wide = copy.deepcopy(sqrt2)
    wide["proof"]["equilibrium"]["enclosure"]["radius"] = "3/10"  # still one zero inside: Krawczyk passes
    checks = _checks(wide)
    assert next(ok for k, (ok, _) in checks.items() if "Krawczyk test" in k)
    assert not _robust(checks)[0]  # a 0.3 shift of the equilibrium is more than the Gram margin absorbs
    bad = copy.deepcopy(sqrt2)
    block = next(g for g in bad["proof"]["sos"]["exact"]["grams"] if g["name"] == "V_decrease")
    block["gram"][0][0] = str(Fraction(block["gram"][0][0]) - 1)
    assert not _robust(_checks(bad))[0]


def test_recast_pendulum_offset_is_proved_about_asin_three_tenths():
    name, states, f, g, bounds, x0 = PENDULUM
    text = INTERNAL_STATE_PROBLEM.format(name=name, states=states, f=f, g=g, bounds=bounds, x0=x0)
    data = json.loads(certify_problem(problem_from_text(text, source=name)).dumps())
    assert data["verdict"] == "certified" and data["proof"]["equilibrium"]["kind"] == "enclosure"
    mu = float(Fraction(data["proof"]["equilibrium"]["mu"]))
    a = math.asin(0.3)  # -sin(a) + 3/10 = 0, b = 0, c = mu
    z_of = lambda x: np.array([math.sin(x[0]), math.cos(x[0]), x[1], x[2]])  # noqa: E731
    flow_of = lambda x: np.array([math.cos(x[0]) * x[1], -math.sin(x[0]) * x[1], -x[1] - math.sin(x[0]) + 0.3,  # noqa: E731
                                  -x[2] + mu])
    rng = np.random.default_rng(5)
    e_star = np.array([a, 0.0, mu])
    states = [(e_star + rng.uniform(-0.3, 0.3, 3), z_of(e_star)) for _ in range(300)]
    assert _decrease_margin(data, z_of, flow_of, states) >= -1e-12
    checks = _checks(data)
    assert all(ok for ok, _ in checks.values()), [k for k, (ok, _) in checks.items() if not ok]
    assert _robust(checks)[0] and "sampled" not in next(k for k in checks if k.startswith("proof.flow is"))
    bad = copy.deepcopy(data)
    bad["region"]["equalities"][0]["coefficients"][0] += 1e-3  # no longer the circle at the shift
    assert not all(ok for ok, _ in _checks(bad).values())
