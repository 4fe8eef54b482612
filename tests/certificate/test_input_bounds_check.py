"""``certify check`` re-proves the filter-feasibility claim, and fails on every tampering of it.

Truth by hand (problems/linear-siso-bounded.toml): mu_max = u_max + 6 x1 + 5 x2 on the cascade's safe set
S_phi = {phi_1 = x1 >= 0, phi_2 = 2 x1 + x2 >= 0} with x1 in [0, 2], x2 in [-2, 2]. There
mu_max - 3 phi_2 = u_max + 2 x2 >= u_max - 4 (multipliers y = (0, 3)), and (1, -2) is in S_phi (phi_2 = 0)
with mu_max = u_max - 4: u_max = 12 is feasible with bound 8, u_max = 3 is refuted at (1, -2, *) with
mu_max = -1. (0, -2) has mu_max = u_max - 10 but phi_2 = -2: a state of S the filter never visits.
Each tampered file gets its claims derived again from the
tampered data, so it is the proof check, not the claim comparison, that must catch it.
"""

from __future__ import annotations

import copy

import pytest

from certify.certificate.check import check_certificate
from certify.model.claims import derive_claims
from certify.model.problem import load_problem
from certify.pipeline.run import run_problem
from helpers import PROBLEMS

FILE = PROBLEMS / "linear-siso-bounded.toml"


@pytest.fixture(scope="module")
def certificates() -> dict[float, dict]:
    return {u_max: run_problem(load_problem(FILE, {"u_max": u_max}), validation=False).certificate.to_json()
            for u_max in (3.0, 12.0)}


def _tampered(data: dict, **changes) -> dict:
    out = copy.deepcopy(data)
    for key, value in changes.items():
        if value is None:
            out["input_bounds"].pop(key, None)
        else:
            out["input_bounds"][key] = value
    out["claims"] = derive_claims(out)
    return out


def test_sections_are_what_the_hand_analysis_says(certificates):
    refuted, certified = certificates[3.0]["input_bounds"], certificates[12.0]["input_bounds"]
    assert refuted["verdict"] == "refuted" and refuted["witness"][:2] == ["1", "-2"] and refuted["set"] == "cascade"
    assert refuted["mu_max_at_witness"] == "-1"
    assert certified["verdict"] == "certified" and certified["lower_bound"] == "8"
    assert certified["multipliers"] == ["0", "3"] and certified["set"] == "cascade"
    kinds = [c["kind"] for c in certificates[3.0]["claims"]]
    assert kinds[-1] == "filter-feasibility"


@pytest.mark.parametrize("u_max", [3.0, 12.0])
def test_untampered_files_pass(certificates, u_max):
    assert check_certificate(certificates[u_max]).passed


@pytest.mark.parametrize("changes", [
    {"lower_bound": "9"},                       # a larger bound than the LP allows
    {"multipliers": ["-1", "3"]},               # a negative multiplier of phi_1
    {"multipliers": ["0", "100"]},              # L(0, 100) != 8
    {"multipliers": ["0", "2"]},                # L(0, 2) = 6 != 8
    {"multipliers": ["3"]},                     # one multiplier for two phi_i
    {"multipliers": None},                      # no multipliers at all
    {"set": None},                              # the claim moved to S = {h >= 0}
    {"box": {"u": ["-20", "20"]}},              # the box of another problem
    {"gamma": ["4", "6"]},                      # another gamma
    {"domain": {"x1": ["0", "2"], "x2": ["-1", "1"], "x3": ["-10", "30"]}},  # a smaller domain
    {"method": "witness-state"},
    {"verdict": "refuted"},                     # a certified file relabelled refuted (no witness)
])
def test_tampered_certified_section_fails(certificates, changes):
    assert not check_certificate(_tampered(certificates[12.0], **changes)).passed


@pytest.mark.parametrize("changes", [
    {"mu_max_at_witness": "-2"},                # more negative than mu_max at the witness
    {"mu_max_at_witness": "1"},                 # not negative
    {"witness": ["1", "-3", "0"]},              # outside the domain box
    {"witness": ["-1/10", "-2", "0"]},          # outside the safe set (h = x1 < 0)
    {"witness": ["0", "-2", "0"]},              # in S, mu_max = -7, but outside S_phi (phi_2 = -2)
    {"witness": ["2", "-2", "0"]},              # mu_max = 3 + 12 - 10 = 5 > -1
    {"witness": ["1", "-2"]},                   # wrong length
    {"verdict": "certified"},                   # relabelled certified (no multiplier)
    {"set": None},                              # the claim moved to S = {h >= 0}
])
def test_tampered_refuted_section_fails(certificates, changes):
    assert not check_certificate(_tampered(certificates[3.0], **changes)).passed


def test_section_cannot_be_dropped_or_added(certificates):
    dropped = copy.deepcopy(certificates[3.0])
    dropped.pop("input_bounds")
    dropped["claims"] = derive_claims(dropped)
    assert not check_certificate(dropped).passed
    unbounded = run_problem(load_problem(PROBLEMS / "linear-siso-minphase.toml"), validation=False).certificate.to_json()
    assert check_certificate(unbounded).passed
    added = copy.deepcopy(unbounded)
    added["input_bounds"] = copy.deepcopy(certificates[12.0]["input_bounds"])
    added["claims"] = derive_claims(added)
    assert not check_certificate(added).passed


@pytest.fixture(scope="module")
def cartpole() -> dict[float, dict]:
    """cartpole-drag-bounded: certified on S_phi by the interval subdivision at F = 150, refuted at F = 100
    (hand threshold F* = 769/6 = 128.17, problems/cartpole-drag-bounded.toml)."""
    file = PROBLEMS / "cartpole-drag-bounded.toml"
    return {F: run_problem(load_problem(file, {"F": F}), validation=False).certificate.to_json() for F in (100.0, 150.0)}


def test_the_interval_cover_passes(cartpole):
    assert cartpole[150.0]["input_bounds"]["method"] == "interval-cover"
    assert cartpole[100.0]["input_bounds"]["verdict"] == "refuted"
    for data in cartpole.values():
        assert check_certificate(data).passed


def _flip_first(proof: str, letter: str) -> str:
    other = "O" if letter == "F" else "F"
    i = proof.index(letter)
    return proof[:i] + other + proof[i + 1:]


@pytest.mark.parametrize("change", [
    lambda s: {"proof": _flip_first(s["proof"], "F")},     # a feasible cell claimed outside S_phi
    lambda s: {"proof": _flip_first(s["proof"], "O")},     # an outside cell claimed feasible
    lambda s: {"proof": s["proof"][:-1]},                  # a cell left uncovered
    lambda s: {"proof": "F"},                              # the whole box at once
    lambda s: {"leaves": s["leaves"] + 1},
    lambda s: {"variables": ["theta"]},
    lambda s: {"set": None},                               # the claim about S, which this proof does not cover
])
def test_tampered_interval_cover_fails(cartpole, change):
    data = cartpole[150.0]
    assert not check_certificate(_tampered(data, **change(data["input_bounds"]))).passed


def test_a_cover_moved_to_a_smaller_force_fails(cartpole):
    moved = copy.deepcopy(cartpole[100.0])
    for key in ("verdict", "method", "variables", "proof", "leaves", "reason"):
        moved["input_bounds"][key] = cartpole[150.0]["input_bounds"][key]
    for key in ("witness", "mu_max_at_witness"):
        moved["input_bounds"].pop(key)
    moved["claims"] = derive_claims(moved)
    assert not check_certificate(moved).passed
