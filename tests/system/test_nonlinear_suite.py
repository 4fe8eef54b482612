"""The nonlinear suite (tests/system/nonlinear_suite/): verdicts against truths established by hand.

Each problem file states its truth in its header; the tests below re-derive it here (closed forms,
sign changes, a small RK4 written in this file), never from certify's simulator, and every
certificate must pass ``certify check``. A mutation of each new proof (kappa >= 0 on the region,
the comparison refutation) must make the check fail.
"""

from __future__ import annotations

import copy
from fractions import Fraction
import json
import math
from pathlib import Path

import numpy as np
import pytest

from certify.certificate.check import check_certificate
from certify.model.problem import load_problem

from helpers import SharedCertificates

SUITE = Path(__file__).resolve().parent / "nonlinear_suite"


@pytest.fixture(scope="module")
def certificates() -> dict[str, dict]:
    """certify_problem(load_problem(SUITE / "<name>.toml")) per name asked, once per session (helpers)."""
    return SharedCertificates(SUITE)


def _rk4(f, y0: float, t_final: float, dt: float = 1e-3) -> list[float]:
    """A plain RK4 of y' = f(y) (our own integrator); stops when |y| > 1e6."""
    ys, y = [y0], y0
    for _ in range(int(t_final / dt)):
        k1 = f(y)
        k2 = f(y + dt / 2 * k1)
        k3 = f(y + dt / 2 * k2)
        k4 = f(y + dt * k3)
        y = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        ys.append(y)
        if abs(y) > 1e6:
            break
    return ys


def _checked(data: dict) -> None:
    report = check_certificate(copy.deepcopy(data))
    assert report.passed, [c for c in report.checks if not c.ok]


def _V_on(data: dict, z: np.ndarray) -> float:
    """V of the certificate at the recast point z (its polynomial in w = z - z_e)."""
    from certify.sos import Polynomial

    return float(Polynomial.from_dict(data["V"]["polynomial"]).evaluate(np.asarray(z) - np.array(data["V"]["z_e"])))


def test_angle_cbf_user_kappa_is_certified_only_where_it_is_nonnegative(certificates):
    """p' = 1/2 - sin p under kappa = 2 sin p - 1/2 (gamma = 1): p_e = pi/6 exactly, kappa(p_e) = 1/2.

    kappa >= 0 iff sin p >= 1/4: the certified region {V <= rho} on the circle must lie in that set,
    and (since V is a quadratic in (sin p, cos p) and rho was bisected) come within a few percent of
    the largest such level, V at p = asin(1/4). From the region's edge our RK4 converges to pi/6 with
    kappa >= 0 all along (p' has the sign of p_e - p on [-pi/2, pi/2]).
    """
    data = certificates["angle-cbf-trig-kappa"]
    _checked(data)
    assert data["verdict"] == "certified" and data["kappa"]["origin"] == "user"
    assert data["condition"] == "positive-feedback"
    assert abs(data["eta_e"][0] - math.pi / 6) < 1e-8 and abs(data["mu_e"] - 0.5) < 1e-8
    rho = data["region"]["rho"]
    p = np.linspace(-1.5, 1.5, 30001)
    inside = np.array([_V_on(data, [math.sin(a), math.cos(a)]) <= rho for a in p])
    assert inside.any() and np.all(np.sin(p[inside]) >= 0.25 - 1e-9)  # region within {kappa >= 0}
    edge = _V_on(data, [0.25, math.sqrt(1 - 0.25**2)])
    assert 0.8 * edge <= rho <= edge
    assert "negative elsewhere in the domain" in data["kappa"]["nonnegative"]
    for start in (p[inside].min(), p[inside].max()):
        run = _rk4(lambda a: 0.5 - math.sin(a), float(start), 20.0)
        assert abs(run[-1] - math.pi / 6) < 1e-6
        assert min(2 * math.sin(a) - 0.5 for a in run) >= -1e-12


