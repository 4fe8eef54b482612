"""The composite certificate's flow is rebuilt exactly from the problem, and gamma_min proved for it (issue 14).

For composites whose closed loop has exact numbers (acc: constant kappa, linear; polynomial-duffing:
constant kappa, cubic; nonlinear-spiral: polynomial kappa; linear-complex-pair: saturated-linear kappa, two
pieces with half-spaces; linear-mimo: two inputs, the policy's, shifted at its stored eta_e = 0, mu_e = 0;
pendulum-internal: a recast loop in (w, sin e1, cos e1 - 1, e2), whose sin/cos of the exact eta_e = 2 atan(t)
are rational)
``certify check`` rebuilds every piece's flow and half-spaces at the claimed gamma_min in rational
arithmetic and proves W' <= -lambda W for them. An edit of one stored flow or half-space coefficient by
1e-12 relative, which the sampled comparison (16 points at 1e-8) cannot see, fails; so does one of an
input-bounds step's composite (linear-siso-bounded). A recast composite's denominator D and its arc
constraint (rational, inside the domain's arc: certify.certificate.recast_arcs) fail a 1e-12 edit too.
"""

from __future__ import annotations

import copy
import json

import pytest

from certify.certificate import provenance
from certify.certificate.check import check_certificate
from certify.certificate.check_report import CheckReport
from certify.certificate.numbers import check_composite_system

from helpers import bundled_run

EXACT = ("acc", "polynomial-duffing", "nonlinear-spiral", "linear-complex-pair", "linear-mimo", "pendulum-internal")
RECAST = "pendulum-internal"
BOUNDED = "linear-siso-bounded"
EXACT_LINE = "composite: every piece's flow and half-spaces and the domain box are the float form"


@pytest.fixture(scope="module")
def certificates() -> dict[str, dict]:
    out, _, failures = bundled_run()
    assert not [f for f in failures if any(p in f for p in EXACT)]
    return {p: json.loads((out / p / "certificate.json").read_text()) for p in (*EXACT, BOUNDED)}


def _checks(data: dict) -> list[tuple[str, bool, str]]:
    return check_certificate(copy.deepcopy(data)).checks


@pytest.mark.parametrize("problem", EXACT)
def test_the_composite_flow_is_rebuilt_exactly_and_proved(certificates, problem):
    checks = _checks(certificates[problem])
    assert all(ok for _, ok, _ in checks), [c for c in checks if not c[1]]
    names = [name for name, _, _ in checks]
    assert any(n.startswith(EXACT_LINE) and n.endswith("(exact)") for n in names)
    assert any(n.startswith("composite: W' <= -lambda W identities rebuilt from W and the flow, half-spaces and box "
                            "rebuilt exactly") for n in names)
    assert not any("sampled, 16 points" in n for n in names)


@pytest.mark.parametrize("problem", EXACT)
def test_a_composite_flow_edit_below_the_sampling_tolerance_fails(certificates, problem):
    bad = copy.deepcopy(certificates[problem])
    flow = bad["gamma"]["composite"]["pieces"][0]["flow"]
    component = max(flow, key=lambda f: max(abs(c) for c in f["coefficients"]))
    i = max(range(len(component["coefficients"])), key=lambda j: abs(component["coefficients"][j]))
    component["coefficients"][i] *= 1 + 1e-12
    failed = [name for name, ok, _ in _checks(bad) if not ok]
    assert any(name.startswith(EXACT_LINE) for name in failed), failed
    derived = provenance.derive(copy.deepcopy(bad), CheckReport())
    sampled = CheckReport()  # without the exact link, the sampled comparison passes the edit
    check_composite_system(copy.deepcopy(bad), derived, sampled)
    line = next(c for c in sampled.checks if c[0].startswith("composite: every piece's flow and half-spaces"))
    assert line[1], line


def test_a_composite_box_edit_below_the_sampling_tolerance_fails(certificates):
    """polynomial-duffing's domain box (x's bounds through x(z) at gamma_min) is rebuilt exactly too."""
    bad = copy.deepcopy(certificates["polynomial-duffing"])
    box = bad["gamma"]["composite"]["box"]
    assert box
    g = max(box, key=lambda p: max(abs(c) for c in p["coefficients"]))
    i = max(range(len(g["coefficients"])), key=lambda j: abs(g["coefficients"][j]))
    g["coefficients"][i] *= 1 + 1e-12
    failed = [name for name, ok, _ in _checks(bad) if not ok]
    assert any(name.startswith(EXACT_LINE) for name in failed), failed


