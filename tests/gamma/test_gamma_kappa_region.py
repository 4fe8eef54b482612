"""Composite gamma_min for a kappa >= 0 proved on a region only (the V <-> kappa alternation's designed kappa).

cubic-designed-alternation: x1' = u, z' = z + z^3 + x1, h = x1. Under the min-phase law at gamma (r = 1,
gamma_ref = 1) the CBF-constrained closed loop is x1' = -gamma x1 + mu, mu = gamma kappa(z), written here and
integrated by our own RK4. The alternation's kappa is a quadratic that is negative on an interval of the
domain z in [-1, 1] (its roots, by numpy), so the composite must prove kappa >= 0 on its own region {W <= 1}.
Truths checked outside certify:

* from x0 = (0.25, -0.6) at the certified gamma_min the RK4 trajectory converges to (kappa(z_e), z_e) with
  mu = gamma kappa(z) >= 0 all along, and the smallest gamma of a grid at which it does so (the simulated
  threshold) is never above the certified gamma_min;
* kappa >= 0 on the e-projection of {W <= 1} (the interval |e| <= sqrt((P^-1)_ee)), by the roots of kappa;
* a kappa negative somewhere in B = {z'Mz <= 1} has no S-procedure certificate (the program is infeasible),
  and tampering with the composite's kappa proof breaks ``certify check``.
"""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import numpy as np
import pytest

from certify.certificate.check import check_certificate
from certify.gamma.composite import _kappa_on_outer_set
from certify.model.problem import load_problem
from certify.sos import Polynomial, SOSProgram

ROOT = Path(__file__).resolve().parents[2]
CUBIC = ROOT / "tests" / "system" / "nonlinear_suite" / "cubic-designed-alternation.toml"
X0 = (0.25, -0.6)


@pytest.fixture(scope="module")
def cubic() -> dict:
    from certify.pipeline.run import run_problem

    return json.loads(run_problem(load_problem(CUBIC), validation=False).certificate.dumps())


def _kappa(data: dict) -> np.poly1d:
    """kappa(z) at gamma_ref = 1 from the certificate's expression (a polynomial in eta1), sampled and fitted."""
    from certify.model.expressions import parse_expression
    import sympy

    eta1 = sympy.Symbol("eta1", real=True)
    expr = parse_expression(data["kappa"]["expression"], {"eta1": eta1}, key="kappa.expression")
    f = sympy.lambdify(eta1, expr, modules="numpy")
    zs = np.linspace(-1.0, 1.0, 9)
    return np.poly1d(np.polyfit(zs, [float(f(z)) for z in zs], 4))


def _converges(kappa: np.poly1d, gamma: float, t_final: float = 20.0, dt: float = 2e-3) -> bool:
    """RK4 of x1' = -gamma x1 + gamma kappa(z), z' = z + z^3 + x1 from x0: bounded, mu >= 0 all along, and at
    rest at the end."""
    def field(x):
        return np.array([-gamma * x[0] + gamma * kappa(x[1]), x[1] + x[1] ** 3 + x[0]])

    x = np.array(X0)
    for _ in range(int(t_final / dt)):
        k1 = field(x)
        k2 = field(x + dt / 2 * k1)
        k3 = field(x + dt / 2 * k2)
        k4 = field(x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if not np.all(np.isfinite(x)) or np.max(np.abs(x)) > 10 or kappa(x[1]) < -1e-12:
            return False
    return float(np.linalg.norm(field(x))) < 1e-6


def test_regional_kappa_gets_a_composite_gamma_min_never_below_the_simulated_threshold(cubic):
    data = cubic
    assert "kappa_nonnegative" in data["proof"]  # the zero-dynamics proof of kappa >= 0 is regional
    kappa = _kappa(data)
    real_roots = sorted(r.real for r in kappa.roots if abs(r.imag) < 1e-12 and -1 <= r.real <= 1)
    assert real_roots, "the alternation's kappa is negative somewhere in the domain (else this test is moot)"
    composite = data["gamma"]["composite"]
    assert composite["kappa_on_region"]["identity"] in {i["name"] for i in composite["sos"]["identities"]}
    gamma_min = float(composite["gamma"])
    assert _converges(kappa, gamma_min)
    grid = [g for g in np.linspace(0.1, gamma_min, 25)]
    threshold = next(g for g in grid if _converges(kappa, g))
    assert threshold <= gamma_min
    report = check_certificate(copy.deepcopy(data))
    assert report.passed, [c for c in report.checks if not c.ok]


def test_kappa_is_nonnegative_on_the_composite_region(cubic):
    composite = cubic["gamma"]["composite"]
    P = np.array(composite["P"], dtype=float)
    half_width = math.sqrt(float(np.linalg.inv(P)[1, 1]))  # max |e| on {W <= 1}
    z_e = cubic["eta_e"][0]
    kappa = _kappa(cubic)
    inside = [r.real for r in kappa.roots if abs(r.imag) < 1e-12 and abs(r.real - z_e) < half_width]
    assert not inside and kappa(z_e) > 0


def test_a_kappa_negative_in_the_outer_set_has_no_certificate():
    names = ("w1", "e1")
    w, e = Polynomial.variables_of(names)
    zMz = w * w + e * e
    for kappa, feasible in ((1.0 - 4.0 * (e * e), False), (1.0 - 0.5 * (e * e) + 0.0 * w, True)):
        prog = SOSProgram(names, name="kappa on B")
        _kappa_on_outer_set(prog, kappa, zMz)
        assert prog.solve().feasible is feasible


def _breaks(data: dict, mutate) -> bool:
    tampered = copy.deepcopy(data)
    mutate(tampered)
    return not check_certificate(tampered).passed


def test_tampered_composite_kappa_proofs_fail_the_check(cubic):
    def gram(d):
        return next(g for g in d["gamma"]["composite"]["sos"]["grams"] if g["name"] == "kappa_t")

    def scale_multiplier(d):
        g = gram(d)
        g["gram"] = (np.array(g["gram"], dtype=float) * 3.0 + 0.1).tolist()

    def scale_exact_multiplier(d):
        g = next(g for g in d["gamma"]["composite"]["sos"]["exact"]["grams"] if g["name"] == "kappa_t")
        g["gram"] = [[str(3 * __import__("fractions").Fraction(v)) for v in row] for row in g["gram"]]

    mutations = {
        "drop the composite's kappa proof": lambda d: d["gamma"]["composite"].pop("kappa_on_region"),
        "rename its identity": lambda d: d["gamma"]["composite"]["kappa_on_region"].update(identity="W >= z'Mz"),
        "float multiplier": scale_multiplier,
        "exact multiplier": scale_exact_multiplier,
        "kappa_ref": lambda d: d["gamma"]["composite"]["kappa_ref"]["coefficients"].__setitem__(
            0, d["gamma"]["composite"]["kappa_ref"]["coefficients"][0] * 1.5),
    }
    survived = [name for name, mutate in mutations.items() if not _breaks(cubic, mutate)]
    assert not survived