def test_cubic_user_kappa_negative_on_most_of_the_domain_is_certified_saturated(certificates):
    """z' = z + z^3 + max(0, -3 z - 1/2): z_e in (-0.26, -0.25) solves z^3 - 2 z - 1/2 = 0 (slope 3 z^2 - 2 < 0).

    By hand: on the off piece (z > -1/6) z' = z + z^3 < 0 while z < 0, and on the on piece z' > 0 between
    the left root z_l in (-1.5, -1) of z^3 - 2 z - 1/2 and z_e: the true basin is (z_l, 0). V = c (z - z_e)^2,
    so the region is |z - z_e| <= sqrt(rho / c): it must lie in (z_l, 0) and reach past z = -1/6 (where
    the unsaturated kappa turns negative, the limit of the regional user-kappa certificate).
    """
    data = certificates["cubic-user-kappa-regional"]
    _checked(data)
    f = lambda z: z**3 - 2 * z - 0.5
    z_e, z_l = data["eta_e"][0], _root(f, -1.5, -1.0)
    assert abs(z_e - _root(f, -0.26, -0.25)) < 1e-9
    assert data["verdict"] == "certified" and data["kappa"]["kind"] == "saturated-polynomial"
    half_width = math.sqrt(data["region"]["rho"] / data["V"]["polynomial"]["coefficients"][0])
    assert z_l < z_e - half_width and z_e + half_width < 0
    assert z_e + half_width > -1 / 6
    closed = lambda z: z + z**3 + max(0.0, -3 * z - 0.5)
    for start in (z_e - half_width, z_e + half_width):
        assert abs(_rk4(closed, start, 40.0)[-1] - z_e) < 1e-6


@pytest.mark.parametrize("name, kind, sense", [("finite-escape", "finite-escape", "global"),
                                               ("no-equilibrium-trig", "no-equilibrium", "unbounded"),
                                               ("downward-drift", "no-equilibrium", "unbounded"),
                                               ("trig-product-drift", "no-equilibrium", "unbounded")])
def test_comparison_refutations(certificates, name, kind, sense):
    """By hand: z' = z^2 + mu >= z^2; z' = 2 + sin z + mu >= 1; -z' = 1 + z^2 + mu (1 + z^2) >= 1;
    z' = 3/2 + sin(2z)/2 + mu (1 + sin^2 z) >= 1."""
    data = certificates[name]
    _checked(data)
    assert data["verdict"] == "refuted" and data["method"] == "comparison-refutation"
    assert data["proof"]["kind"] == kind and data["claims"][0]["sense"] == sense
    constant = data["proof"]["c0"] if kind == "no-equilibrium" else data["proof"]["c2"]
    assert 0.99 <= constant <= 1.0  # the true best constants are 1 in all three cases
    if name == "finite-escape":  # our RK4 under mu = 0 from z0 = 0.5 blows up before t = 1 / z0 = 2
        run = _rk4(lambda z: z * z, 0.5, 2.5)
        assert abs(run[-1]) > 1e6 and len(run) * 1e-3 < 2.0 + 1e-2


def test_a_smaller_proved_kappa_region_breaks_the_check(certificates):
    data = copy.deepcopy(certificates["angle-cbf-trig-kappa"])
    data["proof"]["kappa_nonnegative"]["rho"] = data["region"]["rho"] / 2
    assert not check_certificate(data).passed
    data = copy.deepcopy(certificates["angle-cbf-trig-kappa"])
    del data["proof"]["kappa_nonnegative"]
    assert not check_certificate(data).passed
    data = copy.deepcopy(certificates["angle-cbf-trig-kappa"])
    kappa = data["proof"]["kappa_nonnegative"]["polynomial"]
    kappa["coefficients"] = [c + 0.5 for c in kappa["coefficients"]]  # a larger kappa than the certificate's
    assert not check_certificate(data).passed


def test_a_tampered_comparison_breaks_the_check(certificates):
    data = copy.deepcopy(certificates["no-equilibrium-trig"])
    data["proof"]["c0"] = 1.5  # 2 + sin z >= 1.5 is false at z = -pi/2
    assert not check_certificate(data).passed
    data = copy.deepcopy(certificates["finite-escape"])
    data["proof"]["sign"] = -1
    assert not check_certificate(data).passed


