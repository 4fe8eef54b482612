"""The region's inequality polynomials are the problem's domain bounds, rebuilt exactly (issue 14).

c1-vannelli (adversarial suite): eta = (e1, e2) with -1 <= e1 <= 1 and -1 <= e2 <= 1, the proof's coordinates
w = eta - z_e. By hand the region's inequalities are (1 - (w1 + a))(1 + (w1 + a)) and the same in w2 + b, with
(a, b) the stored z_e; certify check must find both among region.constraints as their float form, and an edit of
one coefficient by 1e-11 relative (a region that is no longer the domain) must fail.
"""

from __future__ import annotations

import contextlib
import copy
import io
import json
from fractions import Fraction
from pathlib import Path

import pytest

from certify.certificate.check import check_certificate
from certify.cli import main

from helpers import scratch_dir

PROBLEM = Path(__file__).resolve().parents[1] / "system" / "adversarial" / "c1-vannelli.toml"
LINE = "region: the domain's bounds on the internal states, rebuilt exactly"


@pytest.fixture(scope="module")
def certificate() -> dict:
    out = scratch_dir("certify-region-domain-")
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        assert main(["run", str(PROBLEM), "--out", str(out), "--no-validation", "--quiet"]) == 0
    return json.loads((out / PROBLEM.stem / "certificate.json").read_text())


def _bound(c: Fraction, index: int, n: int = 2) -> dict[tuple[int, ...], Fraction]:
    """1 - (w_index + c)^2 = (1 - c^2) - 2 c w - w^2, the bound -1 <= eta <= 1 in w = eta - c."""
    def unit(k):
        return tuple(k if j == index else 0 for j in range(n))
    out = {unit(0): 1 - c * c, unit(1): -2 * c, unit(2): Fraction(-1)}
    return {m: v for m, v in out.items() if v != 0}


def test_the_region_is_the_domain(certificate):
    checks = check_certificate(copy.deepcopy(certificate)).checks
    assert all(ok for _, ok, _ in checks), [c for c in checks if not c[1]]
    line = next(c for c in checks if c[0].startswith(LINE))
    assert "(exact, 2 of 2)" in line[0]
    a, b = (Fraction(v) for v in certificate["V"]["z_e"])
    stored = [{tuple(e): Fraction(c) for e, c in zip(g["exponents"], g["coefficients"])}
              for g in certificate["region"]["constraints"]]
    for want in (_bound(a, 0), _bound(b, 1)):
        assert any(set(g) == set(want) and all(abs(g[m] - want[m]) <= Fraction(1, 10**15) for m in want)
                   for g in stored)


def test_a_region_constraint_edit_fails(certificate):
    bad = copy.deepcopy(certificate)
    coefficients = bad["region"]["constraints"][1]["coefficients"]
    coefficients[0] *= 1 + 1e-11
    failed = [name for name, ok, _ in check_certificate(bad).checks if not ok]
    assert any(name.startswith(LINE) for name in failed), failed
