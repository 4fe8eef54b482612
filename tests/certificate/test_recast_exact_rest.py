"""A recast composite whose float eta_e is itself an exact rest point (issue 14): no sampled comparison is left.

Hand truths (tests/system/nonlinear_suite/two-input-trig-design.toml): p' = u1 + cos(y) u2, y' = v,
v' = sin(y) + u2 - u1/2, h = p. Under the designed equality v' = -y - (433/250) v and the barrier row
u1 + cos(y) u2 = -gamma p (gamma = gamma_min), the closed loop is p' = -gamma p, y' = v, v' = -y - 433/250 v:
its one rest point is the origin (sin(0) = 0 and cos(0) = 1 are rational; the equality cancels sin(y) and the
denominator 1 + cos(y)/2 exactly, so nothing is left to recast), and the loop rebuilt exactly from the problem at
the stored floats eta_e = (0, 0) read exactly vanishes there exactly (no exact solver finds that point: q keeps the
free input u2). The composite's flow must then be the float rounding of that hand loop, and the
identities are proved for it: the "sampled, 16 points ... not exact" line is gone. Tampers: a 1e-11 relative edit
of one stored flow coefficient fails the exact flow line; the designed gain's rational in the rebuilt loop is
433/250, so a flow coefficient moved to -1.732 (the float gain) fails as well.
"""

from __future__ import annotations

import copy
import json
from fractions import Fraction
from pathlib import Path

import pytest

from certify.certificate.check import check_certificate
from certify.model.problem import load_problem
from certify.pipeline.run import run_problem

CASE = Path(__file__).resolve().parents[1] / "system" / "nonlinear_suite" / "two-input-trig-design.toml"
EXACT = "composite: every piece's flow and half-spaces and the domain box are the float form of the closed loop"


@pytest.fixture(scope="module")
def certificate() -> dict:
    return json.loads(run_problem(load_problem(CASE), validation=False).certificate.dumps())


def _failed(data: dict) -> list[str]:
    return [name for name, ok, _ in check_certificate(data).checks if not ok]


def _component(composite: dict, name: str) -> dict:
    """The stored flow component of the recast variable ``name``."""
    return composite["pieces"][0]["flow"][list(composite["variables"]).index(name)]


def _hand_flow(gamma: float) -> list[dict[tuple[int, ...], float]]:
    """The closed loop of the module docstring in the composite's (w1, e1, e2) = (p, y, v): the designed equality
    cancels sin(y) and the denominator 1 + cos(y)/2 exactly, so no angle is left to recast."""
    return [{(1, 0, 0): -gamma}, {(0, 0, 1): 1.0}, {(0, 1, 0): -1.0, (0, 0, 1): -433 / 250}]


def _exact_composite_line(certificate) -> str:
    """The one exact composite-link line of a passing check (no sampled link)."""
    report = check_certificate(copy.deepcopy(certificate))
    assert report.passed, report.failures()
    names = [name for name, _, _ in report.checks]
    assert not any("sampled, 16 points" in name for name in names)
    (line,) = [name for name in names if name.startswith(EXACT)]
    return line


def test_the_floats_at_an_exact_rest_point_make_the_recast_composite_exact(certificate):
    composite = certificate["gamma"]["composite"]
    assert composite.get("recast") and [float(v) for v in composite["eta_e"]] == [0.0, 0.0]
    line = _exact_composite_line(certificate)
    assert "the exact rest point eta_e = (0, 0)" in line and line.endswith("(exact)")
    assert list(composite["variables"]) == ["w1", "e1", "e2"]
    stored = [{tuple(e): c for e, c in zip(f["exponents"], f["coefficients"])} for f in composite["pieces"][0]["flow"]]
    assert stored == _hand_flow(float(composite["gamma"]))
    assert Fraction(433, 250) == Fraction("1.732")  # the designed gain is exactly the rational the float prints


def test_a_moved_flow_coefficient_fails_the_exact_flow_line(certificate):
    for variable, monomial in (("e2", "e2"), ("e2", "e1"), ("w1", "w1")):
        bad = copy.deepcopy(certificate)
        composite = bad["gamma"]["composite"]
        component = composite["pieces"][0]["flow"][list(composite["variables"]).index(variable)]
        exponent = [int(n == monomial) for n in composite["variables"]]
        k = [list(map(int, e)) for e in component["exponents"]].index(exponent)
        component["coefficients"][k] *= 1 + 1e-11
        assert any(name.startswith(EXACT) for name in _failed(bad)), (variable, monomial)