def _root(f, low: float, high: float) -> float:
    """Bisection (our own) for a sign change of f on [low, high]."""
    assert f(low) * f(high) < 0
    for _ in range(200):
        middle = (low + high) / 2
        low, high = (middle, high) if f(low) * f(middle) > 0 else (low, middle)
    return (low + high) / 2


def test_exp_term_is_certified_globally_with_the_exact_slope(certificates):
    """z' = 2 - z - e^z + mu_e: secant slope <= -1 exactly (e^z increasing), so the rate is 1, alpha4 = 2."""
    data = certificates["exp-slope"]
    _checked(data)
    assert data["verdict"] == "certified" and data["method"] == "sector-fixed-input"
    assert data["region"]["kind"] == "global" and data["condition"] == "fixed-input"
    mu_e = data["mu_e"]
    f = lambda z: 2 - z - math.exp(z) + mu_e
    assert abs(data["eta_e"][0] - _root(f, -10, 10)) < 1e-9
    assert data["proof"]["rate"] == 1.0 and data["constants"]["alpha4"] == 2.0
    for start in (-8.0, 6.0):
        run = _rk4(f, start, 30.0)
        assert abs(run[-1] - data["eta_e"][0]) < 1e-6


def test_shifted_sine_is_certified_globally_with_a_sound_and_tight_rate(certificates):
    """z' = -z + sin(z - 1) + mu_e: rate = 1 - sup_d (sin(u_e + d) - sin u_e) / d, u_e = z_e - 1.

    The sup is computed here on a dense grid over |d| <= 400 (beyond, the secant is below 2/400):
    the certified rate must be below 1 - sup (sound) and within 0.01 of it (the enclosures are tight).
    """
    data = certificates["shifted-sine"]
    _checked(data)
    assert data["verdict"] == "certified" and data["region"]["kind"] == "global"
    mu_e = data["mu_e"]
    f = lambda z: -z + math.sin(z - 1) + mu_e
    z_e = _root(f, -10, 10)
    assert abs(data["eta_e"][0] - z_e) < 1e-9
    d = np.linspace(-400, 400, 8_000_001)
    d = d[d != 0]
    sup = float(np.max((np.sin(z_e - 1 + d) - np.sin(z_e - 1)) / d))
    rate = data["proof"]["rate"]
    assert rate <= 1 - sup and rate >= 1 - sup - 0.01
    for start in (-20.0, 20.0):
        run = _rk4(f, start, 60.0)
        assert abs(run[-1] - z_e) < 1e-6


def test_two_stable_equilibria_get_no_global_certificate(certificates):
    """z' = -z/2 + 2 sin z + mu: two attractors for every small mu (header), so nothing global may be claimed."""
    data = certificates["sine-two-equilibria"]
    _checked(data)
    f = lambda z: -z / 2 + 2 * math.sin(z)
    left, right = _root(f, -3.0, -2.0), _root(f, 2.0, 3.0)
    assert -0.5 + 2 * math.cos(left) < 0 and -0.5 + 2 * math.cos(right) < 0
    assert not (data["verdict"] == "certified" and (data["region"] or {}).get("kind") == "global")


def test_a_tampered_sector_certificate_breaks_the_check(certificates):
    data = copy.deepcopy(certificates["shifted-sine"])
    data["proof"]["rate"] = 0.9  # more than the secant bound allows
    data["constants"]["alpha4"] = 1.8
    assert not check_certificate(data).passed
    data = copy.deepcopy(certificates["exp-slope"])
    data["mu_e"] = data["mu_e"] + 0.1  # eta_e is no longer the equilibrium
    data["kappa"]["mu_e"] = data["mu_e"]
    assert not check_certificate(data).passed


