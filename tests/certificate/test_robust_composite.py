"""The composite W of the full closed loop, re-proved about the loop's TRUE rest point (issue 14, gamma stage).

Hand truths (tests/system/nonlinear_suite/sqrt2-internal.toml and cardano-internal.toml): x1' = u, a' = -a + x1,
b' = 2 - b^2 (resp. 1 - b - b^3), h = x1, gamma_1 = gamma. The composite is for the constant law
mu = mu_e (gamma / gamma_ref)^1 at gamma = gamma_min, i.e. u = gamma (mu_e - x1) (mu = u + gamma x1), so the
closed loop's one rest point in the domain is x* = (mu_e, mu_e, b*) with b* = sqrt 2 (resp. Cardano's
cbrt(1/2 + sqrt(31/108)) + cbrt(1/2 - sqrt(31/108))), computed here with mpmath. In the composite's coordinates
z = (x1 - mu_e, a - eta_e1, b - eta_e2) (r = 1, gamma_ref = 1) it is z* = (0, mu_e - eta_e1, b* - eta_e2): the
Krawczyk box of the check must hold it. W(z - z*) must decrease, W' <= -lambda W, along the vector field written
here with numpy at points of the domain inside {W <= rho}. Tampers: one rational of the exact Gram matrix or of
lambda set to 1 (above the hand bound 2 gamma_min = 1/4) fails the robust line; P_exact moved by 1e-12 fails the
check; the same identities about a box of radius 1/10 (its shift moves the identity's coefficients by up to 0.56 in
Frobenius norm, beyond the Gram margin) are not absorbed, so the robust test can fail.
"""

from __future__ import annotations

import copy
import json
from fractions import Fraction
from pathlib import Path

import mpmath
import numpy as np
import pytest

from certify.analysis.enclosure import PRECISION_BITS, Enclosure, interval_precision
from certify.certificate.check import _composite_link, check_certificate
from certify.certificate.provenance import derive
from certify.certificate.check_report import CheckReport
from certify.certificate.robust_composite import LINE, rest_point_box, robust_composite_identities
from certify.certificate.robust_equilibrium import absorb_identities
from certify.model.problem import load_problem
from certify.pipeline.run import run_problem
from helpers import edited_composite

SUITE = Path(__file__).resolve().parents[1] / "system" / "nonlinear_suite"
with mpmath.workdps(50):  # Cardano: the real cube roots of 1/2 +- sqrt(31/108) (the second is negative)
    _R = mpmath.sqrt(mpmath.mpf(31) / 108)
    TRUE_B = {"sqrt2-internal": mpmath.sqrt(2),
              "cardano-internal": mpmath.cbrt(mpmath.mpf(1) / 2 + _R) - mpmath.cbrt(_R - mpmath.mpf(1) / 2)}
DRIFT = {"sqrt2-internal": lambda b: 2 - b**2, "cardano-internal": lambda b: 1 - b - b**3}
BOUNDS = {"sqrt2-internal": [(0, 2), (-1, 1), (0.5, 3)], "cardano-internal": [(0, 2), (-1, 1), (-1, 2)]}


@pytest.fixture(scope="module")
def certificates() -> dict[str, dict]:
    return {name: json.loads(run_problem(load_problem(SUITE / f"{name}.toml"), validation=False).certificate.dumps())
            for name in TRUE_B}


def _line(report) -> tuple[bool, str]:
    (found,) = [(ok, detail) for name, ok, detail in report.checks if name == LINE]
    return found


@pytest.mark.parametrize("name", sorted(TRUE_B))
def test_the_composite_is_proved_about_the_true_rest_point(certificates, name):
    data = certificates[name]
    assert data["proof"]["equilibrium"]["kind"] == "enclosure" and data["gamma"]["composite"]["kappa_kind"] == "constant"
    report = check_certificate(copy.deepcopy(data))
    assert report.passed, report.failures()
    ok, detail = _line(report)
    assert ok and "piece0" in detail
    composite_lines = [(n, d) for n, ok, d in report.checks if n.startswith("composite")]
    assert not any("sampled, 16 points" in n or "not exact" in d for n, d in composite_lines)
    assert "z*" in next(c for c in data["claims"] if c["kind"] == "full-state")["statement"]


