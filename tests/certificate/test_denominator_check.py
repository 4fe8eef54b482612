"""The denominator D of a rational (recast) zero dynamics is proved > 0 and re-proved by ``certify check``.

Truths by hand:
- rational-internal: eta' = (-eta + mu)/(1 + eta^2), so D = 1 + eta^2 = 1 + (w + eta_e)^2 in w = eta - eta_e,
  whose minimum on -2 <= eta <= 2 is 1 (at eta = 0) > 0;
- pendulum-internal: omega' = (...)/(2 - cos theta), so D is a positive multiple of 2 - cos theta, whose
  minimum on -1.5 <= theta <= 1.5 is 1 (at theta = 0), its maximum 2 - cos 1.5.
Tampering: one exact rational of the positivity proof moved by 1e-12, a multiplier made non-PSD, the
proof deleted; each must fail the check.
"""

from __future__ import annotations

import copy
import json
import math
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from certify.certificate.check import check_certificate
from certify.model.problem import load_problem
from certify.sos import Polynomial
from certify.synthesis.verdict import certify_problem

ROOT = Path(__file__).resolve().parents[2]
PROBLEMS = {"rational-internal": Path(__file__).parent / "problems" / "rational-internal.toml",
            "pendulum-internal": ROOT / "problems" / "pendulum-internal.toml"}


@pytest.fixture(scope="module")
def certificates() -> dict[str, dict]:
    return {name: json.loads(certify_problem(load_problem(path)).dumps()) for name, path in PROBLEMS.items()}


def _failures(data: dict) -> list[str]:
    return [name for name, ok, _ in check_certificate(data).checks if not ok]


def _proof(data: dict) -> dict:
    return data["proof"]["denominator_positive"]


@pytest.mark.parametrize("name", sorted(PROBLEMS))
def test_the_certificate_carries_the_positivity_proof_and_passes_check(certificates, name):
    data = certificates[name]
    assert data["verdict"] == "certified"
    assert _proof(data)["sos"]["exact"]["format"] == "certify.sos.exact/1"
    report = check_certificate(copy.deepcopy(data))
    assert report.passed, report.failures()
    lines = {n: ok for n, ok, _ in report.checks if n.startswith("denominator:")}
    assert len(lines) == 4 and all(lines.values())
    assert any("exact rational arithmetic" in n for n in lines)


def test_the_rational_denominator_is_one_plus_eta_squared_with_minimum_one(certificates):
    data = certificates["rational-internal"]
    D = Polynomial.from_dict(data["proof"]["denominator"])
    eta_e = float(data["eta_e"][0])
    eta = np.linspace(-2.0, 2.0, 401)
    values = D.evaluate((eta - eta_e)[:, None])
    # D is 1 + eta^2 up to a positive factor (an exact equilibrium's denominators are cleared into it)
    scale = values[200]  # eta = 0
    assert scale > 0 and np.allclose(values / scale, 1 + eta**2, rtol=1e-9)
    assert (values / scale).min() == pytest.approx(1.0, abs=1e-12)  # at eta = 0, by hand
    assert 0 < _proof(data)["delta"] <= values.min()


def test_the_pendulum_denominator_is_a_positive_multiple_of_two_minus_cos(certificates):
    data = certificates["pendulum-internal"]
    D = Polynomial.from_dict(data["proof"]["denominator"])
    z_e = np.array(data["V"]["z_e"], dtype=float)
    theta = np.linspace(-1.5, 1.5, 301)
    w = np.column_stack([np.sin(theta), np.cos(theta), np.zeros_like(theta)]) - z_e
    ratio = D.evaluate(w) / (2 - np.cos(theta))
    assert np.allclose(ratio, ratio[0], rtol=1e-6) and ratio[0] > 0
    assert (D.evaluate(w) / ratio[0]).min() == pytest.approx(1.0, abs=1e-9)
    assert (D.evaluate(w) / ratio[0]).max() == pytest.approx(2 - math.cos(1.5), abs=1e-9)


@pytest.mark.parametrize("name", sorted(PROBLEMS))
def test_editing_one_rational_of_the_positivity_proof_fails(certificates, name):
    bad = copy.deepcopy(certificates[name])
    gram = next(g for g in _proof(bad)["sos"]["exact"]["grams"] if g["name"].startswith("denominator_positive"))
    q = gram["gram"]
    i, j = (0, 1) if len(q) > 1 else (0, 0)
    q[i][j] = q[j][i] = str(Fraction(q[i][j]) + Fraction(1, 10**12))
    failed = _failures(bad)
    assert failed and any(n.startswith("denominator:") and "exact" in n for n in failed), failed


@pytest.mark.parametrize("name", sorted(PROBLEMS))
def test_a_multiplier_that_is_not_psd_fails(certificates, name):
    bad = copy.deepcopy(certificates[name])
    block = next(g for g in _proof(bad)["sos"]["exact"]["grams"] if g["name"].startswith("s"))
    block["gram"][0][0] = "-1/1000000000000"
    assert any(n.startswith("denominator:") for n in _failures(bad))


@pytest.mark.parametrize("name", sorted(PROBLEMS))
def test_deleting_the_positivity_proof_fails_with_a_clear_line(certificates, name):
    bad = copy.deepcopy(certificates[name])
    del bad["proof"]["denominator_positive"]
    report = check_certificate(bad)
    line = next((n, detail) for n, ok, detail in report.checks if not ok)
    assert line[0] == "denominator: D > 0 on the region" and "stores no proof that D > 0" in line[1]
    assert not report.passed


def test_a_constant_denominator_needs_no_proof_but_must_be_positive(certificates):
    data = copy.deepcopy(certificates["rational-internal"])
    names = data["V"]["polynomial"]["variables"]
    data["proof"]["denominator"] = {"variables": names, "exponents": [[0] * len(names)], "coefficients": [-1.0]}
    del data["proof"]["denominator_positive"]
    assert "denominator: D is a positive constant (no positivity proof needed, none stored)" in _failures(data)


def test_exact_positive_definiteness_by_hand():
    from certify.certificate.denominator import _positive_definite

    assert _positive_definite([["2", "1"], ["1", "2"]])  # eigenvalues 1, 3
    assert not _positive_definite([["1", "0"], ["0", "0"]])  # PSD, singular: D >= 0 only
    assert not _positive_definite([["1", "2"], ["2", "1"]])  # eigenvalues -1, 3


def test_the_recast_composite_denominator_is_proved_strictly_positive():
    data = json.loads((ROOT / "results" / "pendulum-internal" / "certificate.json").read_text())
    report = check_certificate(data)
    assert report.passed, report.failures()
    assert any(ok for n, ok, _ in report.checks if n.startswith("composite (recast): D > 0 strictly"))
