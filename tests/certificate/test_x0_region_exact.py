"""x0_in_region is decided exactly (certify/certificate/x0_region.py), not at float tolerance.

problems/linear-complex-pair.toml: a saturated linear kappa, whose composite region {W <= 1} holds x0 with W(z0)
just below 1. The old float test accepted W(z0) <= rho (1 + 1e-9); here a rho between W(z0) (1 - 1e-10) and W(z0)
must put x0 outside, and a stored True is then refused. Claims are derived again after each edit, so the x0 line,
not the claim comparison, must catch it.
"""

from __future__ import annotations

import copy

import pytest

from certify.certificate.check import check_certificate
from certify.model.claims import derive_claims
from certify.model.problem import load_problem
from certify.pipeline.run import run_problem
from helpers import PROBLEMS

LINE = "gamma: x0_in_region decided exactly"


@pytest.fixture(scope="module")
def certificate() -> dict:
    return run_problem(load_problem(PROBLEMS / "linear-complex-pair.toml"), validation=False).certificate.to_json()


def _x0_line(data: dict) -> tuple[bool, str]:
    return next((ok, detail) for name, ok, detail in check_certificate(data).checks if name.startswith(LINE))


def test_x0_is_inside_by_the_exact_decision(certificate):
    assert certificate["kappa"]["kind"] == "saturated-linear" and certificate["gamma"]["x0_in_region"] is True
    ok, detail = _x0_line(certificate)
    assert ok and "(exact)" in detail


def test_a_rho_just_below_W_of_x0_puts_x0_outside(certificate):
    _, detail = _x0_line(certificate)
    value = float(detail.split("W(z0) = ")[1].split(" ")[0])
    out = copy.deepcopy(certificate)
    rho = value * (1 - 1e-10)  # within the old float tolerance rho (1 + 1e-9), outside exactly
    out["gamma"]["composite"]["rho"] = rho
    out["gamma"]["region"]["rho"] = rho
    out["claims"] = derive_claims(out)
    ok, detail = _x0_line(out)
    assert not ok and "recomputed False, stored True" in detail
