"""The recast composite W about the loop's TRUE rest point when the rest angle is irrational (issue 14).

Hand truths (tests/system/nonlinear_suite/pendulum-boxed.toml): x1' = u, a' = b, b' = -sin(a) - b + 3/10,
c' = -c + x1, h = x1, gamma_1 = gamma. The composite is for the constant law mu = mu_e (gamma / gamma_ref) at
gamma = gamma_min, u = gamma (mu_e - x1), so the closed loop's one rest point in the domain is
x* = (mu_e, asin(3/10), 0, mu_e) (sin is increasing on a in [-1, 1]). The composite's recast coordinates measure
the angle from a0 = 2 atan(t), t the 64-bit rational nearest tan(eta_e1 / 2) (computed here with mpmath):
y = (x1 - mu_e, sin(a - a0), cos(a - a0) - 1, b - eta_e2, c - eta_e3), so y* = (0, sin(asin(3/10) - a0),
cos(asin(3/10) - a0) - 1, 0, mu_e - eta_e3), which the check's Krawczyk box must hold. W(y - y*) must decrease,
W' <= -lambda W, along the vector field written here with numpy (chain rule through sin and cos) at states of the
domain inside {W(y - y*) <= rho}. Tampers: one exact Gram rational moved by 1e-12, or lambda = 1 (near y* the loop
has w1' = -w1 / 8, so no W has lambda > 1/4), fail the robust line; rho ten times larger fails the region line; a
flow that does not keep the circle (a constant added to the c-component) is refused; a rest point box of radius
1/10 is not absorbed.
"""

from __future__ import annotations

import copy
import dataclasses
import json
from fractions import Fraction
from pathlib import Path

import mpmath
import numpy as np
import pytest

from certify.analysis.enclosure import PRECISION_BITS, Enclosure, interval_precision
from certify.certificate.check import _composite_link, check_certificate
from certify.certificate.check_report import CheckReport
from certify.certificate.provenance import derive
from certify.certificate.robust_composite import LINE, rest_point_box, robust_composite_identities
from certify.certificate.robust_equilibrium import absorb_identities
from certify.model.problem import load_problem
from certify.pipeline.run import run_problem
from helpers import edited_composite

CASE = Path(__file__).resolve().parents[1] / "system" / "nonlinear_suite" / "pendulum-boxed.toml"
REGION = "composite (recast): the region {W(z - z*) <= rho} lies in the domain inequalities"
BOUNDS = [(0, 2), (-1, 1), (-1, 1), (-1, 3)]


@pytest.fixture(scope="module")
def certificate() -> dict:
    return json.loads(run_problem(load_problem(CASE), validation=False).certificate.dumps())


def _line(report, prefix: str) -> tuple[bool, str]:
    (found,) = [(ok, detail) for name, ok, detail in report.checks if name.startswith(prefix)]
    return found


def _a0(eta_e1: float):
    """2 atan(t), t the 64-bit rational nearest tan(eta_e1 / 2) (the module docstring's coordinates)."""
    with mpmath.workprec(64):
        t = mpmath.tan(mpmath.mpf(eta_e1) / 2)
    return 2 * mpmath.atan(t)


def _hand_rest_point(composite: dict) -> list:
    mu_e, eta_e = float(composite["mu_e"]), [float(v) for v in composite["eta_e"]]
    with mpmath.workdps(50):
        offset = mpmath.asin(mpmath.mpf(3) / 10) - _a0(eta_e[0])
        return [mpmath.mpf(0), mpmath.sin(offset), mpmath.cos(offset) - 1, -mpmath.mpf(eta_e[1]),
                mpmath.mpf(mu_e) - mpmath.mpf(eta_e[2])]


def test_the_recast_composite_is_proved_about_the_true_rest_point(certificate):
    composite = certificate["gamma"]["composite"]
    assert certificate["proof"]["equilibrium"]["kind"] == "enclosure" and composite.get("recast")
    report = check_certificate(copy.deepcopy(certificate))
    assert report.passed, report.failures()
    ok, detail = _line(report, LINE)
    assert ok and "piece0" in detail
    ok, detail = _line(report, REGION)
    assert ok, detail
    composite_lines = [(n, d) for n, ok, d in report.checks if n.startswith("composite")]
    assert not any("sampled, 16 points" in n or "not exact" in d for n, d in composite_lines)
    statement = next(c for c in certificate["claims"] if c["kind"] == "full-state")["statement"]
    assert "z*" in statement and "2 atan(t)" in statement


