"""A recast composite's arc constraint is rational and proved inside the domain's bound (issue 14).

Hand truths (tests/system/nonlinear_suite/pendulum-boxed.toml): the angle a has the domain bound -1 <= a <= 1; the
composite measures it from a0 = 2 atan(t), t the 64-bit rational nearest tan(eta_e1 / 2) (computed here with
mpmath), so with e = a - a0 the bound is |e - m| <= w, m = -a0, w = 1, i.e. sin(m) sin e + cos(m) cos e >= cos(1).
The stored arc must be that inequality in (s, c - 1) to float rounding, with its constant raised by a margin of
about 1e-12 (so that the set it carves lies strictly inside the bound), and certify check must prove that set inside
[-1, 1]. arc_within is also tested directly on arcs built here: one whose constant is cos(w) - 1e-12 (reaching
beyond the bound) fails, one with cos(w) + 1e-12 passes, the whole circle fails, a term in another variable fails.
Tamper: the stored arc's constant moved by 1e-11 fails the exact box line.
"""

from __future__ import annotations

import copy
import math
import json
from fractions import Fraction
from pathlib import Path

import mpmath
import pytest
import sympy

from certify.certificate.check import check_certificate
from certify.certificate.recast_arcs import LINE, arc_within, from_shifted_angle
from certify.model.problem import load_problem
from certify.pipeline.run import run_problem
from certify.sos import RationalPolynomial

CASE = Path(__file__).resolve().parents[1] / "system" / "nonlinear_suite" / "pendulum-boxed.toml"
EXACT = "composite: every piece's flow and half-spaces and the domain box are the float form of the closed loop"


@pytest.fixture(scope="module")
def certificate() -> dict:
    return json.loads(run_problem(load_problem(CASE), validation=False).certificate.dumps())


def _arc(composite: dict) -> dict:
    names = list(composite["variables"])
    s, c = names.index("s_e1"), names.index("c_e1m1")
    for g in composite["box"]:
        used = {i for e in g["exponents"] for i, k in enumerate(e) if k}
        if used <= {s, c} and used:
            return g
    raise AssertionError("no arc constraint stored")


def test_the_stored_arc_is_the_domain_bound_tightened_and_proved_inside(certificate):
    composite = certificate["gamma"]["composite"]
    report = check_certificate(copy.deepcopy(certificate))
    assert report.passed, report.failures()
    (found,) = [(ok, detail) for name, ok, detail in report.checks if name == LINE]
    assert found[0] and "a in [-1, 1]" in found[1]
    names = list(composite["variables"])
    g = _arc(composite)
    terms = {tuple(e): c for e, c in zip(g["exponents"], g["coefficients"])}
    with mpmath.workdps(30):
        with mpmath.workprec(64):
            t = mpmath.tan(mpmath.mpf(float(composite["eta_e"][0])) / 2)
        a0 = 2 * mpmath.atan(t)
        m = -a0
        s_term = tuple(int(n == "s_e1") for n in names)
        c_term = tuple(int(n == "c_e1m1") for n in names)
        assert terms[s_term] == pytest.approx(float(mpmath.sin(m)), rel=1e-15)
        assert terms[c_term] == pytest.approx(float(mpmath.cos(m)), rel=1e-15)
        constant = terms[(0,) * len(names)]  # cos(m) - cos(1) - margin
        margin = float(mpmath.cos(m) - mpmath.cos(1)) - constant
        assert 5e-13 < margin < 2e-12


def _polynomial(a, b, k) -> RationalPolynomial:
    """a s + b (c - 1) + (b - k) in the variables (s, c - 1): the arc a sin e + b cos e >= k."""
    return RationalPolynomial(2, {(1, 0): Fraction(a), (0, 1): Fraction(b), (0, 0): Fraction(b) - Fraction(k)})


