"""The last sampled zero-dynamics links rebuilt exactly in the stored coordinates (issue 14).

Where no exact equilibrium exists (the rest point of z' = z^3 - 2 z - 1/2 is irrational), the proof's
coordinates w = z(eta) - z_e still are exact: z_e is the stored float, read as the exact rational it is. There
p, kappa(w) and the flows are rational polynomials, written out below by hand from the problem files; certify
check must compare the stored copies with them per coefficient (an edit of 1e-11 relative, far inside the old
64-point comparison's 1e-6, fails) and prove the identities that need no rest point at w = 0 for them.
"""

from __future__ import annotations

import contextlib
import copy
import io
import json
from fractions import Fraction
from pathlib import Path

import pytest

from certify.certificate.check import check_certificate
from certify.cli import main

from helpers import scratch_dir

SUITE = Path(__file__).resolve().parents[1] / "system" / "nonlinear_suite"
SATURATED_LINE = "max(0, p): p and the flows of both pieces are the float form of the re-derived zero dynamics"
EXACT_FLOW_LINE = "proof.flow is the float rounding of the re-derived zero dynamics under kappa, rebuilt exactly"
KAPPA_LINE = "kappa >= 0: the proof's kappa(w) is the float rounding of the certificate's kappa"
FLOW_LINE = "proof.flow is the re-derived zero dynamics under kappa, rebuilt exactly in the proof's coordinates at the " \
            "stored z_e"


@pytest.fixture(scope="module")
def certificates() -> dict[str, dict]:
    out = scratch_dir("certify-stored-shift-")
    names = ("cubic-user-kappa-regional", "cubic-designed-alternation", "angle-cbf-trig-kappa")
    for name in names:
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            assert main(["run", str(SUITE / f"{name}.toml"), "--out", str(out), "--no-validation", "--quiet"]) == 0
    return {name: json.loads((out / name / "certificate.json").read_text()) for name in names}


def _checks(data: dict) -> list:
    return check_certificate(copy.deepcopy(data)).checks


def _failed(data: dict) -> list[str]:
    return [name for name, ok, _ in _checks(data) if not ok]


def _coefficients(stored: dict) -> dict[tuple[int, ...], Fraction]:
    return {tuple(e): Fraction(c) for e, c in zip(stored["exponents"], stored["coefficients"])}


def _cubic(coefficients_of_z: list[Fraction], c: Fraction) -> dict[tuple[int, ...], Fraction]:
    """sum_k a_k z^k at z = w + c, expanded by the binomial theorem (one variable w)."""
    from math import comb

    out: dict[tuple[int, ...], Fraction] = {}
    for k, a in enumerate(coefficients_of_z):
        for j in range(k + 1):
            out[(j,)] = out.get((j,), Fraction(0)) + a * comb(k, j) * c ** (k - j)
    return {m: v for m, v in out.items() if v != 0}


def _close(stored: dict, exact: dict, tolerance: float = 1e-13) -> bool:
    got = _coefficients(stored)
    scale = max(abs(v) for v in exact.values())
    return all(abs(got.get(m, Fraction(0)) - exact.get(m, Fraction(0))) <= tolerance * scale for m in set(got) | set(exact))


def test_saturated_pieces_are_checked_exactly(certificates):
    """z' = z + z^3 + mu, p = -3 z - 1/2 (the problem file): in w = z - z_e, with z_e the stored float, p(w),
    flow_on = z + z^3 + p and flow_off = z + z^3 are the binomial expansions computed here."""
    data = certificates["cubic-user-kappa-regional"]
    checks = _checks(data)
    assert all(ok for _, ok, _ in checks), [c for c in checks if not c[1]]
    line = next(c for c in checks if c[0].startswith(SATURATED_LINE))
    assert "(exact, per coefficient)" in line[0]
    assert not any(name.startswith("max(0, p)") and "sampled" in name for name, _, _ in checks)
    decrease = next(c for c in checks if c[0].startswith("max(0, p): decrease on p >= 0"))
    # the closed loop's Krawczyk box (proof.equilibrium): flow_on exact less its constant, proved about e* robustly
    assert "p and both flows rebuilt exactly from the problem, flow_on less its constant" in decrease[0]
    c = Fraction(data["V"]["z_e"][0])
    proof = data["proof"]
    assert _close(proof["p"], _cubic([Fraction(-1, 2), Fraction(-3)], c))
    assert _close(proof["flow_off"][0], _cubic([0, 1, 0, 1], c))
    assert _close(proof["flow_on"][0], _cubic([Fraction(-1, 2), -2, 0, 1], c))


@pytest.mark.parametrize("field", ["p", "flow_on", "flow_off"])
def test_a_saturated_coefficient_edit_below_the_sampling_tolerance_fails(certificates, field):
    bad = copy.deepcopy(certificates["cubic-user-kappa-regional"])
    stored = bad["proof"][field] if field == "p" else bad["proof"][field][0]
    i = max(range(len(stored["coefficients"])), key=lambda j: abs(stored["coefficients"][j]))
    stored["coefficients"][i] *= 1 + 1e-11
    assert any(name.startswith(SATURATED_LINE) for name in _failed(bad))


