"""The SOS proof's flow is rebuilt exactly from the problem, and the claim is proved for it (issue 14).

For every zero-dynamics SOS kind with ``proof.flow`` (fixed input: polynomial-duffing; positive
feedback: nonlinear-spiral; recast with a denominator: pendulum-internal) ``certify check`` rebuilds
F_exact = D dz/deta q(eta, mu) in rational arithmetic and proves the SOS identities for it. The
expected F_exact is derived here by hand from the problem's equations, in Fractions; an edit of one
stored flow coefficient by 1e-12 relative (which the old 64-point sampled comparison at 1e-6 could
not see) fails, and so does an edit of kappa's or mu_e's stored rational.
"""

from __future__ import annotations

import copy
import json
from fractions import Fraction

import pytest

from certify.certificate import provenance
from certify.certificate.check import check_certificate
from certify.certificate.check_report import CheckReport
from certify.certificate.exact_flow import rebuild_flow
from certify.certificate.numbers import check_flow
from certify.sos import RationalPolynomial

from helpers import bundled_run

KINDS = {"sos-fixed-input": "polynomial-duffing", "sos-positive-feedback": "nonlinear-spiral",
         "recast": "pendulum-internal"}


@pytest.fixture(scope="module")
def certificates() -> dict[str, dict]:
    out, _, failures = bundled_run()
    assert not [f for f in failures if any(p in f for p in KINDS.values())]
    return {kind: json.loads((out / problem / "certificate.json").read_text()) for kind, problem in KINDS.items()}


def _checks(data: dict) -> list[tuple[str, bool, str]]:
    return check_certificate(copy.deepcopy(data)).checks


def _flow_line(data: dict) -> tuple[str, bool, str]:
    return next(c for c in _checks(data) if c[0].startswith("proof.flow is"))


def _poly(n: int, terms: dict) -> RationalPolynomial:
    return RationalPolynomial(n, {k: Fraction(v) for k, v in terms.items()})


def _rebuilt(data: dict):
    derived = provenance.derive(copy.deepcopy(data), CheckReport())
    return rebuild_flow(data, derived)


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_the_flow_is_rebuilt_exactly_and_the_identities_proved_for_it(certificates, kind):
    checks = _checks(certificates[kind])
    assert all(ok for _, ok, _ in checks), [c for c in checks if not c[1]]
    flow = next(c for c in checks if c[0].startswith("proof.flow is"))
    assert flow[0].endswith("(exact)") and "sampled" not in flow[0]
    sos = next(c for c in checks if c[0].startswith("SOS identities rebuilt from V"))
    assert "the flow rebuilt exactly from the problem" in sos[0] and "exact rational arithmetic" in sos[0]


def test_duffing_flow_is_the_hand_derived_one(certificates):
    """eta1' = eta2, eta2' = -eta1^3 - eta1 + eta2 (1/2 - mu/2) at eta_e = 0 (w = eta), mu = the exact mu_e."""
    data = certificates["sos-fixed-input"]
    mu = Fraction(data["proof"]["equilibrium"]["mu"])
    assert float(mu) == data["mu_e"]
    link = _rebuilt(data)
    assert [f.terms for f in link.flow] == [_poly(2, {(0, 1): 1}).terms,
                                            _poly(2, {(1, 0): -1, (3, 0): -1, (0, 1): Fraction(1, 2) - mu / 2}).terms]


