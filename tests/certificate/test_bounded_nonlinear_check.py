"""``certify check`` re-proves a polynomial system's bounded full state (method composite-input-sprocedure).

Truth by hand (tests/gamma/problems/polynomial-bounded-interior.toml): the law's input is
u = gamma mu_e + (1 - gamma) x1 + z^2, so the upper slack is u_max - u and x0 = (1/2, 1/2) needs
u(x0) = gamma (mu_e - 1/2) + 3/4. Each tampered file gets its claims derived again, so the proof check, not the
claim comparison, must catch it.
"""

from __future__ import annotations

import copy
from fractions import Fraction

import pytest

from certify.certificate.check import check_certificate
from certify.model.claims import derive_claims
from certify.model.problem import load_problem
from certify.pipeline.run import run_problem
from helpers import TESTS

FILE = TESTS / "gamma" / "problems" / "polynomial-bounded-interior.toml"


@pytest.fixture(scope="module")
def certificate() -> dict:
    return run_problem(load_problem(FILE), validation=False).certificate.to_json()


def _step(data: dict) -> dict:
    return next(s for s in data["input_bounds"]["full_state"]["steps"] if s["outcome"] == "admissible")


def _tampered(data: dict, change) -> dict:
    out = copy.deepcopy(data)
    change(_step(out), out)
    out["claims"] = derive_claims(out)
    return out


def _failed(data: dict) -> list[str]:
    return [name for name, ok, _ in check_certificate(data).checks if not ok]


def test_the_file_passes_and_claims_the_grid_gammas(certificate):
    entry = certificate["input_bounds"]["full_state"]
    assert entry["method"] == "composite-input-sprocedure" and entry["gamma_interval"] == [1.0, 2.0]
    claim = next(c for c in certificate["claims"] if c["kind"] == "bounded-full-state")
    assert "S-procedure" in claim["statement"] and claim["gamma_interval"] == [1.0, 2.0]
    assert _failed(certificate) == []


def _larger_rho(step, data):  # a larger set than the one proved
    step["rho_u"] = str(Fraction(step["rho_u"]) * 2)


def _smaller_rho(step, data):  # x0 outside the set
    step["rho_u"] = str(Fraction(step["W_x0"]) / 2)


def _W_x0(step, data):
    step["W_x0"] = str(Fraction(step["W_x0"]) / 2)


def _looser_slack(step, data):  # u_max - u with a larger u_max
    step["input_proof"]["slacks"][0]["polynomial"]["coefficients"][0] += 1.0


def _drop_box_slack(step, data):  # the set no longer proved inside the domain box
    step["input_proof"]["slacks"] = step["input_proof"]["slacks"][:-1]


def _gram(step, data):
    block = next(g for g in step["input_proof"]["sos"]["exact"]["grams"] if g["name"] == "slack0_t")
    block["gram"][0][0] = str(Fraction(block["gram"][0][0]) + 5)


def _P_exact(step, data):
    P = step["composite"]["P_exact"]
    P[0][0] = str(Fraction(P[0][0]) * 2)


@pytest.mark.parametrize("change", [_larger_rho, _smaller_rho, _W_x0, _looser_slack, _drop_box_slack, _gram,
                                    _P_exact])
def test_every_tampering_fails(certificate, change):
    assert any(name.startswith("input bounds, full state") for name in _failed(_tampered(certificate, change)))


def test_a_larger_u_max_in_the_problem_text_fails(certificate):
    """The slacks are rebuilt from the problem text: the file's proof does not carry over to another bound."""
    data = copy.deepcopy(certificate)
    data["meta"]["problem_text"] = data["meta"]["problem_text"].replace("u_max = 4.0", "u_max = 3.5")
    assert any("slack upper is the rebuilt one" in name for name in _failed(data))
