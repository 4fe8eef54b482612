"""max(0, p) at an irrational rest point, proved about the TRUE rest point e* in a Krawczyk box (issue 14).

Hand truths from the problem files (tests/system/nonlinear_suite):

* cubic-user-kappa-regional: z' = z + z^3 + mu, p = -3 z - 1/2, so the on piece is z' = z^3 - 2 z - 1/2, whose root
  in (-0.26, -0.25) is irrational (z^3 - 2 z - 1/2 has no rational root: +-1, +-1/2 fail).
* spiral-saturated: x3' = x3/5 + x4 + x1, x4' = -x3 + x4/5 - x3^3/10, h = x1, gamma = (5, 5), so on the zero-dynamics
  manifold x1 = mu / 25 and the on piece is eta1' = eta1/5 + eta2 + p/25, eta2' = -eta1 + eta2/5 - eta1^3/10 with
  p = 2 - 20 eta1 + 4 eta2.

The rest points are computed here by a Newton iteration in mpmath (50 digits) and must lie in the stored box; an RK4
integration written here, from a state of the certified region {V(z - z(e*)) <= rho}, must converge to it. certify
check must prove the decrease identities about e* (the robust line) and name e* in the claims; one rational edited in
the box or in a Gram matrix must fail the check.
"""

from __future__ import annotations

import copy
import json
from fractions import Fraction
from pathlib import Path

import mpmath
import numpy as np
import pytest

from certify.certificate.check import check_certificate
from certify.certificate.exact_composite import DROPPED
from certify.certificate.exact_flow import stored_shift_gap
from certify.certificate.robust_equilibrium import SATURATED_LINE
from certify.certificate.robust_composite import LINE as COMPOSITE_LINE
from certify.model.problem import load_problem
from certify.pipeline.run import run_problem
from certify.sos import RationalPolynomial

SUITE = Path(__file__).resolve().parents[1] / "system" / "nonlinear_suite"


def _cubic(z: float) -> float:
    return z + z**3 + max(0.0, -3 * z - 0.5)


def _spiral_on(e1, e2):
    p = 2 - 20 * e1 + 4 * e2
    return [e1 / 5 + e2 + p / 25, -e1 + e2 / 5 - e1**3 / 10]


def _spiral(eta):
    e1, e2 = eta
    mu = max(0.0, 2 - 20 * e1 + 4 * e2)
    return np.array([e1 / 5 + e2 + mu / 25, -e1 + e2 / 5 - e1**3 / 10])


def _newton(name: str, start: list[float]) -> list:
    """The on piece's rest point by Newton's method with a hand Jacobian, 50 digits."""
    with mpmath.workdps(50):
        x = [mpmath.mpf(v) for v in start]
        for _ in range(60):
            if name == "cubic-user-kappa-regional":
                x = [x[0] - (x[0]**3 - 2 * x[0] - mpmath.mpf(1) / 2) / (3 * x[0]**2 - 2)]
            else:
                f = _spiral_on(*x)
                J = mpmath.matrix([[mpmath.mpf(1) / 5 - mpmath.mpf(20) / 25, 1 + mpmath.mpf(4) / 25],
                                   [-1 - 3 * x[0]**2 / 10, mpmath.mpf(1) / 5]])
                step = mpmath.lu_solve(J, mpmath.matrix(f))
                x = [x[0] - step[0], x[1] - step[1]]
        return x


@pytest.fixture(scope="module")
def certificates() -> dict[str, dict]:
    names = ("cubic-user-kappa-regional", "spiral-saturated")
    return {name: json.loads(run_problem(load_problem(SUITE / f"{name}.toml"), validation=False).certificate.dumps())
            for name in names}


NAMES = ["cubic-user-kappa-regional", "spiral-saturated"]


def _report(data: dict):
    return check_certificate(copy.deepcopy(data))


def _line(report, name: str) -> tuple[bool, str]:
    (found,) = [(ok, detail) for line, ok, detail in report.checks if line == name]
    return found


@pytest.mark.parametrize("name", NAMES)
def test_the_box_holds_the_hand_rest_point_and_check_proves_the_decrease_about_it(certificates, name):
    data = certificates[name]
    record = data["proof"]["equilibrium"]
    assert record["kind"] == "enclosure" and record["closed_loop"] == "p"
    e_star = _newton(name, data["eta_e"])
    midpoint = [Fraction(m) for m in record["enclosure"]["midpoint"]]
    radius = Fraction(record["enclosure"]["radius"])
    with mpmath.workdps(50):
        for m, v in zip(midpoint, e_star):
            assert abs(mpmath.mpf(m.numerator) / m.denominator - v) <= mpmath.mpf(radius.numerator) / radius.denominator
    assert radius <= Fraction(1, 10**12)
    report = _report(data)
    assert report.passed, report.failures()
    ok, detail = _line(report, SATURATED_LINE)
    assert ok and "V_decrease_on" in detail and "V_decrease_off" in detail and "sublevel0" in detail
    ok, detail = _line(report, COMPOSITE_LINE)
    assert ok and "piece0" in detail and "piece1" in detail
    names = [line for line, _, _ in report.checks]
    assert not any("the stored flow_on" in line or "proved for the stored flows" in line or "sampled, 16" in line
                   for line in names)
    zero, full = (next(c["statement"] for c in data["claims"] if c["kind"] == kind)
                  for kind in ("zero-dynamics", "full-state"))
    assert "e* ~" in zero and "q(., kappa(.))" in zero and "z*" in full


