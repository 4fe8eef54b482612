"""gamma_min of a recast (trig) closed loop under a feedback kappa (certify/gamma/recast_loop.py, kappa given).

tests/gamma/recast_feedback/sine-cosine-kappa.toml: x' = u, p' = sin(p) - x, h = x (relative degree 1), kappa =
gamma (1/5 + 2 (1 - cos p)) >= 1/5. Hand analysis of the closed loop under mu = kappa: x' = gamma (k(p) - x),
p' = sin p - x, k(p) = 11/5 - 2 cos p, equilibrium p_e = atan(3/4) (sin 3/5, cos 4/5), x_e = 3/5; Jacobian
[[-gamma, 6 gamma / 5], [-1, 4/5]]: trace 4/5 - gamma, determinant 2 gamma / 5 > 0, so the equilibrium is
asymptotically stable iff gamma > 4/5 and no certificate of convergence can exist below. Our own RK4 finds the
same threshold; the certified gamma_min must not be below either.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

import pytest

from certify.certificate.check import check_certificate
from certify.model.problem import load_problem
from certify.pipeline.run import run_problem

PROBLEM = Path(__file__).resolve().parent / "recast_feedback" / "sine-cosine-kappa.toml"
P_E, X_E = math.atan2(3, 4), 3 / 5


def _flow(x, p, gamma):
    return gamma * (11 / 5 - 2 * math.cos(p) - x), math.sin(p) - x


def _converges(gamma: float, t_final: float = 300.0, dt: float = 0.02) -> bool:
    """Our RK4 from 0.02 off the equilibrium: is the distance at t_final below half the initial one (else it grows
    or cycles)? (Near the threshold the decay rate (gamma - 4/5)/2 is small, hence the long horizon.)"""
    x, p = X_E, P_E + 0.02
    for _ in range(int(t_final / dt)):
        k1 = _flow(x, p, gamma)
        k2 = _flow(x + dt / 2 * k1[0], p + dt / 2 * k1[1], gamma)
        k3 = _flow(x + dt / 2 * k2[0], p + dt / 2 * k2[1], gamma)
        k4 = _flow(x + dt * k3[0], p + dt * k3[1], gamma)
        x += dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        p += dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        if abs(x - X_E) + abs(p - P_E) > 1.0:
            return False
    return abs(x - X_E) + abs(p - P_E) < 0.01


@pytest.fixture(scope="module")
def certificate() -> dict:
    return run_problem(load_problem(PROBLEM), validation=False).certificate.to_json()


def test_the_recast_feedback_composite_is_certified_and_rechecked(certificate):
    gamma = certificate["gamma"]
    assert certificate["verdict"] == "certified" and certificate["kappa"]["kind"] == "user"
    assert gamma["composite"] is not None and gamma["composite"]["recast"]["kappa_nonnegative"]["form"] == "circle-affine"
    full = next(c for c in certificate["claims"] if c["kind"] == "full-state")
    assert full["gamma"] == {"kind": "at", "values": [gamma["gamma_min"]]}
    assert check_certificate(certificate).passed


def test_certified_gamma_min_is_not_below_the_thresholds(certificate):
    lo, hi = 0.5, 1.2  # bisection of our simulation's threshold
    assert not _converges(lo) and _converges(hi)
    for _ in range(12):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if _converges(mid) else (mid, hi)
    gamma_min = certificate["gamma"]["gamma_min"]
    assert abs(hi - 0.8) < 0.02  # the simulation agrees with the hand threshold 4/5
    assert gamma_min >= hi and gamma_min >= 0.8
    assert gamma_min / 0.8 < 1.25  # measured 0.878 (1.10x)


@pytest.mark.parametrize("edit", ["form", "angle", "kappa_ref", "flow", "drop"])
def test_a_tampered_recast_feedback_composite_fails_check(certificate, edit):
    data = copy.deepcopy(certificate)
    composite = data["gamma"]["composite"]
    if edit == "form":
        composite["recast"]["kappa_nonnegative"] = {"form": "square", "c": 1.0, "root": composite["kappa_ref"]}
    elif edit == "angle":
        composite["recast"]["kappa_nonnegative"]["angle"] = ["e1", "c_e1m1", "s_e1"]
    elif edit == "kappa_ref":
        composite["kappa_ref"]["coefficients"][0] -= 0.5  # kappa would dip below 0 on the circle
    elif edit == "flow":
        composite["pieces"][0]["flow"][0]["coefficients"][0] *= 1.5
    else:
        del composite["recast"]["kappa_nonnegative"]
    assert not check_certificate(data).passed