def test_the_krawczyk_box_holds_the_hand_rest_point(certificate):
    link = _composite_link(certificate, derive(certificate, CheckReport()))
    box, _ = rest_point_box(certificate, link)
    with mpmath.workdps(50):
        radius = mpmath.mpf(box.radius.numerator) / box.radius.denominator
        for m, v in zip(box.midpoint, _hand_rest_point(certificate["gamma"]["composite"])):
            assert abs(mpmath.mpf(m.numerator) / m.denominator - v) <= radius
    assert box.radius <= Fraction(1, 10**20)


def test_W_centred_at_the_true_rest_point_decreases_along_the_hand_vector_field(certificate):
    composite = certificate["gamma"]["composite"]
    P, lam, rho, gamma = (np.array(composite["P"]), float(composite["lambda"]), float(composite["rho"]),
                          float(composite["gamma"]))
    mu_e, eta_e = float(composite["mu_e"]), [float(v) for v in composite["eta_e"]]
    a0 = float(_a0(eta_e[0]))
    y_star = np.array([float(v) for v in _hand_rest_point(composite)])
    x_star = np.array([mu_e, float(np.arcsin(0.3)), 0.0, mu_e])
    rng = np.random.default_rng(5)
    scale = np.sqrt(rho / np.diag(P))  # each coordinate's reach in {W <= rho} along its axis, roughly
    x = x_star + rng.uniform(-1, 1, (40000, 4)) * np.array([scale[0], scale[1], scale[3], scale[4]])
    y = np.stack([x[:, 0] - mu_e, np.sin(x[:, 1] - a0), np.cos(x[:, 1] - a0) - 1, x[:, 2] - eta_e[1],
                  x[:, 3] - eta_e[2]], axis=1)
    u = y - y_star
    W = np.einsum("ni,ij,nj->n", u, P, u)
    inside = (W <= rho) & np.all([(lo <= x[:, i]) & (x[:, i] <= hi) for i, (lo, hi) in enumerate(BOUNDS)], axis=0)
    assert inside.sum() > 1000
    x, y, u, W = x[inside], y[inside], u[inside], W[inside]
    a_dot = x[:, 2]
    y_dot = np.stack([gamma * (mu_e - x[:, 0]), np.cos(x[:, 1] - a0) * a_dot, -np.sin(x[:, 1] - a0) * a_dot,
                      -np.sin(x[:, 1]) - x[:, 2] + 0.3, -x[:, 3] + x[:, 0]], axis=1)
    W_dot = 2 * np.einsum("ni,ij,nj->n", u, P, y_dot)
    assert np.all(W_dot <= -lam * W + 1e-15)


@pytest.mark.parametrize("where", ["gram", "lambda"])
def test_editing_one_number_fails_the_robust_line(certificate, where):
    bad = edited_composite(certificate, where)
    ok, detail = _line(check_certificate(bad), LINE)
    assert not ok and detail


def test_a_larger_rho_fails_the_region_line(certificate):
    bad = copy.deepcopy(certificate)
    bad["gamma"]["composite"]["rho"] = 10 * float(bad["gamma"]["composite"]["rho"])
    ok, detail = _line(check_certificate(bad), REGION)
    assert not ok and "violated" in detail


def test_a_flow_that_leaves_the_circle_is_refused(certificate):
    link = _composite_link(certificate, derive(certificate, CheckReport()))
    names = certificate["gamma"]["composite"]["variables"]
    offsets = list(link.offsets[0])
    offsets[names.index("c_e1m1")] += Fraction(1, 10**6)
    moved = dataclasses.replace(link, offsets=(tuple(offsets),))
    found = rest_point_box(certificate, moved)
    assert isinstance(found, str) and "circle" in found


def test_a_wide_rest_point_box_is_not_absorbed(certificate):
    link = _composite_link(certificate, derive(certificate, CheckReport()))
    box, z = rest_point_box(certificate, link)
    with interval_precision(PRECISION_BITS):
        sos = certificate["gamma"]["composite"]["sos"]
        tight = robust_composite_identities(certificate, link, box, z)
        assert absorb_identities(tight, sos, "composite") == ([], ["piece0"])
        wide = robust_composite_identities(certificate, link, Enclosure(box.midpoint, Fraction(1, 10)), z)
        failures, done = absorb_identities(wide, sos, "composite")
    assert failures and not done
