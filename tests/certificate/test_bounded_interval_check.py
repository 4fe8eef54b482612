"""``certify check`` re-proves input_bounds.full_state.continuum (admissible at every gamma of an interval).

Truth by hand (tests/gamma/test_bounded_interval.py): on linear-siso-bounded at u_max = 1.5 no gamma above
0.2936 is admissible (x0 needs |u| = 0.375 g^2 + 5 g > u_max), so a piece that reaches 3/10 has no proof.
Each tampered file gets its claims derived again, so the piece check, not the claim comparison, must catch it.
"""

from __future__ import annotations

import copy

import pytest

from certify.certificate.check import check_certificate
from certify.model.claims import derive_claims
from certify.model.problem import load_problem
from certify.pipeline.run import run_problem
from helpers import PROBLEMS

NAME = ("input bounds, full state: admissible at every gamma of the continuum (one W per piece: decrease and x0 in "
        "{W <= rho_u} for all gamma of the piece, exact Sturm root counts)")


@pytest.fixture(scope="module")
def certificate() -> dict:
    return run_problem(load_problem(PROBLEMS / "linear-siso-bounded.toml"), validation=False).certificate.to_json()


def _tampered(data: dict, change) -> dict:
    out = copy.deepcopy(data)
    change(out["input_bounds"]["full_state"]["continuum"])
    out["claims"] = derive_claims(out)
    return out


def _failed(data: dict) -> list[str]:
    return [name for name, ok, _ in check_certificate(data).checks if not ok]


def test_the_file_passes_with_a_continuum(certificate):
    assert certificate["input_bounds"]["full_state"]["continuum"]["pieces"]
    assert "every gamma in [0.125, " in next(c for c in certificate["claims"] if c["kind"] == "bounded-full-state")[
        "statement"]
    assert _failed(certificate) == []


def _beyond_the_hand_bound(record):
    record["interval"][1] = record["pieces"][-1]["gamma"][1] = "3/10"


def _gap(record):
    record["pieces"] = record["pieces"][:1] + record["pieces"][2:]


def _other_P(record):  # a P that is no Lyapunov matrix of the loop
    n = len(record["pieces"][0]["P_exact"])
    record["pieces"][0]["P_exact"] = [["1" if i == j else "0" for j in range(n)] for i in range(n)]


def _indefinite_P(record):
    record["pieces"][-1]["P_exact"][0][0] = "-1"


def _lower_start(record):
    record["interval"][0] = record["pieces"][0]["gamma"][0] = "1/16"


@pytest.mark.parametrize("change", [_beyond_the_hand_bound, _gap, _other_P, _indefinite_P, _lower_start])
def test_every_tampering_fails(certificate, change):
    assert NAME in _failed(_tampered(certificate, change))
