"""Equilibria that are not rational: a rational point on the curve of equilibria, or a Krawczyk box (issue 14).

Hand truths. eta' = 2 - eta^2 + mu: the equilibria are eta = sqrt(2 + mu), sqrt(2) at mu = 0, and the curve
mu = eta^2 - 2 is rational in eta, so a rational eta_r within 1e-9 of sqrt(2) with mu_r = eta_r^2 - 2 >= 0 is an
exact equilibrium. eta' = -sin(eta) + mu/2: eta = asin(mu/2), pi/6 at mu = 1; with t = tan(eta/2) rational,
sin(eta) = 2t/(1+t^2) and mu = 4t/(1+t^2) is an exact equilibrium. eta' = cos(eta) - eta + mu: eta is bare
as well as inside cos, so no such curve. e1' = -e1 + mu, e2' = 2 - e2^2: e2 = sqrt(2) whatever mu, so no
rational point exists; the equilibrium (mu, sqrt(2)) at mu = 0 gets a box proved by the Krawczyk test, and a
box moved off sqrt(2) must fail ``certify check``; the flow is rebuilt exactly at the
rational shift (certify.certificate.robust_equilibrium proves the identities about sqrt(2) itself). Every exact point is re-verified here in Fraction arithmetic.
"""

from __future__ import annotations

import copy
import json
import math
from fractions import Fraction

import sympy

from certify.analysis.zero_dynamics import MU, ZeroDynamics
from certify.certificate.check import check_certificate
from certify.model.problem import problem_from_text
from certify.synthesis.exact_equilibrium import rational_equilibrium
from certify.synthesis.verdict import certify_problem

from helpers import INTERNAL_STATE_PROBLEM

e1, e2 = sympy.symbols("eta1 eta2", real=True)


def _zd(q, eta) -> ZeroDynamics:
    return ZeroDynamics(eta=tuple(eta), mu=MU, q=tuple(q), leftover=(), manifold=(), eliminated_input=None,
                        free_inputs=())


def _certificate(name, states, f, g, bounds, x0) -> dict:
    text = INTERNAL_STATE_PROBLEM.format(name=name, states=states, f=f, g=g, bounds=bounds, x0=x0)
    return json.loads(certify_problem(problem_from_text(text, source=name)).dumps())


def _failed(data) -> list[str]:
    return [name for name, ok, _ in check_certificate(data).checks if not ok]


def test_sqrt2_moves_onto_an_exact_rational_equilibrium():
    found = rational_equilibrium(_zd([2 - e1**2 + MU], [e1]), [math.sqrt(2)], 0.0)
    eta, mu = Fraction(str(found.eta[0])), Fraction(str(found.mu))
    assert mu == eta * eta - 2 and mu >= 0 and abs(float(eta) - math.sqrt(2)) < 1e-9


def test_sine_equilibrium_is_exact_through_the_half_angle_tangent():
    found = rational_equilibrium(_zd([-sympy.sin(e1) + MU / 2], [e1]), [math.pi / 6], 1.0)
    t = Fraction(str(found.tangents["eta1"]))
    assert Fraction(str(found.mu)) == 4 * t / (1 + t * t)  # mu/2 = sin(2 atan t) = 2t/(1+t^2)
    assert abs(2 * math.atan(float(t)) - math.pi / 6) < 1e-9 and abs(float(found.mu) - 1.0) < 1e-9


def test_a_bare_angle_or_a_coordinate_mu_cannot_move_has_no_rational_point():
    assert rational_equilibrium(_zd([sympy.cos(e1) - e1 + MU], [e1]), [0.739085], 0.0) is None
    assert rational_equilibrium(_zd([-e1 + MU, 2 - e2**2], [e1, e2]), [0.0, math.sqrt(2)], 0.0) is None


def test_sqrt2_problem_certificate_carries_the_exact_point_and_check_reproves_it():
    data = _certificate("sqrt2", '"e"', '"2 - e**2 + x1"', '["0"]', "e = [0.5, 3]", "1.5")
    assert data["verdict"] == "certified", data["reason"]
    record = data["proof"]["equilibrium"]
    assert record["kind"] == "exact"
    eta, mu = Fraction(record["eta"][0]), Fraction(record["mu"])
    assert 2 - eta * eta + mu == 0 and mu >= 0  # q = 2 - eta^2 + mu (Gamma = 1 here)
    assert not _failed(copy.deepcopy(data))
    bad = copy.deepcopy(data)
    bad["proof"]["equilibrium"]["eta"] = [str(eta + Fraction(1, 10**15))]
    assert any("exactly" in name for name in _failed(bad))
    bad = copy.deepcopy(data)
    bad["proof"]["equilibrium"]["mu"] = str(mu + Fraction(1, 10**15))
    assert any("exactly" in name for name in _failed(bad))


def test_sine_problem_certificate_is_exact_on_the_circle():
    data = _certificate("sine", '"e"', '"-sin(e) + x1/2"', '["0"]', "e = [-1, 1.2]", "0.2")
    assert data["verdict"] == "certified", data["reason"]
    record = data["proof"]["equilibrium"]
    assert record["kind"] == "exact" and record["eta"][0].startswith("2*atan(")
    t = Fraction(record["eta"][0][len("2*atan("):-1])
    assert Fraction(record["mu"]) == 4 * t / (1 + t * t)
    shift = data["V"]["z_e"]  # (sin, cos) of the equilibrium: the exact rationals' roundings
    assert abs(shift[0] - float(2 * t / (1 + t * t))) < 1e-15 and abs(shift[1] - float((1 - t * t) / (1 + t * t))) < 1e-15
    assert not _failed(copy.deepcopy(data))
    bad = copy.deepcopy(data)
    bad["proof"]["equilibrium"]["eta"] = [f"2*atan({t + Fraction(1, 10**12)})"]
    assert _failed(bad)


def test_an_irrational_equilibrium_mu_cannot_move_gets_a_proved_box():
    data = _certificate("sqrt2-fixed", '"a", "b"', '"-a + x1", "2 - b**2"', '["0"], ["0"]',
                        "a = [-1, 1], b = [0.5, 3]", "0.1, 1.5")
    assert data["verdict"] == "certified", data["reason"]
    record = data["proof"]["equilibrium"]
    assert record["kind"] == "enclosure"
    box = record["enclosure"]
    b_mid, radius = Fraction(box["midpoint"][1]), Fraction(box["radius"])
    assert abs(b_mid - Fraction(14142135623730950488, 10**19)) <= radius + Fraction(1, 10**19)  # sqrt(2)
    assert radius <= Fraction(1, 10**14)
    assert not _failed(copy.deepcopy(data))
    flow = next(n for n, _, _ in check_certificate(copy.deepcopy(data)).checks if n.startswith("proof.flow is"))
    assert "(exact)" in flow and "Krawczyk box" in flow and "sampled" not in flow  # rebuilt at the rational shift
    bad = copy.deepcopy(data)
    bad["proof"]["equilibrium"]["enclosure"]["midpoint"][1] = str(b_mid + Fraction(1, 10**12))  # misses sqrt(2)
    assert any("Krawczyk" in name for name in _failed(bad))
