"""kappa >= 0 on a region: the proof's kappa(w) is rebuilt exactly from the problem (issue 14).

c3-user-kappa-positive (adversarial suite) certifies the user kappa = eta1^2 - eta1 + 1 >= 0 on {V <= rho}
with a stored kappa(w) in the proof's coordinates. ``certify check`` rebuilds kappa(w) from the kappa
expression (exact rationals) at the exact rest point eta_e and proves the S-procedure identity for it; an
edit of one stored coefficient by 1e-12 relative (far inside the old 64-point comparison's 1e-6) fails.
"""

from __future__ import annotations

import contextlib
import copy
import io
import json
from pathlib import Path

import pytest

from certify.certificate.check import check_certificate
from certify.cli import main

from helpers import scratch_dir

PROBLEM = Path(__file__).resolve().parents[1] / "system" / "adversarial" / "c3-user-kappa-positive.toml"
EXACT_LINE = "kappa >= 0: the proof's kappa(w) is the float rounding of the certificate's kappa"


@pytest.fixture(scope="module")
def certificate() -> dict:
    out = scratch_dir("certify-kappa-region-")
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        assert main(["run", str(PROBLEM), "--out", str(out), "--no-validation", "--quiet"]) == 0
    return json.loads((out / PROBLEM.stem / "certificate.json").read_text())


def test_kappa_w_is_rebuilt_exactly(certificate):
    checks = check_certificate(copy.deepcopy(certificate)).checks
    assert all(ok for _, ok, _ in checks), [c for c in checks if not c[1]]
    line = next(c for c in checks if c[0].startswith(EXACT_LINE))
    assert line[0].endswith("(exact)") and line[1]
    assert not any("kappa(w)" in name and "sampled" in name for name, _, _ in checks)


def test_a_kappa_w_edit_below_the_sampling_tolerance_fails(certificate):
    bad = copy.deepcopy(certificate)
    coefficients = bad["proof"]["kappa_nonnegative"]["polynomial"]["coefficients"]
    i = max(range(len(coefficients)), key=lambda j: abs(coefficients[j]))
    coefficients[i] *= 1 + 1e-12
    failed = [name for name, ok, _ in check_certificate(bad).checks if not ok]
    assert any(name.startswith(EXACT_LINE) for name in failed), failed
