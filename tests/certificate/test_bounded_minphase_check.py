"""``certify check`` re-proves input_bounds.zero_dynamics (kappa achievable with u in U on {V <= rho}).

Truth by hand (tests/synthesis/test_bounded_minphase.py, HAND at u_max = 2): on the boundary u = -eta,
so the set is |eta - eta_e| <= u_max - |eta_e| = 1, rho = P exactly, and the upper slack
mu_max - kappa = u_max + eta allows (u_max + eta_e)^2 P = 9 P. Every tampered file gets its claims
derived again, so the proof check, not the claim comparison, must catch it.
"""

from __future__ import annotations

import copy

import pytest
import sympy

from certify.certificate.check import check_certificate
from certify.model.claims import derive_claims
from certify.model.problem import problem_from_text
from certify.pipeline.run import run_problem
from synthesis.test_bounded_minphase import HAND


@pytest.fixture(scope="module")
def certificate() -> dict:
    problem = problem_from_text(HAND.format(), source="hand.toml")
    return run_problem(problem, validation=False).certificate.to_json()


def _tampered(data: dict, change) -> dict:
    out = copy.deepcopy(data)
    change(out["input_bounds"]["zero_dynamics"], out)
    out["claims"] = derive_claims(out)
    return out


def test_the_file_passes_and_claims_the_hand_set(certificate):
    entry = certificate["input_bounds"]["zero_dynamics"]
    P = sympy.Rational(certificate["V"]["P_exact"][0][0])
    assert sympy.Rational(entry["rho"]) == P and sympy.Rational(entry["pieces"][0]["rho_upper"]) == 9 * P
    assert "bounded-zero-dynamics" in [c["kind"] for c in certificate["claims"]]
    report = check_certificate(certificate)
    assert report.passed, [c for c in report.checks if not c[1]]


def _double_rho(entry, data):
    entry["rho"] = sympy.sstr(2 * sympy.Rational(entry["rho"]))


def _piece_rho(entry, data):
    entry["pieces"][0]["rho_upper"] = "oo"


def _region(entry, data):
    entry["rho_region"] = "1"


def _method(entry, data):
    entry["method"] = "sos"


def _drop_piece(entry, data):
    entry["pieces"] = []


def _other_mu_e(entry, data):  # a kappa the set was not computed for (the zero-dynamics checks catch it too)
    data["kappa"]["mu_e"] = 3.0
    data["mu_e"] = 3.0


@pytest.mark.parametrize("change", [_double_rho, _piece_rho, _region, _method, _drop_piece, _other_mu_e])
def test_every_tampering_fails(certificate, change):
    assert not check_certificate(_tampered(certificate, change)).passed


def test_the_bounded_check_itself_catches_a_larger_rho(certificate):
    report = check_certificate(_tampered(certificate, _double_rho))
    failed = [name for name, ok, _ in report.checks if not ok]
    assert failed == ["input bounds, zero dynamics: kappa(eta) achievable with u in U on {V <= rho} (exact)"]