FEEDBACK = Path(__file__).resolve().parents[1] / "gamma" / "recast_feedback" / "sine-cosine-kappa.toml"


@pytest.fixture(scope="module")
def feedback() -> dict:
    return json.loads(run_problem(load_problem(FEEDBACK), validation=False).certificate.dumps())


def _newton_rest_angle():
    """The closed loop's rest angle by our own Newton iteration (tests/gamma/recast_feedback/sine-cosine-kappa.toml:
    p' = sin p - x, x' = gamma (kappa(p) - x), kappa = 11/5 - 2 cos p, so sin p = 11/5 - 2 cos p at rest)."""
    import mpmath

    with mpmath.workdps(60):
        p = mpmath.mpf("0.64")
        for _ in range(40):
            p -= (mpmath.sin(p) - mpmath.mpf(11) / 5 + 2 * mpmath.cos(p)) / (mpmath.cos(p) - 2 * mpmath.sin(p))
        return p


def test_a_recast_feedback_composite_is_rebuilt_exactly_at_its_rational_circle_point(feedback):
    """Under kappa = gamma (11/5 - 2 cos p) the rest angle is atan(3/4) = 2 atan(1/3) (sin 3/5, cos 4/5, by hand;
    tan(p/2) = (1 - cos p) / sin p = 1/3): the loop is rebuilt exactly there, and the line names that point."""
    import mpmath

    with mpmath.workdps(60):
        assert abs(_newton_rest_angle() - 2 * mpmath.atan(mpmath.mpf(1) / 3)) < mpmath.mpf(10) ** -50
    composite = feedback["gamma"]["composite"]
    assert composite["recast"]["kappa_nonnegative"]["form"] == "circle-affine"
    line = _exact_composite_line(feedback)
    assert "the exact rest point eta_e = (2*atan(1/3))" in line and line.endswith("(exact)")
    # by hand, at p* = 2 atan(1/3): x = w1 + kappa(p* + e) = w1 + 3/5 + 6/5 s - 8/5 (c - 1) (gamma/gamma_min = 1) and
    # sin(p* + e) = 3/5 c + 4/5 s, so p' = -w1 - 2/5 s + 11/5 (c - 1); s' = c p', (c - 1)' = -s p'
    assert list(composite["variables"]) == ["w1", "s_e1", "c_e1m1"]
    p_dot = {(1, 0, 0): -1.0, (0, 1, 0): -2 / 5, (0, 0, 1): 11 / 5}
    s_dot = {**p_dot, **{(m[0], m[1], m[2] + 1): c for m, c in p_dot.items()}}
    c_dot = {(m[0], m[1] + 1, m[2]): -c for m, c in p_dot.items()}
    for stored, hand in zip(composite["pieces"][0]["flow"][1:], (s_dot, c_dot)):
        terms = {tuple(e): c for e, c in zip(stored["exponents"], stored["coefficients"])}
        assert set(terms) == set(hand) and all(terms[m] == pytest.approx(hand[m], rel=1e-15) for m in hand)
    # kappa_ref = kappa(p* + e) / gamma-scaling = 3/5 + 6/5 s - 8/5 (c - 1), the rounding of the exact rationals
    stored = composite["kappa_ref"]
    kappa_ref = {tuple(e): c for e, c in zip(stored["exponents"], stored["coefficients"])}
    assert kappa_ref == {(0, 0, 0): 3 / 5, (0, 1, 0): 6 / 5, (0, 0, 1): -8 / 5}


def test_a_moved_recast_feedback_flow_coefficient_fails_the_exact_flow_line(feedback):
    bad = copy.deepcopy(feedback)
    composite = bad["gamma"]["composite"]
    row = composite["pieces"][0]["flow"][list(composite["variables"]).index("s_e1")]
    k = [list(map(int, e)) for e in row["exponents"]].index([int(n == "c_e1m1") for n in composite["variables"]])
    row["coefficients"][k] *= 1 + 1e-11
    assert any(name.startswith(EXACT) for name in _failed(bad))
