"""Controllers: the sympy -> casadi lowering and each law against the paper's formulas."""

import math

import casadi
import numpy as np
import pytest
import sympy

from certify.errors import ProblemError
from certify.analysis.casadi_lowering import to_casadi
from certify.analysis.reference import lqr_gain
from certify.validation.filters import build_controller, compile_system, gamma_profile
from certify.model.problem import load_problem

PROBLEMS = "problems"


@pytest.fixture(scope="module")
def siso():
    return load_problem(f"{PROBLEMS}/linear-siso-nonminphase.toml")


@pytest.fixture(scope="module")
def cartpole():
    return load_problem(f"{PROBLEMS}/cartpole-drag.toml")


def test_to_casadi_matches_sympy_numerically():
    x, y = sympy.symbols("x y", real=True)
    exprs = [
        x**2 * sympy.sin(y) / (1 + sympy.cos(x) ** 2), sympy.sqrt(1 + x**2) - sympy.exp(-y), x ** -3 + sympy.Abs(y) ** 2.5,
        sympy.atan2(y, x) + sympy.asin(sympy.tanh(x)) + sympy.acos(sympy.tanh(y)), sympy.Abs(x) * sympy.sign(y),
        sympy.Max(sympy.Min(x, y, 0.3), -0.2) + sympy.pi * sympy.E, sympy.log(2 + x**2) + sympy.cosh(y) - sympy.sinh(x),
        sympy.Piecewise((x, x > 0), (y, True)), sympy.atan(x) * sympy.tan(y / 3),
    ]
    X, Y = casadi.SX.sym("x"), casadi.SX.sym("y")
    rng = np.random.default_rng(1)
    for expr in exprs:
        f = casadi.Function("f", [X, Y], [to_casadi(expr, {x: X, y: Y})])
        g = sympy.lambdify([x, y], expr, modules="numpy")
        for a, b in rng.uniform(0.1, 2.0, size=(5, 2)) * rng.choice([-1, 1], size=(5, 2)):
            want = float(g(a, b))
            if math.isfinite(want):
                assert float(f(a, b)) == pytest.approx(want, rel=1e-12, abs=1e-12), expr


def test_to_casadi_rejects_unknown_nodes():
    x = sympy.Symbol("x", real=True)
    with pytest.raises(ProblemError, match="cannot compile"):
        to_casadi(sympy.gamma(x), {x: casadi.SX.sym("x")})
    with pytest.raises(ProblemError, match="not a state"):
        to_casadi(x + sympy.Symbol("z"), {x: casadi.SX.sym("x")})


def test_lqr_gain_is_the_riccati_solution(siso):
    K = lqr_gain(siso)
    assert K.shape == (1, 3)
    assert K[0] == pytest.approx([6.29671863, 4.46087825, 3.15299876], abs=1e-7)


def test_closed_form_filter_is_the_papers_max_formula(siso):
    """eq. single-input-ex-cbf-policy: u = max(-(g1 + g2) x2 - g1 g2 x1, pi_ref(x))."""
    ref = build_controller(siso, "reference")
    cbf = build_controller(siso, "filter")
    assert cbf.closed_form
    rng = np.random.default_rng(0)
    for x in rng.normal(0, 3, size=(50, 3)):
        want = max(-5 * x[1] - 6 * x[0], ref(x)[0])
        assert cbf(x)[0] == pytest.approx(want, abs=1e-12)
        assert float(cbf.law(x)) == pytest.approx(want, abs=1e-12)


def test_minphase_law_sets_mu_to_kappa(cartpole):
    for gamma in (2.0, 10.0):
        control = build_controller(cartpole, "minphase", gamma=gamma)
        system = control.system
        b, smax = 4.0, math.sin(math.pi / 3)
        rng = np.random.default_rng(2)
        for s, theta, sdot, thetadot in rng.uniform([-1, 0.2, -1, -1], [1, 1.0, 1, 1], size=(20, 4)):
            x = np.array([s, theta, sdot, thetadot])
            u = control(x)
            eta2 = sdot * math.cos(theta) - thetadot + b * s
            theta_d = math.asin(max(min(eta2, smax), -smax))
            kappa = gamma**2 * (math.cos(theta_d) - 0.5)  # eq. cart-pole-min-phase-design
            assert float(system.mu(x, u)) == pytest.approx(kappa, abs=1e-9)


def test_baseline_saturates_the_barrier_constraint(cartpole):
    control = build_controller(cartpole, "baseline")
    for x in ([0.1, 0.5, 0.2, -0.3], [0.0, -0.7, 1.0, 0.5]):
        assert float(control.system.mu(x, control(np.array(x)))) == pytest.approx(0.0, abs=1e-9)


def test_qp_filter_with_equality_is_the_min_norm_solution():
    problem = load_problem(f"{PROBLEMS}/linear-mimo.toml")
    control = build_controller(problem, "filter")
    plain = build_controller(problem, "plain")
    assert not control.closed_form and plain.closed_form
    ref = build_controller(problem, "reference")
    rng = np.random.default_rng(3)
    for x in rng.normal(0, 2, size=(20, 3)):
        u = control(x)
        # KKT of min |u - r|^2 s.t. mu = u1 + 6x1 + 5x2 >= 0 and 0.5 u1 + u2 + 3x1 + 2.5x2 + 2x3 = 0
        r = ref(x)
        e = np.array([0.5, 1.0])
        c = 3 * x[0] + 2.5 * x[1] + 2 * x[2]
        free = r - e * (e @ r + c) / (e @ e)
        if free[0] + 6 * x[0] + 5 * x[1] >= 0:
            want = free
        else:  # both active
            want = np.array([-6 * x[0] - 5 * x[1], 0.0])
            want[1] = -c - 0.5 * want[0]
        assert u == pytest.approx(want, abs=1e-6)
        assert 0.5 * u[0] + u[1] + c == pytest.approx(0, abs=1e-7)
        assert u[0] + 6 * x[0] + 5 * x[1] >= -1e-7


def test_gamma_scales_the_profile(siso, cartpole):
    nf = compile_system(siso).nf
    assert [float(g) for g in gamma_profile(nf, 5.0)] == [5.0, 7.5]
    system = compile_system(cartpole, 2.0)
    assert [float(g) for g in system.gamma] == [2.0, 2.0]
    assert [float(k) for k in system.k] == [4.0, 4.0]
    assert system.Gamma == pytest.approx((0.25, 0.5))


def test_controller_errors(siso):
    with pytest.raises(ProblemError, match="kappa"):
        build_controller(siso, "minphase")
    with pytest.raises(ProblemError, match="CLF"):
        build_controller(siso, "clf-cbf-qp")
    with pytest.raises(ProblemError, match="unknown controller"):
        build_controller(siso, "nope")
    with pytest.raises(ProblemError, match="positive"):
        build_controller(siso, "filter", gamma=-1.0)
