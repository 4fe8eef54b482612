"""``certify check`` re-proves the polynomial (S-procedure) entry of input_bounds.zero_dynamics.

Truth by hand (problems/polynomial-bounded.toml): on the boundary mu = mu_e needs u = mu_e + z^2, so the
upper slack is u_max - mu_e - z^2 and no sublevel set beyond z^2 = u_max - mu_e has a proof; the lower
slack u_max + mu_e + z^2 holds on the whole region. Each tampered file gets its claims derived again,
so the proof check, not the claim comparison, must catch it.
"""

from __future__ import annotations

import copy
from fractions import Fraction

import pytest
import sympy

from certify.certificate.check import check_certificate
from certify.model.claims import derive_claims
from certify.model.problem import load_problem
from certify.pipeline.run import run_problem
from helpers import PROBLEMS


@pytest.fixture(scope="module")
def certificate() -> dict:
    return run_problem(load_problem(PROBLEMS / "polynomial-bounded.toml"), validation=False).certificate.to_json()


def _tampered(data: dict, change) -> dict:
    out = copy.deepcopy(data)
    change(out["input_bounds"]["zero_dynamics"], out)
    out["claims"] = derive_claims(out)
    return out


def _failed(data: dict) -> list[str]:
    return [name for name, ok, _ in check_certificate(data).checks if not ok]


def test_the_file_passes_and_claims_the_smaller_set(certificate):
    entry = certificate["input_bounds"]["zero_dynamics"]
    assert entry["method"] == "sos-s-procedure" and Fraction(entry["rho"]) < Fraction(entry["rho_region"])
    assert "bounded-zero-dynamics" in [c["kind"] for c in certificate["claims"]]
    assert _failed(certificate) == []


def _claim_the_region(entry, data):  # the set without the bound: false beyond z^2 = u_max - mu_e
    entry["rho"] = entry["rho_region"]


def _claim_the_region_with_its_proof(entry, data):  # the upper slack's proof moved to the larger rho too
    entry["rho"] = entry["slacks"][0]["rho"] = entry["rho_region"]


def _looser_slack(entry, data):  # a slack that would allow the whole region
    entry["slacks"][0]["polynomial"]["coefficients"][0] += 1.0


def _drop_upper(entry, data):
    entry["slacks"] = entry["slacks"][1:]
    entry["rho"] = entry["rho_region"]


def _swap_sides(entry, data):
    entry["slacks"][0]["side"], entry["slacks"][1]["side"] = "lower", "upper"


def _gram(entry, data):
    block = entry["slacks"][0]["sos"]["exact"]["grams"][0]
    block["gram"][0][0] = str(Fraction(block["gram"][0][0]) + 5)


@pytest.mark.parametrize("change", [_claim_the_region, _claim_the_region_with_its_proof, _looser_slack, _drop_upper,
                                    _swap_sides, _gram])
def test_every_tampering_fails(certificate, change):
    assert any(name.startswith("input bounds, zero dynamics") for name in _failed(_tampered(certificate, change)))


def test_the_false_larger_set_has_no_exact_proof(certificate):
    failed = _failed(_tampered(certificate, _claim_the_region_with_its_proof))
    assert "input bounds, zero dynamics: upper slack >= 0 on {V <= %s} (S-procedure, exact rational arithmetic)" % (
        certificate["input_bounds"]["zero_dynamics"]["rho_region"]) in failed


def test_the_claim_carries_the_method(certificate):
    claim = next(c for c in certificate["claims"] if c["kind"] == "bounded-zero-dynamics")
    assert claim["check"] == ["sos-s-procedure"]
    assert sympy.Rational(certificate["input_bounds"]["zero_dynamics"]["rho"]) > 0
