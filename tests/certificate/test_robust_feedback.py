"""A polynomial positive feedback kappa at an irrational rest point, proved about the TRUE rest point e* (issue 14).

Hand truths from tests/system/nonlinear_suite/angle-cbf-trig-kappa.toml: on the zero-dynamics manifold h = mu, so
p' = sin(p) - mu, and the user kappa = 2 sin(p) - 1/2 (gamma = 1) gives the closed loop p' = 1/2 - sin(p): its one
rest point in the domain |p| <= 3/2 is pi/6, whose recast point (sin, cos) = (1/2, sqrt(3)/2) is on no rational point
of the circle, so the stored shift z_e is not z(e*). The rest point is computed here by a Newton iteration in mpmath
(50 digits) and must lie in the stored box; certify check must prove the decrease, positivity, sublevel and kappa >= 0
identities about e* (the robust lines) and name e* in the claim; the kappa >= 0 claim is tested by evaluating kappa
on the region ourselves; an RK4 integration written here, from a state of {V(z(p) - z(e*)) <= rho}, must converge to
e*; one rational edited in the box or in a Gram matrix must fail the check.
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
from certify.certificate.robust_equilibrium import KAPPA_LINE
from certify.model.problem import load_problem
from certify.pipeline.run import run_problem

SUITE = Path(__file__).resolve().parents[1] / "system" / "nonlinear_suite"
NAME = "angle-cbf-trig-kappa"
SOS_LINE = ("SOS identities hold for the true flow about the true equilibrium e* in the Krawczyk box, for every shift "
            "the box allows (V centred at e*; interval coefficients, exact LDL' of Q - tau I)")


@pytest.fixture(scope="module")
def certificate() -> dict:
    return json.loads(run_problem(load_problem(SUITE / f"{NAME}.toml"), validation=False).certificate.dumps())


def _rest_point() -> mpmath.mpf:
    """The zero of 1/2 - sin(p) near 1/2 by Newton's method (derivative -cos(p)), 50 digits."""
    with mpmath.workdps(50):
        p = mpmath.mpf(1) / 2
        for _ in range(40):
            p = p - (mpmath.mpf(1) / 2 - mpmath.sin(p)) / (-mpmath.cos(p))
        return +p


def _line(report, name: str) -> tuple[bool, str]:
    (found,) = [(ok, detail) for line, ok, detail in report.checks if line == name]
    return found


def _V(data: dict, p: float, e_star: float) -> float:
    """The certificate's V at w = z(p) - z(e*), z = (sin, cos) (the stored z_of_eta)."""
    assert data["V"]["z_of_eta"] == {"w1": "sin(eta1)", "w2": "cos(eta1)"}
    w = np.array([np.sin(p) - np.sin(e_star), np.cos(p) - np.cos(e_star)])
    poly = data["V"]["polynomial"]
    return sum(c * np.prod(w ** np.array(e)) for e, c in zip(poly["exponents"], poly["coefficients"]))


def test_the_box_holds_the_hand_rest_point_and_check_proves_every_identity_about_it(certificate):
    data = certificate
    record = data["proof"]["equilibrium"]
    assert record["kind"] == "enclosure" and record["closed_loop"] == "kappa" and "mu" not in record
    e_star = _rest_point()
    (midpoint,) = [Fraction(m) for m in record["enclosure"]["midpoint"]]
    radius = Fraction(record["enclosure"]["radius"])
    with mpmath.workdps(50):
        assert abs(mpmath.mpf(midpoint.numerator) / midpoint.denominator - e_star) <= \
            mpmath.mpf(radius.numerator) / radius.denominator
        assert abs(e_star - mpmath.pi / 6) < mpmath.mpf(10) ** -45
    assert radius <= Fraction(1, 10**12)
    z_e = [Fraction(x) for x in data["V"]["z_e"]]
    assert z_e[0] == Fraction(1, 2) and z_e[0] ** 2 + z_e[1] ** 2 != 1  # the stored shift is off the circle
    report = check_certificate(copy.deepcopy(data))
    assert report.passed, report.failures()
    ok, detail = _line(report, SOS_LINE)
    assert ok and all(name in detail for name in ("V_positive", "V_decrease", "sublevel0"))
    ok, detail = _line(report, KAPPA_LINE)
    assert ok and "kappa_nonnegative" in detail
    (zero,) = [c["statement"] for c in data["claims"] if c["kind"] == "zero-dynamics"]
    assert "e* ~" in zero and "q(., kappa(.))" in zero and "V centred at e*" in zero