@pytest.mark.parametrize("name", sorted(TRUE_B))
def test_the_krawczyk_box_holds_the_hand_rest_point(certificates, name):
    data = certificates[name]
    composite = data["gamma"]["composite"]
    link = _composite_link(data, derive(data, CheckReport()))
    box, _ = rest_point_box(data, link)
    mu_e = Fraction(float(composite["mu_e"]))
    eta_e = [Fraction(float(v)) for v in composite["eta_e"]]
    with mpmath.workdps(50):
        hand = [mpmath.mpf(0), mpmath.mpf(mu_e.numerator) / mu_e.denominator - mpmath.mpf(eta_e[0].numerator) /
                eta_e[0].denominator, TRUE_B[name] - mpmath.mpf(eta_e[1].numerator) / eta_e[1].denominator]
        for m, v in zip(box.midpoint, hand):
            assert abs(mpmath.mpf(m.numerator) / m.denominator - v) <= mpmath.mpf(box.radius.numerator) / \
                box.radius.denominator
    assert box.radius <= Fraction(1, 10**20)


@pytest.mark.parametrize("name", sorted(TRUE_B))
def test_W_centred_at_the_true_rest_point_decreases_along_the_hand_vector_field(certificates, name):
    composite = certificates[name]["gamma"]["composite"]
    P, lam, rho, gamma = (np.array(composite["P"]), float(composite["lambda"]), float(composite["rho"]),
                          float(composite["gamma"]))
    mu_e, eta_e = float(composite["mu_e"]), np.array(composite["eta_e"], dtype=float)
    z_star = np.array([0.0, mu_e - eta_e[0], float(TRUE_B[name]) - eta_e[1]])
    rng = np.random.default_rng(3)
    L = np.linalg.cholesky(P)
    directions = rng.normal(size=(20000, 3))
    directions /= np.linalg.norm(directions, axis=1)[:, None]
    u = np.linalg.solve(L.T, (directions * np.sqrt(rho) * rng.uniform(0, 1, (20000, 1)) ** (1 / 3)).T).T
    x = u + z_star + np.array([mu_e, *eta_e])
    inside = np.all([(lo <= x[:, i]) & (x[:, i] <= hi) for i, (lo, hi) in enumerate(BOUNDS[name])], axis=0)
    assert inside.mean() > 0.5
    u, x = u[inside], x[inside]
    f = np.stack([gamma * (mu_e - x[:, 0]), -x[:, 1] + x[:, 0], DRIFT[name](x[:, 2])], axis=1)
    W = np.einsum("ni,ij,nj->n", u, P, u)
    W_dot = 2 * np.einsum("ni,ij,nj->n", u, P, f)
    assert np.all(W_dot <= -lam * W + 1e-15)


@pytest.mark.parametrize("where", ["gram", "lambda"])
def test_editing_one_number_fails_the_robust_composite_line(certificates, where):
    """One exact Gram rational moved by 1e-12 (p = m'Qm no longer holds exactly), or lambda = 1: near z* the loop is
    linear with the eigenvalue -gamma_min = -1/8 (w1' = -w1/8), so along that eigenvector W(u(t)) = W(u0) e^(-t/4)
    and no quadratic W has W' <= -lambda W with lambda > 1/4."""
    bad = edited_composite(certificates["sqrt2-internal"], where)
    ok, detail = _line(check_certificate(bad))
    assert not ok and detail


def test_editing_P_exact_fails_the_check(certificates):
    """W's exact Gram moved by 1e-12: inside the robust margin (that W also decreases), but W is not the stored one."""
    bad = copy.deepcopy(certificates["sqrt2-internal"])
    P = bad["gamma"]["composite"]["P_exact"]
    P[0][1] = P[1][0] = str(Fraction(P[0][1]) + Fraction(1, 10**12))
    assert not check_certificate(bad).passed


def test_a_wide_rest_point_box_is_not_absorbed(certificates):
    data = certificates["sqrt2-internal"]
    link = _composite_link(data, derive(data, CheckReport()))
    box, z = rest_point_box(data, link)
    with interval_precision(PRECISION_BITS):
        tight = robust_composite_identities(data, link, box, z)
        wide = robust_composite_identities(data, link, Enclosure(box.midpoint, Fraction(1, 10)), z)
        sos = data["gamma"]["composite"]["sos"]
        assert absorb_identities(tight, sos, "composite") == ([], ["piece0"])
        failures, done = absorb_identities(wide, sos, "composite")
    assert failures and not done