def _rk4_vector(f, y0, t_final: float, dt: float = 1e-3) -> np.ndarray:
    y = np.array(y0, dtype=float)
    for _ in range(int(t_final / dt)):
        k1 = f(y)
        k2 = f(y + dt / 2 * k1)
        k3 = f(y + dt / 2 * k2)
        k4 = f(y + dt * k3)
        y = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return y


@pytest.mark.parametrize("name, growth", [("unstable-focus", 1.0), ("cubic-repeller", (math.sqrt(5) - 1) / 2)])
def test_unstable_equilibria_untouched_by_mu_are_refuted_locally(certificates, name, growth):
    """Only equilibrium (0, 0) (by hand, in the headers): eigenvalues 1 +- i, or (-1 +- sqrt 5) / 2."""
    data = certificates[name]
    _checked(data)
    assert data["verdict"] == "refuted" and data["method"] == "unstable-equilibria-refutation"
    assert data["claims"][0]["sense"] == "local"
    (equilibrium,) = data["proof"]["equilibria"]
    assert np.allclose(equilibrium["eta"], [0.0, 0.0]) and abs(equilibrium["growth"] - growth) < 1e-9
    if name == "unstable-focus":  # our RK4: from inside and outside, the radius goes to 1 (a cycle, not a point)
        f = lambda y: np.array([y[1] + y[0] * (1 - y @ y), -y[0] + y[1] * (1 - y @ y)])
        for start in ([0.1, 0.0], [1.9, 0.0]):
            assert abs(np.linalg.norm(_rk4_vector(f, start, 20.0)) - 1.0) < 1e-6


def test_a_tampered_unstable_equilibria_refutation_breaks_the_check(certificates):
    data = copy.deepcopy(certificates["cubic-repeller"])
    data["proof"]["equilibria"][0]["eta"] = [0.5, 0.25]
    assert not check_certificate(data).passed


def test_two_real_and_two_complex_equilibria_are_all_accounted_for(certificates):
    """parabola-repeller (header): real equilibria (+-1, 1), complex (+-i sqrt 2, -2); saddle +-sqrt 6 and 2 +- i sqrt 2."""
    data = certificates["parabola-repeller"]
    _checked(data)
    assert data["verdict"] == "refuted" and data["method"] == "unstable-equilibria-refutation"
    assert data["proof"]["real_roots"] == {"real": 2, "complex": 4, "method": "hermite", "dimension": 4}
    growth = {tuple(e["eta"]): e["growth"] for e in data["proof"]["equilibria"]}
    assert set(growth) == {(-1.0, 1.0), (1.0, 1.0)}
    assert abs(growth[(1.0, 1.0)] - math.sqrt(6)) < 1e-9 and abs(growth[(-1.0, 1.0)] - 2.0) < 1e-9
    f = lambda y: np.array([y[1] - y[0] ** 2, y[0] ** 2 + y[1] ** 2 - 2])  # our RK4: along the saddle's unstable
    start = np.array([1.0, 1.0]) + 1e-3 * np.array([1.0, 2 + math.sqrt(6)])  # eigenvector (1, 2 + sqrt 6), it leaves
    assert np.linalg.norm(_rk4_vector(f, start, 2.0) - np.array([1.0, 1.0])) > 0.1
    dropped = copy.deepcopy(data)
    del dropped["proof"]["equilibria"][0]  # one real equilibrium left without its box
    report = check_certificate(dropped)
    assert not report.passed and any("counted exactly" in name for name, ok, _ in report.checks if not ok)