def test_kappa_and_flow_at_a_float_equilibrium_are_checked_exactly(certificates):
    """The alternation's kappa: kappa(w) in the stored coordinates is exact (kappa >= 0 needs no rest point), and
    the flow is exact: at the stored z_e but for its constant where z' = z + z^3 + kappa(z) has an irrational rest
    point (a kappa with decimal coefficients), or wholly, where the synthesis rationalised kappa so that the
    equilibrium is an exact rational point (the escalation does, certify.synthesis.kappa_alternation)."""
    data = certificates["cubic-designed-alternation"]
    checks = _checks(data)
    assert all(ok for _, ok, _ in checks), [c for c in checks if not c[1]]
    assert any(name.startswith(KAPPA_LINE) and name.endswith("(exact)") for name, _, _ in checks)
    flow_lines = [name for name, _, _ in checks if name.startswith(FLOW_LINE) or
                  (name.startswith(EXACT_FLOW_LINE) and name.endswith("(exact)"))]
    assert len(flow_lines) == 1
    assert not any("sampled" in name and ("kappa(w)" in name or "proof.flow" in name) for name, _, _ in checks)
    bad = copy.deepcopy(data)
    bad["proof"]["kappa_nonnegative"]["polynomial"]["coefficients"][0] *= 1 + 1e-11
    assert any(name.startswith(KAPPA_LINE) for name in _failed(bad))
    bad = copy.deepcopy(data)
    flow = bad["proof"]["flow"][0]["coefficients"]
    i = max(range(len(flow)), key=lambda j: abs(flow[j]))
    flow[i] *= 1 + 1e-11
    assert flow_lines[0] in _failed(bad)


def test_a_flow_that_vanishes_at_the_stored_shift_is_the_exact_one(certificates):
    """p' = 1/2 - sin p under kappa = 2 sin p - 1/2: with s = w1 + 1/2 (z_e's first entry is exactly 1/2) the flow
    (c, -s) (1/2 - s) vanishes at w = 0 exactly, so the decrease identity is proved for the exact flow."""
    data = certificates["angle-cbf-trig-kappa"]
    assert data["V"]["z_e"][0] == 0.5
    checks = _checks(data)
    assert all(ok for _, ok, _ in checks), [c for c in checks if not c[1]]
    assert any(name.startswith("SOS identities rebuilt from V and the flow rebuilt exactly") for name, _, _ in checks)
    flow_line = next(c for c in checks if c[0].startswith("proof.flow is the float form"))
    assert flow_line[0].endswith("(exact)")
    bad = copy.deepcopy(data)
    bad["proof"]["flow"][0]["coefficients"][0] *= 1 + 1e-11
    assert any(name.startswith("proof.flow is the float form") for name in _failed(bad))


COMPOSITE_EXACT = "composite: every piece's flow and half-spaces and the domain box are the float form of the closed " \
    "loop rebuilt exactly"


def test_a_composite_without_an_exact_rest_point_is_compared_per_coefficient(certificates):
    """max(0, p)'s composite at an irrational rest point: the loop is rebuilt exactly at the stored float shift (the
    piece at rest less its constant F(0), proved about the rest point z* by certify.certificate.robust_composite), its
    flows, half-spaces and box compared per coefficient; a 1e-11 edit of a flow or of a half-space (the old 16-point
    comparison allowed 1e-8) fails."""
    data = certificates["cubic-user-kappa-regional"]
    checks = _checks(data)
    names = [name for name, _, _ in checks]
    assert any(name.startswith(COMPOSITE_EXACT) and "offset F(0)" in name for name in names)
    assert not any(name.startswith("composite: every piece's flow and half-spaces") and "sampled" in name
                   for name in names)
    for field in ("flow", "halfspaces"):
        bad = copy.deepcopy(data)
        stored = bad["gamma"]["composite"]["pieces"][0][field][0]["coefficients"]
        i = max(range(len(stored)), key=lambda j: abs(stored[j]))
        stored[i] *= 1 + 1e-11
        line = COMPOSITE_EXACT
        assert any(name.startswith(line) for name in _failed(bad)), field


def test_the_alternation_composite_is_shifted_by_the_exact_rest_point(certificates):
    """z' = z + z^3 + mu (gamma = 1, h = mu on the manifold): the alternation's rest point is an exact non-dyadic
    rational (proof.equilibrium), z + z^3 + mu_e = 0 in Fraction arithmetic here. The composite's loop is shifted by
    that point (not by the float eta_e, which is no exact rest point), so its flows are wholly exact: no line keeps
    the stored flows, and a 1e-11 edit of the piece's flow fails the exact comparison."""
    data = certificates["cubic-designed-alternation"]
    record = data["proof"]["equilibrium"]
    z, mu = Fraction(record["eta"][0]), Fraction(record["mu"])
    assert record["kind"] == "exact" and z + z**3 + mu == 0 and Fraction(data["eta_e"][0]) != z
    checks = _checks(data)
    assert all(ok for _, ok, _ in checks), [c for c in checks if not c[1]]
    names = [name for name, _, _ in checks]
    assert any(name.startswith(COMPOSITE_EXACT) and "the exact equilibrium shift" in name for name in names)
    assert not any("proved for the stored flows" in name or "sampled, 16" in name for name in names)
    bad = copy.deepcopy(data)
    stored = bad["gamma"]["composite"]["pieces"][0]["flow"][1]["coefficients"]
    i = max(range(len(stored)), key=lambda j: abs(stored[j]))
    stored[i] *= 1 + 1e-11
    assert any(name.startswith(COMPOSITE_EXACT) for name in _failed(bad))