def test_kappa_is_nonnegative_on_the_region_centred_at_the_true_rest_point(certificate):
    """kappa = 2 sin(p) - 1/2 >= 0 wherever V(z(p) - z(e*)) <= rho (a fine grid of the domain, evaluated here), and
    the region is not trivial: it reaches at least 0.05 from e*."""
    e_star = float(_rest_point())
    rho = float(certificate["region"]["rho"])
    inside = [p for p in np.linspace(-1.5, 1.5, 30001) if _V(certificate, p, e_star) <= rho]
    assert max(abs(p - e_star) for p in inside) > 0.05
    assert min(2 * np.sin(p) - 0.5 for p in inside) >= 0


def _rk4(f, x: float, dt: float, steps: int) -> float:
    for _ in range(steps):
        k1 = f(x); k2 = f(x + dt / 2 * k1); k3 = f(x + dt / 2 * k2); k4 = f(x + dt * k3)  # noqa: E702
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def test_rk4_from_the_certified_region_converges_to_the_boxed_rest_point(certificate):
    """The farthest grid state of {V(z(p) - z(e*)) <= rho} converges to e* under p' = sin(p) - kappa(p) written here."""
    e_star = float(_rest_point())
    rho = float(certificate["region"]["rho"])
    inside = [p for p in np.linspace(-1.5, 1.5, 3001) if _V(certificate, p, e_star) <= 0.99 * rho]
    start = max(inside, key=lambda p: abs(p - e_star))
    assert abs(start - e_star) > 0.05
    end = _rk4(lambda p: np.sin(p) - (2 * np.sin(p) - 0.5), start, 0.01, 4000)
    assert abs(end - e_star) <= 1e-8


def test_one_rational_of_the_box_or_of_a_gram_edited_fails_the_check(certificate):
    moved = copy.deepcopy(certificate)  # the box shifted by 10 radii: it no longer holds e* (and not eta_e)
    box = moved["proof"]["equilibrium"]["enclosure"]
    box["midpoint"][0] = str(Fraction(box["midpoint"][0]) + 10 * Fraction(box["radius"]))
    report = check_certificate(moved)
    assert not report.passed
    assert not next(ok for line, ok, _ in report.checks if line.startswith("equilibrium: the stored box holds"))
    for section, gram, line in ((("proof", "sos"), "V_decrease", SOS_LINE),
                                (("proof", "kappa_nonnegative", "sos"), "kappa_nonnegative", KAPPA_LINE)):
        bad = copy.deepcopy(certificate)
        sos = bad
        for key in section:
            sos = sos[key]
        block = next(g for g in sos["exact"]["grams"] if g["name"] == gram)
        block["gram"][0][0] = str(Fraction(block["gram"][0][0]) + Fraction(1, 10**12))
        report = check_certificate(bad)
        assert not report.passed and not _line(report, line)[0], gram


def test_sine_cosine_kappa_is_boxed_about_its_hand_rest_point_and_proved_there():
    """tests/gamma/recast_feedback/sine-cosine-kappa.toml: p' = sin(p) - kappa, kappa = 11/5 - 2 cos(p) (gamma = 1),
    whose rest point 2 atan(1/3) has sin = 3/5, cos = 4/5 (3/5 - 11/5 + 8/5 = 0). The root solver's float misses it by
    ~1e-15, so the closed-loop box is the narrowest of the radii that also holds the float: it must hold 2 atan(1/3)
    (mpmath, 50 digits), and both robust lines must pass."""
    problem = Path(__file__).resolve().parents[1] / "gamma" / "recast_feedback" / "sine-cosine-kappa.toml"
    data = json.loads(run_problem(load_problem(problem), validation=False).certificate.dumps())
    record = data["proof"]["equilibrium"]
    assert record["kind"] == "enclosure" and record["closed_loop"] == "kappa"
    (midpoint,) = [Fraction(m) for m in record["enclosure"]["midpoint"]]
    radius = Fraction(record["enclosure"]["radius"])
    with mpmath.workdps(50):
        e_star = 2 * mpmath.atan(mpmath.mpf(1) / 3)
        assert abs(mpmath.sin(e_star) - mpmath.cos(e_star) * 3 / 4) < mpmath.mpf(10) ** -45
        assert abs(mpmath.mpf(midpoint.numerator) / midpoint.denominator - e_star) <= \
            mpmath.mpf(radius.numerator) / radius.denominator
    assert radius <= Fraction(1, 10**9)
    report = check_certificate(copy.deepcopy(data))
    assert report.passed, report.failures()
    assert _line(report, SOS_LINE)[0] and _line(report, KAPPA_LINE)[0]