@pytest.mark.parametrize("shift", [sympy.Integer(0), 2 * sympy.atan(sympy.Rational(1, 3)), sympy.Rational(1, 5)])
def test_arc_within_decides_the_arc_against_the_bound(shift):
    lo, hi = Fraction(-1, 2), Fraction(3, 2)
    with mpmath.workdps(50):
        a0 = mpmath.mpf(sympy.N(shift, 50))
        m, w = (mpmath.mpf(1) / 2) - a0, mpmath.mpf(1)
        sin_m, cos_m, cos_w = (Fraction(mpmath.nstr(v, 45)) for v in (mpmath.sin(m), mpmath.cos(m), mpmath.cos(w)))
    names = ["s", "cm1"]
    inside = _polynomial(sin_m, cos_m, cos_w + Fraction(1, 10**12))
    assert arc_within(inside, names, "s", "cm1", lo, hi, from_shifted_angle(shift)) == ""
    beyond = _polynomial(sin_m, cos_m, cos_w - Fraction(1, 10**12))
    assert "may reach an end" in arc_within(beyond, names, "s", "cm1", lo, hi, from_shifted_angle(shift))
    whole = _polynomial(sin_m, cos_m, Fraction(-2))
    assert arc_within(whole, names, "s", "cm1", lo, hi, from_shifted_angle(shift)) != ""
    other = RationalPolynomial(3, {(1, 0, 0): sin_m, (0, 1, 0): cos_m, (0, 0, 1): Fraction(1)})
    assert "a term other than" in arc_within(other, ["s", "cm1", "x"], "s", "cm1", lo, hi, from_shifted_angle(shift))


def test_a_moved_arc_constant_fails_the_exact_box_line(certificate):
    bad = copy.deepcopy(certificate)
    g = _arc(bad["gamma"]["composite"])
    k = [list(map(int, e)) for e in g["exponents"]].index([0] * len(bad["gamma"]["composite"]["variables"]))
    g["coefficients"][k] *= 1 + 1e-11
    failed = [name for name, ok, _ in check_certificate(bad).checks if not ok]
    assert any(name.startswith(EXACT) for name in failed)


ZERO_DYNAMICS = Path(__file__).resolve().parents[1] / "system" / "nonlinear_suite" / "angle-cbf-trig-kappa.toml"


@pytest.fixture(scope="module")
def zero_dynamics() -> dict:
    return json.loads(run_problem(load_problem(ZERO_DYNAMICS), validation=False).certificate.dumps())


def test_the_zero_dynamics_arc_is_proved_inside_its_bound(zero_dynamics):
    """p in [-3/2, 3/2] (m = 0, w = 3/2): the arc is cos p >= cos(3/2) + margin, in the proof's w = z(eta) - z_e with
    z = (sin p, cos p): w2 + z_e2 - cos(3/2) - margin >= 0. A constant raised by 2e-12 lets it reach past the bound
    (g = +1e-12 at p = +-3/2), and the arc line fails."""
    from certify.certificate.region_domain import ARC_LINE

    report = check_certificate(copy.deepcopy(zero_dynamics))
    assert report.passed, report.failures()
    (found,) = [(ok, detail) for name, ok, detail in report.checks if name == ARC_LINE]
    assert found[0] and "p in [-3/2, 3/2]" in found[1]
    V = zero_dynamics["V"]
    assert [V["z_of_eta"][n] for n in ("w1", "w2")] == ["sin(eta1)", "cos(eta1)"]
    (g,) = zero_dynamics["region"]["constraints"]
    terms = {tuple(e): c for e, c in zip(g["exponents"], g["coefficients"])}
    assert set(terms) == {(0, 0), (0, 1)} and terms[(0, 1)] == 1.0
    margin = (V["z_e"][1] - math.cos(1.5)) - terms[(0, 0)]
    assert 5e-13 < margin < 2e-12
    bad = copy.deepcopy(zero_dynamics)
    k = [list(e) for e in bad["region"]["constraints"][0]["exponents"]].index([0, 0])
    bad["region"]["constraints"][0]["coefficients"][k] += 2e-12
    failed = [name for name, ok, _ in check_certificate(bad).checks if not ok]
    assert ARC_LINE in failed
