"""``certify check`` re-proves input_bounds.full_state (the admissible gammas), and fails on tampering.

Truth (tests/gamma/test_bounded_full_state.py): linear-siso-bounded at u_max = 1.5 is admissible at the grid
gammas 0.125 and 0.25 and cannot be at 0.5 (the law needs u(x0) = 2.59 > 1.5 there). Each tampered
file gets its claims derived again, so the proof check must catch it.
"""

from __future__ import annotations

import copy

import pytest

from certify.certificate.check import check_certificate
from certify.model.claims import derive_claims
from certify.model.problem import load_problem
from certify.pipeline.run import run_problem
from helpers import PROBLEMS


@pytest.fixture(scope="module")
def certificate() -> dict:
    problem = load_problem(PROBLEMS / "linear-siso-bounded.toml")
    return run_problem(problem, validation=False).certificate.to_json()


def _tampered(data: dict, change) -> dict:
    out = copy.deepcopy(data)
    change(out["input_bounds"]["full_state"])
    out["claims"] = derive_claims(out)
    return out


def test_the_file_passes_and_claims_the_interval(certificate):
    claim = next(c for c in certificate["claims"] if c["kind"] == "bounded-full-state")
    assert claim["gamma_interval"] == [0.125, 0.25]
    report = check_certificate(certificate)
    assert report.passed, [c for c in report.checks if not c[1]]


def _widen(entry):  # claim 0.5 too, with the proof of 0.25 copied over
    entry["gamma_interval"] = [0.125, 0.5]
    entry["steps"][2] = copy.deepcopy(entry["steps"][1]) | {"gamma": 0.5}


def _rho(entry):
    entry["steps"][1]["rho_u"] = "100"


def _W_x0(entry):
    entry["steps"][0]["W_x0"] = "1/2"


def _P(entry):
    P = entry["steps"][1]["composite"]["P_exact"]
    P[0][0] = "1/1000000"


def _grid(entry):
    entry["grid"] = [g * 2 for g in entry["grid"]]


def _interval_end(entry):
    entry["gamma_interval"] = [0.125, 0.3]


@pytest.mark.parametrize("change", [_widen, _rho, _W_x0, _P, _grid, _interval_end])
def test_every_tampering_fails(certificate, change):
    assert not check_certificate(_tampered(certificate, change)).passed
