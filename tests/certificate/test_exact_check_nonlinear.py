"""The nonlinear suite's SOS claims are proved in exact rational arithmetic (issue 14 after issue 15).

For each of the three proofs that issue 15 added (kappa >= 0 on the certified region, the saturated
polynomial feedback max(0, p), the comparison refutation), the suite problem's certificate passes
unedited, and editing ONE stored rational of its exact data makes the exact check fail: an absorbing
Gram entry moved by 1e-12 (the identity no longer holds exactly; the float sound test, whose rounding
allowance is far larger, cannot see it) and a Gram multiplier given a diagonal of -1e-12 (not PSD,
exactly; it enters only through the checker's exact rebuild of p).
"""

from __future__ import annotations

import copy
from fractions import Fraction
from pathlib import Path

import pytest

from certify.certificate.check import check_certificate

from helpers import SharedCertificates

SUITE = Path(__file__).resolve().parents[1] / "system" / "nonlinear_suite"

KINDS = {
    # kind: (problem, where the SOS certificate is)
    "kappa-region": ("angle-cbf-trig-kappa", ("proof", "kappa_nonnegative", "sos")),
    "saturated-polynomial": ("spiral-saturated", ("proof", "sos")),
    "saturated-polynomial-1d": ("cubic-user-kappa-regional", ("proof", "sos")),
    "comparison-no-equilibrium": ("no-equilibrium-trig", ("proof", "sos")),
    "comparison-finite-escape": ("finite-escape", ("proof", "sos")),
}


@pytest.fixture(scope="module")
def certificates() -> dict[str, dict]:
    """certify_problem(load_problem(SUITE / "<name>.toml")), shared with tests/system/test_nonlinear_suite.py."""
    return SharedCertificates(SUITE)


def _section(data: dict, path: tuple[str, ...]) -> dict:
    for key in path:
        data = data[key]
    return data


def _failures(data: dict) -> list[str]:
    return [name for name, ok, _ in check_certificate(data).checks if not ok]


def _absorbing(sos: dict) -> set[str]:
    return {b for identity in sos["identities"] if identity["kind"] == "sos" for b in identity["grams"]}


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_the_claim_is_proved_exactly(certificates, kind):
    problem, path = KINDS[kind]
    data = certificates[problem]
    assert _section(data, path)["exact"]["format"] == "certify.sos.exact/1"
    report = check_certificate(copy.deepcopy(data))
    assert report.passed, report.failures()
    exact = [ok for name, ok, _ in report.checks if "exact rational arithmetic" in name]
    assert exact and all(exact)


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_editing_one_absorbing_rational_fails_the_exact_check(certificates, kind):
    problem, path = KINDS[kind]
    bad = copy.deepcopy(certificates[problem])
    sos = _section(bad, path)
    gram = next(g for g in sos["exact"]["grams"] if g["name"] in _absorbing(sos))
    q = gram["gram"]
    i, j = (0, 1) if len(q) > 1 else (0, 0)
    q[i][j] = q[j][i] = str(Fraction(q[i][j]) + Fraction(1, 10**12))
    failed = _failures(bad)
    assert failed and any("exact" in name for name in failed), (kind, gram["name"], failed)


@pytest.mark.parametrize("kind", ["kappa-region", "saturated-polynomial", "saturated-polynomial-1d"])
def test_a_multiplier_that_is_not_psd_fails_the_exact_check(certificates, kind):
    problem, path = KINDS[kind]
    bad = copy.deepcopy(certificates[problem])
    sos = _section(bad, path)
    block = next(g for g in sos["exact"]["grams"] if g["name"] not in _absorbing(sos))
    block["gram"][0][0] = "-1/1000000000000"
    failed = _failures(bad)
    assert failed and any("exact" in name for name in failed), (kind, block["name"], failed)


@pytest.mark.parametrize("problem", ["no-equilibrium-trig", "finite-escape"])
def test_comparison_polynomials_are_rebuilt_exactly_from_the_text(certificates, problem):
    """2 + sin z and z^2 have rational coefficients: a, b and the circles are exact, not float copies."""
    report = check_certificate(copy.deepcopy(certificates[problem]))
    detail = next(detail for name, _, detail in report.checks if name.startswith("comparison: a - c0"))
    assert "rebuilt exactly from q's text" in detail
