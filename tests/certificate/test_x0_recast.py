"""A recast (sin, cos) loop's x0_in_region is decided by interval arithmetic (certify/certificate/x0_recast.py).

Truth by hand, from the problem files and the stored P_exact only (mpmath at 50 digits):
- c1-forced-pendulum (r = 1, h = x, x0 = (0.5, 0.3, 0)): the loop's z = (w1, e1, e2) with w1 = h - h_e,
  h_e = mu_e / gamma_ref (a constant kappa follows gamma as s mu_e, so h' = -gamma h + s mu_e rests at
  mu_e / gamma_ref), e = eta - eta_e; the recast y = (w1, sin e1, cos e1 - 1, e2), W = y' P_exact y.
- two-input-trig-design (r = 1, h = p, x0 = (1, 0.5, 0)): the designed policy makes the loop polynomial (no
  angles), eta_e = 0, mu_e = 0, so y = (p0, y0, v0) = (1, 0.5, 0) and W = y' P_exact y, a global claim.
The check's interval must hold the hand value (up to the 1e-20 between the float eta_e and the exact circle
point 2 atan(t) the loop is rebuilt at), and tampers with rho and x0_in_region must make the line fail.
"""

from __future__ import annotations

import copy
from fractions import Fraction

import mpmath
import pytest

from certify.certificate.check import check_certificate
from certify.model.problem import load_problem
from certify.pipeline.run import run_problem
from helpers import TESTS, session_once

LINE = "gamma: x0_in_region decided by interval arithmetic"
SUITE = TESTS / "system"


def _run(path) -> dict:
    """`certify run` (no validation) on a problem file, its certificate's JSON (once per test session)."""
    return session_once(f"x0_recast run\n{path}", lambda: run_problem(load_problem(path), validation=False)
                        .certificate.to_json())


@pytest.fixture(scope="module")
def pendulum() -> dict:
    return _run(SUITE / "adversarial" / "c1-forced-pendulum.toml")


@pytest.fixture(scope="module")
def trig() -> dict:
    return _run(SUITE / "nonlinear_suite" / "two-input-trig-design.toml")


def _x0_line(data: dict) -> tuple[bool, str]:
    return next((ok, detail) for name, ok, detail in check_certificate(data).checks if name.startswith(LINE))


def _interval(detail: str) -> tuple[float, float]:
    low, high = detail.split(" in [")[1].split("]")[0].split(", ")
    return float(low), float(high)


def _W(P: list, y: list) -> mpmath.mpf:
    with mpmath.workdps(50):
        return mpmath.fsum(mpmath.mpf(P[i][j]) * y[i] * y[j] for i in range(len(y)) for j in range(len(y)))


def _pendulum_W(data: dict) -> mpmath.mpf:
    composite = data["gamma"]["composite"]
    assert composite["variables"] == ["w1", "s_e1", "c_e1m1", "e2"]
    with mpmath.workdps(50):
        h_e = mpmath.mpf(composite["mu_e"]) / mpmath.mpf(composite["gamma_ref"])
        e1 = mpmath.mpf("0.3") - mpmath.mpf(composite["eta_e"][0])
        y = [mpmath.mpf("0.5") - h_e, mpmath.sin(e1), mpmath.cos(e1) - 1, -mpmath.mpf(composite["eta_e"][1])]
        return _W(_fractions(composite["P_exact"]), y)


def _fractions(rows: list) -> list:
    with mpmath.workdps(50):
        return [[mpmath.mpf(Fraction(str(v)).numerator) / Fraction(str(v)).denominator for v in row] for row in rows]


def test_pendulum_outside_by_intervals_matching_the_hand_value(pendulum):
    ok, detail = _x0_line(pendulum)
    assert ok and pendulum["gamma"]["x0_in_region"] is False and "recomputed False" in detail
    low, high = _interval(detail)
    hand = float(_pendulum_W(pendulum))
    assert low <= high and abs(low - hand) <= 1e-12 * hand and abs(high - hand) <= 1e-12 * hand
    assert hand > pendulum["gamma"]["composite"]["rho"]  # by hand too: x0 lies outside {W <= rho}


def test_pendulum_tampers(pendulum):
    hand = float(_pendulum_W(pendulum))
    inside = copy.deepcopy(pendulum)  # rho just above W(y0): x0 inside (the arcs and bounds hold at x0), stored True
    inside["gamma"]["composite"]["rho"] = hand * (1 + 1e-9)
    inside["gamma"]["x0_in_region"] = True
    ok, detail = _x0_line(inside)
    assert ok and "recomputed True" in detail
    below = copy.deepcopy(inside)  # rho just below W(y0): the stored True fails
    below["gamma"]["composite"]["rho"] = hand * (1 - 1e-9)
    ok, detail = _x0_line(below)
    assert not ok and "recomputed False, stored True" in detail
    flipped = copy.deepcopy(pendulum)  # the stored False flipped
    flipped["gamma"]["x0_in_region"] = True
    assert not _x0_line(flipped)[0]
    flipped = copy.deepcopy(inside)
    flipped["gamma"]["x0_in_region"] = False
    assert not _x0_line(flipped)[0]


def test_trig_design_inside_globally_matching_the_hand_value(trig):
    composite = trig["gamma"]["composite"]
    assert composite["variables"] == ["w1", "e1", "e2"] and composite["rho"] is None
    assert composite["eta_e"] == [0.0, 0.0] and composite["mu_e"] == 0.0
    ok, detail = _x0_line(trig)
    assert ok and trig["gamma"]["x0_in_region"] is True and "recomputed True" in detail
    hand = float(_W(_fractions(composite["P_exact"]), [mpmath.mpf(1), mpmath.mpf("0.5"), mpmath.mpf(0)]))
    low, high = _interval(detail)
    assert abs(low - hand) <= 1e-15 * hand and abs(high - hand) <= 1e-15 * hand
    tampered = copy.deepcopy(trig)  # a rho just below W(y0): the stored True fails
    tampered["gamma"]["composite"]["rho"] = hand * (1 - 1e-9)
    ok, detail = _x0_line(tampered)
    assert not ok and "recomputed False, stored True" in detail
    flipped = copy.deepcopy(trig)
    flipped["gamma"]["x0_in_region"] = False
    assert not _x0_line(flipped)[0]