def test_saturated_user_kappa_is_certified_on_a_region_that_crosses_its_zero_set(certificates):
    """eta1' = eta1/5 + eta2 + mu/25, eta2' = -eta1 - eta1^3/10 + eta2/5 under mu = max(0, 2 - 20 eta1 + 4 eta2).

    By hand: the Jacobian under any constant mu has trace 2/5 > 0, so a feedback is needed. The
    certificate must contain states where p < 0 (the saturated piece is used), and from the region's
    boundary our RK4 of the true saturated closed loop converges to eta_e with V decreasing.
    """
    from certify.sos import Polynomial

    data = certificates["spiral-saturated"]
    _checked(data)
    assert data["verdict"] == "certified" and data["kappa"]["kind"] == "saturated-polynomial"
    assert "user_kappa_refused" in data["kappa"] and "max(0, kappa)" in data["kappa"]["user_kappa_refused"]
    p = lambda e: 2 - 20 * e[0] + 4 * e[1]
    f = lambda e: np.array([e[0] / 5 + e[1] + max(0.0, p(e)) / 25, -e[0] - e[0] ** 3 / 10 + e[1] / 5])
    eta_e = np.array(data["eta_e"])
    assert np.abs(f(eta_e)).max() < 1e-9 and p(eta_e) > 0
    V = Polynomial.from_dict(data["V"]["polynomial"])
    rho = data["region"]["rho"]
    boundary = []
    for angle in np.linspace(0, 2 * np.pi, 24, endpoint=False):
        d = np.array([math.cos(angle), math.sin(angle)])
        boundary.append(eta_e + d * math.sqrt(rho / float(V.evaluate(d))))
    assert min(p(e) for e in boundary) < 0 < max(p(e) for e in boundary)
    for start in boundary[::4]:
        end = _rk4_vector(f, start, 60.0)
        assert np.linalg.norm(end - eta_e) < 1e-6
        midway = _rk4_vector(f, start, 0.5)
        assert float(V.evaluate(midway - eta_e)) < rho


def test_a_tampered_saturated_certificate_breaks_the_check(certificates):
    data = copy.deepcopy(certificates["spiral-saturated"])
    data["region"]["rho"] *= 2  # the region-of-attraction identity holds for the stored rho only
    assert not check_certificate(data).passed
    data = copy.deepcopy(certificates["spiral-saturated"])
    data["proof"]["flow_off"] = data["proof"]["flow_on"]  # the off piece must be the system under mu = 0
    assert not check_certificate(data).passed


def test_scaled_shifted_sine_contraction_is_certified_globally(certificates):
    """z' = -2 z + sin(3z/2 + 3/10) + mu_e: secant of the sine term in (-3/2, 3/2), so rate in [1/2, 2 - sup]."""
    data = certificates["sine-scaled-contraction"]
    _checked(data)
    assert data["verdict"] == "certified" and data["region"]["kind"] == "global"
    mu_e = data["mu_e"]
    f = lambda z: -2 * z + math.sin(1.5 * z + 0.3) + mu_e
    z_e = _root(f, -10, 10)
    assert abs(data["eta_e"][0] - z_e) < 1e-9
    d = np.linspace(-400, 400, 8_000_001)
    d = d[d != 0]
    sup = float(np.max((np.sin(1.5 * (z_e + d) + 0.3) - np.sin(1.5 * z_e + 0.3)) / d))
    assert 0.5 - 1e-6 <= data["proof"]["rate"] <= 2 - sup


@pytest.mark.parametrize("name", ["shifted-sine", "sine-scaled-contraction", "exp-slope"])
def test_a_sector_rate_one_ulp_above_the_proved_one_fails_the_check(name, certificates):
    """The stored rate is an outward-rounded interval bound with no slack: one float step up is not proved."""
    data = copy.deepcopy(certificates[name])
    _checked(data)
    data["proof"]["rate"] = math.nextafter(data["proof"]["rate"], math.inf)
    failed = [check for check, ok, _ in check_certificate(data).checks if not ok]
    assert any("interval bound" in check for check in failed), failed