def test_pendulum_recast_flow_is_the_hand_derived_one(certificates):
    """z = (sin e1, cos e1, e2) at e1 = 2 atan(t): s_e = 2t/(1+t^2), c_e = (1-t^2)/(1+t^2). With
    D = d0 + d1 w2 = k (2 - c_e - w2) (the stored denominator), F = D (c e2, -s e2, (-4 e2/5 + mu/8 - s)/(2 - c))."""
    data = certificates["recast"]
    record = data["proof"]["equilibrium"]
    t = Fraction(record["eta"][0].removeprefix("2*atan(").removesuffix(")"))
    mu = Fraction(record["mu"])
    s_e, c_e = 2 * t / (1 + t * t), (1 - t * t) / (1 + t * t)
    stored = data["proof"]["denominator"]
    D = dict(zip(map(tuple, stored["exponents"]), map(Fraction, stored["coefficients"])))
    d0, d1 = D[(0, 0, 0)], D[(0, 1, 0)]
    k = -d1
    assert d0 == k * (2 - c_e)  # D is exactly k (2 - cos e1): the flow is polynomial
    D_w = _poly(3, {(0, 0, 0): d0, (0, 1, 0): d1})
    s, c = _poly(3, {(1, 0, 0): 1, (0, 0, 0): s_e}), _poly(3, {(0, 1, 0): 1, (0, 0, 0): c_e})
    e2 = _poly(3, {(0, 0, 1): 1})
    expected = [D_w * c * e2, D_w * s * e2 * -1,
                (e2 * Fraction(-4, 5) + _poly(3, {(0, 0, 0): mu / 8}) - s) * k]
    link = _rebuilt(data)
    assert [f.terms for f in link.flow] == [g.terms for g in expected]


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_a_flow_edit_below_the_old_sampling_tolerance_fails(certificates, kind):
    bad = copy.deepcopy(certificates[kind])
    component = max(bad["proof"]["flow"], key=lambda f: len(f["coefficients"]))
    component["coefficients"][0] *= 1 + 1e-12
    name, ok, detail = _flow_line(bad)
    assert not ok and "(exact)" in name, detail
    derived = provenance.derive(copy.deepcopy(bad), CheckReport())
    sampled = CheckReport()  # the old sampled comparison cannot see the edit: the exact link is what fails it
    check_flow(copy.deepcopy(bad), derived, sampled)
    assert sampled.passed and "sampled" in sampled.checks[0][0]


def test_an_edit_of_kappas_stored_rational_fails(certificates):
    bad = copy.deepcopy(certificates["sos-positive-feedback"])
    kappa = bad["kappa"]
    constant = kappa["expression"].rsplit(" + ", 1)[1]
    assert "eta" not in constant
    kappa["expression"] = kappa["expression"].replace(constant, str(Fraction(constant) * (1 + Fraction(1, 10**12))))
    failed = [name for name, ok, _ in _checks(bad) if not ok]
    assert any(name.startswith("proof.flow is") for name in failed), failed


def test_an_edit_of_mu_es_stored_rational_fails(certificates):
    bad = copy.deepcopy(certificates["sos-fixed-input"])
    record = bad["proof"]["equilibrium"]
    record["mu"] = str(Fraction(record["mu"]) * (1 + Fraction(1, 10**12)))
    failed = [name for name, ok, _ in _checks(bad) if not ok]
    assert any(name.startswith("proof.flow is") for name in failed), failed


def test_without_an_exact_equilibrium_the_link_is_sampled_and_says_so(certificates):
    """pendulum-internal without proof.equilibrium: sin of the float eta_e is irrational, no exact shift exists."""
    data = copy.deepcopy(certificates["recast"])
    del data["proof"]["equilibrium"]
    name, ok, _ = _flow_line(data)
    assert ok and "sampled" in name and "not exact: " in name and "(exact)" not in name
    sos = next(c for c in _checks(data) if c[0].startswith("SOS identities rebuilt from V"))
    assert "the stored flow" in sos[0]


def test_a_float_equilibrium_that_is_an_exact_zero_of_q_gives_the_exact_link(certificates):
    """duffing's eta_e = 0 and its dyadic mu_e are exact as stored: without proof.equilibrium the link stays exact."""
    data = copy.deepcopy(certificates["sos-fixed-input"])
    del data["proof"]["equilibrium"]
    name, ok, _ = _flow_line(data)
    assert ok and name.endswith("(exact)") and "an exact zero of q" in name
