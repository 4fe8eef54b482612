"""``certify check`` re-proves filter feasibility under a polytope of inputs, and fails on every tampering.

Truth by hand (tests/synthesis/test_filter_feasibility_polytope.py): with U = {|u1| + |u2| <= c, |u2| <= 1} the
largest input share of mu is sigma_U(-1, -2) = c + 1 for c >= 1 (at u = (-(c - 1), -1)) and 2 c for c <= 1, and the
filter is feasible on S_phi iff sigma_U >= 1, with bound sigma_U - 1: c = 1 is certified with L = 1 reached at
u = (0, -1); c = 0.45 is refuted at (0, 1, 0), where mu_max = -1/10.
"""

from __future__ import annotations

import copy

import pytest

from certify.certificate.check import check_certificate
from certify.model.claims import derive_claims
from certify.model.problem import problem_from_text
from certify.pipeline.run import run_problem
from helpers import TESTS

TWO_INPUTS = (TESTS / "certificate" / "problems" / "two-input-polytope.toml").read_text()


@pytest.fixture(scope="module")
def certificates() -> dict[float, dict]:
    return {c: run_problem(problem_from_text(TWO_INPUTS, source="two.toml", overrides={"c": c}),
                           validation=False).certificate.to_json() for c in (1.0, 0.45)}


def _tampered(data: dict, **changes) -> dict:
    out = copy.deepcopy(data)
    for key, value in changes.items():
        if value is None:
            out["input_bounds"].pop(key, None)
        else:
            out["input_bounds"][key] = value
    out["claims"] = derive_claims(out)
    return out


def test_sections_are_the_hand_values(certificates):
    certified, refuted = certificates[1.0]["input_bounds"], certificates[0.45]["input_bounds"]
    assert certified["verdict"] == "certified" and certified["lower_bound"] == "1"
    assert certified["input_point"] == ["0", "-1"] and certified["multipliers"] == ["0", "2"]
    assert refuted["verdict"] == "refuted" and refuted["witness"] == ["0", "1", "0"]
    assert refuted["mu_max_at_witness"] == "-1/10"


@pytest.mark.parametrize("c", [1.0, 0.45])
def test_untampered_files_pass(certificates, c):
    report = check_certificate(certificates[c])
    assert report.passed, report.failures()


@pytest.mark.parametrize("changes", [
    {"lower_bound": "3/2"},                            # more than sigma_U - 1
    {"input_point": ["1", "-1"]},                      # |u1| + |u2| = 2 > c: not in U
    {"input_point": ["0", "-1/2"]},                    # in U, but reaches 1, not the sigma_U = 2 the bound uses
    {"input_point": None},                             # the bound's beta no longer reached
    {"polytope": {"A": [["1", "1"], ["1", "-1"], ["-1", "1"], ["-1", "-1"]], "b": ["2", "2", "2", "2"]}},
    {"polytope": None},                                # the section forgets the polytope: a box-only claim
])
def test_tampered_certified_section_fails(certificates, changes):
    assert not check_certificate(_tampered(certificates[1.0], **changes)).passed


@pytest.mark.parametrize("changes", [
    {"mu_max_at_witness": "-1/5"},                     # below the true -1/10
    {"witness": ["0", "1/2", "0"]},                    # mu_max = 2 - 3/2 + 9/10 > 0 there
])
def test_tampered_refuted_section_fails(certificates, changes):
    assert not check_certificate(_tampered(certificates[0.45], **changes)).passed



NONLINEAR = (TESTS / "certificate" / "problems" / "two-input-polytope-nonlinear.toml").read_text()


@pytest.fixture(scope="module")
def nonlinear() -> dict[float, dict]:
    """b(x) = -(1, p) under the diamond |u1| + |u2| <= c: feasible on S_phi iff c >= 1 (hand analysis in
    tests/synthesis/test_filter_feasibility_polytope.py); c = 1.5 is proved by an interval cover, 0.9 refuted."""
    return {c: run_problem(problem_from_text(NONLINEAR, source="nl.toml", overrides={"c": c}),
                           validation=False).certificate.to_json() for c in (1.5, 0.9)}


def test_the_cover_under_a_polytope_passes_and_its_tampering_fails(nonlinear):
    assert nonlinear[1.5]["input_bounds"]["method"] == "interval-cover"
    assert check_certificate(nonlinear[1.5]).passed and check_certificate(nonlinear[0.9]).passed
    proof = nonlinear[1.5]["input_bounds"]["proof"]
    assert not check_certificate(_tampered(nonlinear[1.5], proof=proof.replace("O", "F", 1))).passed
    assert not check_certificate(_tampered(nonlinear[1.5], leaves=1)).passed
    # the refuted file with the bound of the truth at c = 0.9 passes; a bound below mu_max at the witness fails
    assert not check_certificate(_tampered(nonlinear[0.9], mu_max_at_witness="-1/5")).passed