def test_two_inputs_trig_free_direction_is_designed_exactly(certificates):
    """v' = sin(y) + u2 - u1/2 (written here): the stored equality, solved for u2, gives v' = -y - 1.732 v."""
    import sympy

    from certify.model.expressions import parse_expression

    data = certificates["two-input-trig-design"]
    assert data["verdict"] == "certified" and data["method"] == "lmi-designed-policy"
    names = {n: sympy.Symbol(n) for n in ("p", "y", "v", "u1", "u2")}
    y, v, u1, u2 = (names[n] for n in ("y", "v", "u1", "u2"))
    equality = parse_expression(data["zero_dynamics"]["design"]["equalities"][0], names, key="test")
    v_dot = (sympy.sin(y) + u2 - u1 / 2).subs(u2, sympy.solve(equality, u2)[0])
    assert sympy.simplify(v_dot - (-y - sympy.Rational(433, 250) * v)) == 0
    assert sympy.Rational(433, 250) == pytest.approx(math.sqrt(3), abs=1e-3)  # LQR of the double integrator
    # the barrier row [1, cos y] and the v' row [-1/2, 1]: determinant 1 + cos(y)/2 >= 1/2, never singular
    assert min(1 + math.cos(t) / 2 for t in np.linspace(-10, 10, 2001)) >= 0.5
    _checked(data)


def test_two_inputs_with_a_nonlinear_unactuated_row_get_no_design(certificates):
    data = certificates["two-input-unactuated-nonlinear"]
    assert data["verdict"] == "inconclusive" and data["condition"] == "closed-loop"
    assert "not actuated and not linear in eta" in data["reason"]
    _checked(data)


def test_one_sided_cartpole_is_minimum_phase_and_never_refuted(certificates):
    """eta1' = (-4 eta1 + eta2)/cos(eta2), eta2' = -sin(eta2) (by hand, file header) converge from the domain's
    corners (an RK4 written here); certify must not refute, and its two former blockers are gone (no eta
    bounds without an equilibrium anchor; the 330 x 330 denominator program)."""
    def field(z):
        return np.array([(-4 * z[0] + z[1]) / math.cos(z[1]), -math.sin(z[1])])

    for start in ([5.0, 1.2], [-5.0, 1.2], [5.0, -1.2], [-5.0, -1.2]):
        z, dt = np.array(start), 1e-3
        for _ in range(20000):
            k1 = field(z)
            k2 = field(z + dt / 2 * k1)
            k3 = field(z + dt / 2 * k2)
            k4 = field(z + dt * k3)
            z = z + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            assert abs(z[1]) <= 1.2 and abs(z[0]) <= 5.0 + 1e-9
        assert np.max(np.abs(z)) < 1e-6
    data = certificates["cartpole-one-sided-angle"]
    assert data["verdict"] != "refuted"
    assert "give [domain] bounds" not in data["reason"] and "too large" not in data["reason"]
    _checked(data)


def test_two_inputs_designed_policy_gets_a_global_composite_checked_against_an_rk4():
    """The full closed loop under mu = 0 and the designed equality (written here): the barrier row
    u1 + cos(y) u2 = -gamma p and -u1/2 + u2 = v' - sin(y) with v' = -y - 1.732 v, solved for u at each step
    (determinant 1 + cos(y)/2 >= 1/2); p -> 0 and (y, v) -> 0 from a far state, as the composite claims."""
    from certify.pipeline.run import run_problem

    outcome = run_problem(load_problem(SUITE / "two-input-trig-design.toml"), validation=False)
    data = json.loads(outcome.certificate.dumps())
    full = [c for c in data["claims"] if c["kind"] == "full-state"]
    assert len(full) == 1 and full[0]["region"]["kind"] == "global"
    _checked(data)
    gamma = float(data["gamma"]["composite"]["gamma"])
    k2 = 433 / 250

    def field(x):
        p, y, v = x
        v_dot = -y - k2 * v
        u1, u2 = np.linalg.solve([[1.0, math.cos(y)], [-0.5, 1.0]], [-gamma * p, v_dot - math.sin(y)])
        return np.array([u1 + math.cos(y) * u2, v, math.sin(y) + u2 - u1 / 2])

    x, dt = np.array([3.0, 2.0, -1.0]), 1e-3
    for _ in range(60000):
        k1 = field(x)
        k2_ = field(x + dt / 2 * k1)
        k3 = field(x + dt / 2 * k2_)
        k4 = field(x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2_ + 2 * k3 + k4)
        assert np.max(np.abs(x)) < 10
    assert np.max(np.abs(x)) < 1e-4


