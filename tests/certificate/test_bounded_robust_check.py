"""The bounded full state at a Krawczyk-boxed (irrational) rest point, x0_in_region and the V Gram form, exact.

tests/gamma/problems/sqrt2-bounded.toml: the rest point has b = sqrt 2 (no float), so every claimed grid gamma's
composite and its slack S-procedures are re-proved about the loop's true rest point z* for every z* of its box
(certify/certificate/bounded_nonlinear.py step 4), x0_in_region is decided by interval arithmetic over that box
(certify/certificate/x0_region.py), and V is proved to be its Gram form exactly (certify.certificate.exact_rebuild
.gram_form). Truths by hand in the problem file; the closed loop under the law is integrated here (RK4). Each
tampered file gets its claims derived again, so the proof check, not the claim comparison, must catch it.
"""

from __future__ import annotations

import copy
import math
from fractions import Fraction

import numpy as np
import pytest

from certify.certificate.check import check_certificate
from certify.model.claims import derive_claims
from certify.model.problem import load_problem
from certify.pipeline.run import run_problem
from helpers import TESTS

FILE = TESTS / "gamma" / "problems" / "sqrt2-bounded.toml"
ROBUST = "about the loop's true rest point z* (Krawczyk box)"
X0_LINE = "gamma: x0_in_region decided exactly"
GRAM_LINE = "V (the claims' V, as stored) is its Gram form"


@pytest.fixture(scope="module")
def certificate() -> dict:
    return run_problem(load_problem(FILE), validation=False).certificate.to_json()


def _checks(data: dict) -> list[tuple[str, bool, str]]:
    return check_certificate(data).checks


def _failed(data: dict) -> list[str]:
    return [name for name, ok, _ in _checks(data) if not ok]


def _tampered(data: dict, change) -> dict:
    out = copy.deepcopy(data)
    change(out)
    out["claims"] = derive_claims(out)
    return out