def _V(data: dict, w: np.ndarray) -> float:
    poly = data["V"]["polynomial"]
    return sum(c * np.prod(w ** np.array(e)) for e, c in zip(poly["exponents"], poly["coefficients"]))


def _rk4(f, x: np.ndarray, dt: float, steps: int) -> np.ndarray:
    for _ in range(steps):
        k1 = f(x); k2 = f(x + dt / 2 * k1); k3 = f(x + dt / 2 * k2); k4 = f(x + dt * k3)  # noqa: E702
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


@pytest.mark.parametrize("name", NAMES)
def test_rk4_from_the_certified_region_converges_to_the_boxed_rest_point(certificates, name):
    """The farthest grid state of {V(z(eta) - z(e*)) <= rho} (inside the domain bounds) converges to e* under the
    closed loop max(0, p) written here."""
    data = certificates[name]
    e_star = np.array([float(v) for v in _newton(name, data["eta_e"])])
    rho = float(data["region"]["rho"])
    grid = np.linspace(-1.0, 1.0, 201)
    candidates = [np.array([a]) for a in grid] if len(e_star) == 1 else \
        [np.array([a, b]) for a in np.linspace(-1.5, 1.5, 121) for b in np.linspace(-1.5, 1.5, 121)]
    inside = [x for x in candidates if _V(data, x - e_star) <= 0.99 * rho]
    start = max(inside, key=lambda x: float(np.linalg.norm(x - e_star)))
    assert np.linalg.norm(start - e_star) > 0.05
    f = (lambda x: np.array([_cubic(float(x[0]))])) if len(e_star) == 1 else _spiral  # noqa: E731
    end = _rk4(f, start, 0.01, 20000)
    assert np.linalg.norm(end - e_star) <= 1e-8


@pytest.mark.parametrize("name", NAMES)
def test_one_rational_of_the_box_or_of_a_gram_edited_fails_the_check(certificates, name):
    data = certificates[name]
    moved = copy.deepcopy(data)  # the box shifted by 10 radii: it no longer holds e* (and not eta_e)
    box = moved["proof"]["equilibrium"]["enclosure"]
    m, r = Fraction(box["midpoint"][0]), Fraction(box["radius"])
    box["midpoint"][0] = str(m + 10 * r)
    report = _report(moved)
    assert not report.passed
    assert not next(ok for line, ok, _ in report.checks if line.startswith("equilibrium: the stored box holds"))
    bad = copy.deepcopy(data)  # the on piece's Gram: p = m'Qm no longer holds exactly
    block = next(g for g in bad["proof"]["sos"]["exact"]["grams"] if g["name"] == "V_decrease_on")
    block["gram"][0][0] = str(Fraction(block["gram"][0][0]) + Fraction(1, 10**12))
    report = _report(bad)
    assert not report.passed and not _line(report, SATURATED_LINE)[0]
    bad = copy.deepcopy(data)  # the composite's piece at rest
    block = next(g for g in bad["gamma"]["composite"]["sos"]["exact"]["grams"] if g["name"] == "piece0")
    block["gram"][0][0] = str(Fraction(block["gram"][0][0]) + Fraction(1, 10**12))
    assert not _line(_report(bad), COMPOSITE_LINE)[0]


def _poly(terms: dict) -> RationalPolynomial:
    return RationalPolynomial(2, {m: Fraction(c) for m, c in terms.items()})


def _stored(terms: dict) -> dict:
    return {"variables": ["a", "b"], "exponents": [list(m) for m in terms], "coefficients": list(terms.values())}


def test_the_dropped_term_rule_of_the_stored_shift_gap():
    """exact F = 1 + a + 2 b + 1e-13 a b (scale 2). A stored copy without the a b term: forgiven with forgive = 1e-12
    (1e-13 <= 1e-12 * 2), counted as 1e-13 / 2 without; a missing a: counted |1| / 2 however forgiven. A stored term F
    lacks: inf. The constant missing: skipped with drop_constant, counted 1/2 without; the residual is |F(0)| / 2 = 1/2,
    or 0 when not asked for."""
    tiny = Fraction(1, 10**13)
    exact = (_poly({(0, 0): 1, (1, 0): 1, (0, 1): 2, (1, 1): tiny}),)
    without_ab = [_stored({(0, 0): 1.0, (1, 0): 1.0, (0, 1): 2.0})]
    assert stored_shift_gap(without_ab, exact, forgive=DROPPED) == (0.0, 0.5)
    gap, _ = stored_shift_gap(without_ab, exact)
    assert gap == pytest.approx(float(tiny / 2), rel=1e-12)
    without_a = [_stored({(0, 0): 1.0, (0, 1): 2.0, (1, 1): float(tiny)})]
    assert stored_shift_gap(without_a, exact, forgive=DROPPED)[0] == 0.5
    extra = [_stored({(0, 0): 1.0, (1, 0): 1.0, (0, 1): 2.0, (1, 1): float(tiny), (2, 0): 1e-30})]
    assert stored_shift_gap(extra, exact)[0] == float("inf")
    no_constant = [_stored({(1, 0): 1.0, (0, 1): 2.0, (1, 1): float(tiny)})]
    assert stored_shift_gap(no_constant, exact, drop_constant=True)[0] <= 1e-29
    assert stored_shift_gap(no_constant, exact, drop_constant=False)[0] == 0.5
    assert stored_shift_gap(no_constant, exact, drop_constant=False, residual=False)[1] == 0.0
    assert stored_shift_gap(no_constant * 2, exact) == (float("inf"), float("inf"))  # not one polynomial a component