BOXED = {  # name: (b' of the internal b, its one equilibrium in the domain, by hand: sqrt 2; Cardano's real root)
    "sqrt2-internal": (lambda b: 2 - b**2, math.sqrt(2), (-1, 1), (0.5, 3)),
    "cardano-internal": (lambda b: 1 - b - b**3, math.cbrt(0.5 + math.sqrt(31 / 108)) - math.cbrt(math.sqrt(31 / 108) - 0.5),
                         (-1, 1), (-1, 2)),
}


@pytest.mark.parametrize("name", sorted(BOXED))
def test_an_irrational_equilibrium_is_certified_about_the_true_point_in_its_box(certificates, name):
    """a' = -a + mu_e, b' = drift(b) (header): e* = (mu_e, b*) with b* irrational. The certificate carries a Krawczyk
    box holding e*; V centred at e* (the robust claim) decreases along the hand vector field, dV/deta . q <= -eps
    |eta - e*|^2, on the domain inside {V <= rho}, and our RK4 takes b from both ends of the domain to b*."""
    from certify.analysis.enclosure import Enclosure
    from certify.sos import Polynomial

    drift, b_star, a_range, b_range = BOXED[name]
    data = certificates[name]
    assert data["verdict"] == "certified" and data["method"] == "sos-fixed-input"
    record = data["proof"]["equilibrium"]
    assert record["kind"] == "enclosure"
    box = Enclosure.from_dict(record["enclosure"])
    mu_e = float(data["mu_e"])
    assert box.contains([mu_e, b_star]) and float(box.radius) < 1e-12
    report = check_certificate(copy.deepcopy(data))
    assert report.passed, [c for c in report.checks if not c.ok]
    assert any("about the true equilibrium e*" in n and ok for n, ok, _ in report.checks)
    assert not any("sampled" in n for n, _, _ in report.checks if "flow" in n)
    V = Polynomial.from_dict(data["V"]["polynomial"])
    grad = V.gradient()
    a, b = np.meshgrid(np.linspace(*a_range, 81), np.linspace(*b_range, 81))
    eta = np.stack([a.ravel(), b.ravel()], axis=1)
    u = eta - np.array([mu_e, b_star])
    inside = (V.evaluate(u) <= data["region"]["rho"]) & (np.linalg.norm(u, axis=1) > 1e-3)
    assert inside.sum() > 100
    q = np.stack([-eta[:, 0] + mu_e, drift(eta[:, 1])], axis=1)[inside]
    V_dot = sum(g.evaluate(u[inside]) * q[:, i] for i, g in enumerate(grad))
    assert np.all(V_dot <= -float(data["proof"]["epsilon"]) * np.sum(u[inside] ** 2, axis=1) + 1e-12)
    for start in b_range:
        assert abs(_rk4(drift, float(start), 20.0)[-1] - b_star) < 1e-9


TWO_STATE = {  # the flows of the three files' headers, written here, with the hand rate bounds (low, high)
    "two-state-shifted-sine": (lambda z, mu: np.array([-z[0] + z[1], -z[0] - 2 * z[1] + math.sin(z[0] - 1) + mu]),
                               1.0, 3.0),
    "two-state-exp-damping": (lambda z, mu: np.array([-z[0] + z[1], -z[0] - z[1] - (math.exp(z[1]) - 1) + mu]),
                              2.0 * 0.99, 2.0),
    "two-state-trig-exp": (lambda z, mu: np.array([-2 * z[0] + z[1] + math.cos(z[0] - z[1]) / 2,
                                                   -z[0] - 2 * z[1] - math.cos(z[0] - z[1]) / 2 + math.exp(-z[1]) - 1
                                                   + mu]), 2.0, 4.0),
}


def _newton(f, z0: np.ndarray) -> np.ndarray:
    """A zero of f near z0 by Newton's method with a finite-difference Jacobian (our own)."""
    z = np.array(z0, dtype=float)
    for _ in range(50):
        J = np.column_stack([(f(z + 1e-7 * e) - f(z - 1e-7 * e)) / 2e-7 for e in np.eye(len(z))])
        z = z - np.linalg.solve(J, f(z))
    assert np.abs(f(z)).max() < 1e-12
    return z


