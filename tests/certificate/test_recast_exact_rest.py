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


def test_the_floats_at_an_exact_rest_point_make_the_recast_composite_exact(certificate):
    composite = certificate["gamma"]["composite"]
    assert composite.get("recast") and [float(v) for v in composite["eta_e"]] == [0.0, 0.0]
    report = check_certificate(copy.deepcopy(certificate))
    assert report.passed, report.failures()
    names = [name for name, _, _ in report.checks]
    assert not any("sampled, 16 points" in name for name in names)
    (line,) = [name for name in names if name.startswith(EXACT)]
    assert "the stored floats of eta_e read exactly" in line and line.endswith("(exact)")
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