def _rk4(mu_e: float, gamma: float, x0, t_final: float, dt: float = 1e-2):
    """The loop under the law u = gamma (mu_e - x1) (problem file), by RK4: (final state, max |u|, min over the run
    of the domain margins)."""
    def f(x):
        u = gamma * (mu_e - x[0])
        return np.array([u, -x[1] + x[0], 2 - x[2] ** 2]), u

    x, top, margin = np.array(x0, dtype=float), 0.0, math.inf
    for _ in range(int(t_final / dt)):
        k1, u = f(x)
        k2, _ = f(x + dt / 2 * k1)
        k3, _ = f(x + dt / 2 * k2)
        k4, _ = f(x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        top = max(top, abs(u))
        margin = min(margin, x[0], 2 - x[0], x[1] + 1, 1 - x[1], x[2] - 0.5, 3 - x[2])
    return x, top, margin


def test_every_grid_gamma_is_claimed_and_proved_about_the_true_rest_point(certificate):
    assert certificate["proof"]["equilibrium"]["kind"] == "enclosure"
    assert abs(certificate["eta_e"][1] - math.sqrt(2)) < 1e-12
    entry = certificate["input_bounds"]["full_state"]
    claimed = [s for s in entry["steps"] if s["outcome"] == "admissible"]
    assert entry["gamma_interval"] == [entry["grid"][0], entry["grid"][-1]] and len(claimed) == len(entry["grid"])
    claim = next(c for c in certificate["claims"] if c["kind"] == "bounded-full-state")
    assert "centred at the closed loop's one rest point z*" in claim["statement"]
    checks = _checks(certificate)
    assert [name for name, ok, _ in checks if not ok] == []
    robust = [name for name, ok, _ in checks if ROBUST in name]
    composite = [name for name, ok, _ in checks if name.startswith("input bounds, full state at gamma")
                 and "true closed loop about its rest point z*" in name]
    assert len(robust) == len(claimed) == len(composite)
    assert not any("the identities are proved for the stored flows" in name for name, _, _ in checks)


def test_the_law_keeps_u_in_U_and_the_state_in_the_domain_by_rk4(certificate):
    mu_e = float(certificate["mu_e"])
    x0 = [0.06, 0.05, 1.41]
    for step in certificate["input_bounds"]["full_state"]["steps"]:
        x, top, margin = _rk4(mu_e, step["gamma"], x0, t_final=20.0 / min(step["gamma"], 1.0))
        assert top <= 3 and margin > 0
        assert np.allclose(x, [mu_e, mu_e, math.sqrt(2)], atol=1e-6)


def test_x0_in_region_is_decided_over_the_rest_point_box(certificate):
    line = next((ok, detail) for name, ok, detail in _checks(certificate) if name.startswith(X0_LINE))
    assert line[0] and "for every z* in the rest point box" in line[1]
    # by hand: x0's W value is W(z0 - z*); a rho below it puts x0 outside, and the stored True is then refused
    low = float(line[1].split("W(z0 - z*) in [")[1].split(",")[0])

    def shrink(data):
        data["gamma"]["composite"]["rho"] = low / 2
        data["gamma"]["region"]["rho"] = low / 2

    failed = _failed(_tampered(certificate, shrink))
    assert any(name.startswith(X0_LINE) for name in failed)


def test_a_flipped_x0_in_region_fails(certificate):
    def flip(data):
        data["gamma"]["x0_in_region"] = not data["gamma"]["x0_in_region"]

    assert any(name.startswith(X0_LINE) for name in _failed(_tampered(certificate, flip)))


def _first_step(data: dict) -> dict:
    return next(s for s in data["input_bounds"]["full_state"]["steps"] if s["outcome"] == "admissible")


def test_a_tampered_slack_multiplier_fails_the_robust_line(certificate):
    def edit(data):
        block = next(g for g in _first_step(data)["input_proof"]["sos"]["exact"]["grams"] if g["name"] == "slack0_t")
        block["gram"][0][0] = str(-Fraction(block["gram"][0][0]) - 1)

    failed = _failed(_tampered(certificate, edit))
    assert any(ROBUST in name for name in failed)


def test_a_rho_u_above_the_proved_one_fails(certificate):
    def edit(data):
        step = _first_step(data)
        step["rho_u"] = str(Fraction(step["rho_u"]) * 4)

    failed = _failed(_tampered(certificate, edit))
    assert any(ROBUST in name for name in failed)


def test_the_V_gram_form_is_exact_and_a_negative_V_fails(certificate):
    line = next((ok, detail) for name, ok, detail in _checks(certificate) if name.startswith(GRAM_LINE))
    assert line[0] and "PSD by exact LDL'" in line[1]

    def edit(data):
        coefficients = data["V"]["polynomial"]["coefficients"]
        coefficients[0] = -abs(coefficients[0]) - 1.0

    assert any(name.startswith(GRAM_LINE) for name in _failed(_tampered(certificate, edit)))


ZD_ROBUST = "with V centred at the true equilibrium e*"


def test_the_bounded_zero_dynamics_is_proved_about_the_true_equilibrium(certificate):
    # by hand: on the boundary x1 = mu_e, mu = u + x1 = mu_e needs u = 0, inside U everywhere: both slacks are the
    # constant 3, so the bounded set is the region's own {V <= rho}
    entry = certificate["input_bounds"]["zero_dynamics"]
    assert Fraction(entry["rho"]) == Fraction(certificate["region"]["rho"])
    lines = [(name, ok) for name, ok, _ in _checks(certificate) if ZD_ROBUST in name]
    assert len(lines) == 2 and all(ok for _, ok in lines)

    def edit(data):
        block = next(g for g in data["input_bounds"]["zero_dynamics"]["slacks"][0]["sos"]["exact"]["grams"]
                     if g["name"] == "slack_t")
        block["gram"][0][0] = str(-Fraction(block["gram"][0][0]) - 1)

    assert any(ZD_ROBUST in name for name in _failed(_tampered(certificate, edit)))


def _without_composite(data: dict) -> None:
    """The gamma section as certify writes it when no grid gamma's composite is certified (its own claims)."""
    gamma = data["gamma"]
    gamma.update(composite=None, gamma_min=None, x0_in_region=None, bracket=[None, None],
                 region={"kind": "none", "description": "no composite certificate"},
                 clf_cbf_qp={"feasible_on_region": False, "lambda": None,
                             "statement": "no composite certificate, no feasibility claim"})


def test_a_gamma_section_without_composite_is_checked_field_by_field(certificate):
    plain = _tampered(certificate, _without_composite)
    assert _failed(plain) == []
    line = "gamma: without a composite the region is none"
    for edit in (lambda d: d["gamma"].update(gamma_matters=not d["gamma"]["gamma_matters"]),
                 lambda d: d["gamma"]["clf_cbf_qp"].update(feasible_on_region=True),
                 lambda d: d["gamma"].update(profile=[2.0])):
        assert any(name.startswith(line) for name in _failed(_tampered(plain, edit)))