@pytest.mark.parametrize("name", sorted(TWO_STATE))
def test_two_internal_states_with_sin_or_exp_are_certified_globally(certificates, name):
    """The circle-criterion certificate (V = w'Pw, w = eta - e*) against the headers' hand truths.

    The equilibrium (Newton, here) lies in the stored Krawczyk box; the certified rate eps / alpha2 lies between the
    hand V = |w|^2's rate and the bound no global quadratic V can beat (the flow where the secants vanish); our RK4
    converges to e* from far states, with the stored V decreasing along every step; and V' <= -eps |w|^2 holds at
    random states of the true flow.
    """
    data = certificates[name]
    _checked(data)
    assert data["verdict"] == "certified" and data["method"] == "sector-fixed-input"
    assert data["region"]["kind"] == "global" and data["proof"]["kind"] == "circle-criterion-lmi"
    flow, low, high = TWO_STATE[name]
    mu_e = data["mu_e"]
    f = lambda z: flow(z, mu_e)
    e_star = _newton(f, np.array(data["eta_e"]))
    box = data["proof"]["equilibrium"]["enclosure"]
    radius = float(Fraction(box["radius"]))
    assert all(abs(float(Fraction(m)) - e) <= radius + 1e-15 for m, e in zip(box["midpoint"], e_star))
    P = np.array([[float(Fraction(v)) for v in row] for row in data["proof"]["P"]])
    eps = float(Fraction(data["proof"]["epsilon"]))
    rate = eps / float(np.linalg.eigvalsh(P).max())
    assert low <= rate <= high
    V = lambda z: float((z - e_star) @ P @ (z - e_star))
    rng = np.random.default_rng(7)
    for z in rng.uniform(-6, 6, size=(400, 2)) + e_star:
        assert 2 * (z - e_star) @ P @ f(z) <= -eps * float((z - e_star) @ (z - e_star)) + 1e-9
    for start in ([5.0, 4.0], [-6.0, -5.0], [6.0, -6.0], [-4.0, 3.0]):
        y, dt, last = np.array(start), 1e-3, math.inf
        for _ in range(20000):
            k1 = f(y)
            k2 = f(y + dt / 2 * k1)
            k3 = f(y + dt / 2 * k2)
            k4 = f(y + dt * k3)
            y = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            assert V(y) <= last * (1 + 1e-12) + 1e-18
            last = V(y)
        assert np.linalg.norm(y - e_star) < 1e-6


@pytest.mark.parametrize("edit", ["P", "tau", "epsilon", "lower", "B", "alpha2", "box"])
def test_a_tampered_circle_criterion_certificate_breaks_the_check(certificates, edit):
    """One number changed in the stored proof: the exact re-proof (or the recomputed sectors, or Krawczyk) fails."""
    data = copy.deepcopy(certificates["two-state-trig-exp"])
    proof = data["proof"]
    if edit == "P":
        proof["P"][0][1] = str(Fraction(proof["P"][0][1]) + Fraction(1, 10))
        proof["P"][1][0] = proof["P"][0][1]
    elif edit == "tau":
        proof["tau"][0] = str(Fraction(proof["tau"][0]) * 2)
    elif edit == "epsilon":
        proof["epsilon"] = str(Fraction(proof["epsilon"]) * 2)
    elif edit == "lower":
        proof["sectors"][0]["lower"] = -0.5  # a tighter sector than the enclosure proves
    elif edit == "B":
        proof["sectors"][0]["B"][0] = "1/4"
    elif edit == "alpha2":
        proof["alpha2"] = str(Fraction(proof["alpha2"]) / 2)
    else:
        proof["equilibrium"]["enclosure"]["midpoint"][0] = str(Fraction(proof["equilibrium"]["enclosure"]["midpoint"][0])
                                                               + Fraction(1, 1000))
    assert not check_certificate(data).passed
