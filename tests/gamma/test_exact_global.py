"""Issue 14's system: certified at mu_e = 0, globally, every gamma step certified exactly.

Truth by hand (tests/synthesis/problems/issue14-global-polynomial.toml): at mu = 0, eta = 0 is the
exact equilibrium and V = eta1^2 + eta2^2 has V' = -2 eta1^2 - 2 eta2^2, so the zero dynamics are
globally exponentially stable; kappa = 0 is constant, so the phi transient decouples at every gamma.
Before issue 14, mu_e = 29.99 (a float equilibrium, constant terms dropped) and every gamma step was
`unknown` with a 1e-47 residual on a monomial no Gram entry could absorb.
"""

from __future__ import annotations

import json
from fractions import Fraction
from pathlib import Path

import numpy as np

from certify.cli import main
from certify.certificate.check import check_certificate

PROBLEM = Path(__file__).parents[1] / "synthesis" / "problems" / "issue14-global-polynomial.toml"


def _decay_by_hand(eta: np.ndarray) -> np.ndarray:
    """V' for V = eta1^2 + eta2^2 along the zero dynamics at mu = 0, written out by hand."""
    e1, e2 = eta
    return 2 * e1 * (-e1 + e2**2) + 2 * e2 * (-e2 - e1 * e2)


def test_hand_truth():
    rng = np.random.default_rng(1)
    for eta in rng.normal(scale=10, size=(200, 2)):
        assert np.isclose(_decay_by_hand(eta), -2 * eta @ eta, rtol=1e-12, atol=1e-9)


def test_certified_at_mu_zero_globally_with_every_gamma_step_exact(tmp_path, capsys):
    assert main(["run", str(PROBLEM), "--out", str(tmp_path), "--no-validation", "--json"]) == 0
    capsys.readouterr()
    data = json.loads((tmp_path / "issue14-global-polynomial" / "certificate.json").read_text())
    assert data["verdict"] == "certified" and data["condition"] == "fixed-input"
    assert data["mu_e"] == 0.0 and data["eta_e"] == [0.0, 0.0]
    assert data["region"]["kind"] == "global"
    exact = data["proof"]["sos"]["exact"]
    V = next(g for g in exact["grams"] if g["name"] == "V")
    assert [[Fraction(v) for v in row] for row in V["gram"]] == [[1, 0], [0, 1]]  # V = eta1^2 + eta2^2 exactly
    gamma = data["gamma"]
    assert gamma["steps"] and all(step["outcome"] == "certified" for step in gamma["steps"])
    assert gamma["gamma_matters"] is False and gamma["region"]["kind"] == "global"
    assert isinstance(gamma["composite"]["sos"]["exact"], dict) and gamma["composite"]["P_exact"]
    report = check_certificate(data)
    assert report.passed, report.failures()
    assert any("exact rational arithmetic" in name and ok for name, ok, _ in report.checks)