def test_the_recast_flow_is_the_hand_derived_pendulum_loop(certificates):
    """pendulum-internal's d/dt s_e1 = cos(eta_e + e1)... in y: e1' = e2 gives (sin e1)' = cos e1 e2 = (c + 1) e2
    times the denominator D = 2 - cos(eta_e + e1) normalised by its value 2 - cos(eta_e) at the equilibrium, with
    cos(eta_e), sin(eta_e) = (1 - t^2, 2t) / (1 + t^2) at eta_e = 2 atan(t) (proof.equilibrium's t)."""
    from fractions import Fraction

    data = certificates[RECAST]
    t = Fraction(data["proof"]["equilibrium"]["eta"][0].removeprefix("2*atan(").removesuffix(")"))
    cos_e, sin_e = (1 - t * t) / (1 + t * t), 2 * t / (1 + t * t)
    D0 = 2 - cos_e  # D = 2 - cos_e (c + 1) + sin_e s = D0 - cos_e c + sin_e s, divided by D0
    composite = data["gamma"]["composite"]
    names = composite["variables"]
    stored = composite["recast"]["denominator"]
    want = {"c_e1m1": -cos_e / D0, "s_e1": sin_e / D0}
    for exponent, c in zip(stored["exponents"], stored["coefficients"]):
        (name,) = [n for n, k in zip(names, exponent) if k] or ["1"]
        assert c == float(want.get(name, Fraction(1))), (name, c)


def _edit_fails(data: dict, polynomial: dict) -> list[str]:
    i = max(range(len(polynomial["coefficients"])), key=lambda j: abs(polynomial["coefficients"][j]))
    polynomial["coefficients"][i] *= 1 + 1e-12
    return [name for name, ok, _ in _checks(data) if not ok]


def test_a_recast_denominator_edit_fails(certificates):
    bad = copy.deepcopy(certificates[RECAST])
    failed = _edit_fails(bad, bad["gamma"]["composite"]["recast"]["denominator"])
    assert any(name.startswith(EXACT_LINE) for name in failed), failed


def test_a_recast_arc_constraint_edit_fails(certificates):
    """The arc constraint, sin(m) s + cos(m) c >= cos(3/2) rounded to rationals and tightened
    (recast_loop.rational_arc), is compared exactly with its rebuilt rational form."""
    bad = copy.deepcopy(certificates[RECAST])
    arc = next(g for g in bad["gamma"]["composite"]["box"] if any(e[2] for e in g["exponents"]))
    failed = _edit_fails(bad, arc)
    assert any(name.startswith(EXACT_LINE) for name in failed), failed


def _largest(polynomials: list[dict]) -> tuple[dict, int]:
    """The stored polynomial and index of the largest coefficient among ``polynomials``."""
    p = max(polynomials, key=lambda f: max(abs(c) for c in f["coefficients"]))
    return p, max(range(len(p["coefficients"])), key=lambda j: abs(p["coefficients"][j]))


@pytest.mark.parametrize("piece", [0, 1])
def test_a_half_space_edit_below_the_sampling_tolerance_fails(certificates, piece):
    """linear-complex-pair's half-spaces mu_e - K e >= 0 (unsaturated) and K e - mu_e >= 0 (saturated) are
    rebuilt exactly (K read as the exact rationals its floats are) and used in the exact identities."""
    bad = copy.deepcopy(certificates["linear-complex-pair"])
    halfspaces = bad["gamma"]["composite"]["pieces"][piece]["halfspaces"]
    assert halfspaces
    h, i = _largest(halfspaces)
    h["coefficients"][i] *= 1 + 1e-12
    failed = [name for name, ok, _ in _checks(bad) if not ok]
    assert any(name.startswith(EXACT_LINE) for name in failed), failed


def test_an_input_bounds_step_composite_is_rebuilt_exactly(certificates):
    """Each admissible grid gamma's composite under input bounds: exact lines, and a 1e-12 flow edit fails."""
    data = certificates[BOUNDED]
    checks = _checks(data)
    assert all(ok for _, ok, _ in checks), [c for c in checks if not c[1]]
    assert sum(1 for n, _, _ in checks if n.startswith(EXACT_LINE) and n.endswith("(exact)")) >= 3
    assert not any("sampled, 16 points" in n for n, _, _ in checks)
    bad = copy.deepcopy(data)
    step = next(s for s in bad["input_bounds"]["full_state"]["steps"] if s["outcome"] == "admissible")
    f, i = _largest(step["composite"]["pieces"][0]["flow"])
    f["coefficients"][i] *= 1 + 1e-12
    failed = [name for name, ok, _ in _checks(bad) if not ok]
    assert any(name.startswith(EXACT_LINE) for name in failed), failed
