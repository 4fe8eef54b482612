"""Normal form: the paper's numbers (Sections II, III-B, V, VI) and properties of the derivation."""

import sympy
import pytest

from certify.analysis.normal_form import cascade, gamma_from_k, k_from_gamma, normal_form
from certify.analysis.zero_dynamics import MU, zero_dynamics

from helpers import bundled, same, symbols, variant


@pytest.mark.parametrize("a", [-1, 1])
def test_linear_siso_paper_coordinates(a):
    """Paper eq. single-input-example-zero: eta = x3, eta' = a eta + [1 1] phi, zero dyn a eta + mu/2."""
    name = "linear-siso-minphase" if a == -1 else "linear-siso-nonminphase"
    nf = normal_form(variant(name, internal={"style": "plain"}))
    s = symbols(nf.problem)
    x1, x2, x3 = s["x1"], s["x2"], s["x3"]
    assert nf.relative_degree == 2
    assert nf.xi == (x1, x2)
    assert same(nf.phi[0], x1) and same(nf.phi[1], 2 * x1 + x2)
    assert nf.cascade.A_gamma == sympy.Matrix([[-2, 1], [0, -3]])
    assert nf.cascade.Gamma == sympy.Matrix([sympy.Rational(1, 6), sympy.Rational(1, 3)])
    assert nf.cascade.T == sympy.Matrix([[1, 0], [2, 1]])
    assert nf.eta == (x3,) and nf.eta_style == "plain"
    assert nf.linear.A_eta == sympy.Matrix([[a]])
    assert nf.linear.B_eta == sympy.Matrix([[1, 1]])
    zd = zero_dynamics(nf)
    eta1 = nf.eta_symbols[0]
    assert same(zd.q[0], a * eta1 + MU / 2)
    assert not nf.internal_sees_only_h


@pytest.mark.parametrize("a", [-1, 1])
def test_linear_siso_h_only_coordinates(a):
    """eta~ = x3 - x1: eta~' = a eta~ + (a + 3) x1, zero dynamics a eta~ + (a + 3) mu / 6."""
    name = "linear-siso-minphase" if a == -1 else "linear-siso-nonminphase"
    nf = normal_form(bundled(name))
    s = symbols(nf.problem)
    eta1, phi1 = nf.eta_symbols[0], nf.phi_symbols[0]
    assert nf.eta_style == "h-only" and same(nf.eta[0], s["x3"] - s["x1"])
    assert same(nf.internal[0], a * eta1 + (a + 3) * phi1)
    assert nf.internal_sees_only_h
    assert same(zero_dynamics(nf).q[0], a * eta1 + (a + 3) * MU / 6)


def test_both_coordinates_give_the_same_equilibrium():
    """a = -1, mu_e = 7.5: x3 = 3.75 in either coordinate (paper Section V-A results)."""
    mu_e = sympy.Rational(15, 2)
    for style in ("plain", "h-only"):
        nf = normal_form(variant("linear-siso-minphase", internal={"style": style}))
        zd = zero_dynamics(nf)
        eta1 = nf.eta_symbols[0]
        eta_e = sympy.solve(zd.q[0].subs(MU, mu_e), eta1)[0]
        x1_e = mu_e * nf.cascade.Gamma[0]  # phi1 = h = x1 on the manifold
        x = symbols(nf.problem)
        x3_e = sympy.solve(nf.eta[0].subs({x["x1"]: x1_e, x["x2"]: 0}) - eta_e, x["x3"])[0]
        assert x3_e == sympy.Rational(15, 4), style


def test_cascade_matrices_general():
    """A_gamma = T A_k T^-1 is bidiagonal with -gamma_i, Gamma = -A_gamma^-1 B (eq. def-Gamma)."""
    g = [sympy.Integer(2), sympy.Integer(5), sympy.Integer(7)]
    c = cascade(g)
    assert c.k == (70, 59, 14)
    assert c.A_gamma == sympy.Matrix([[-2, 1, 0], [0, -5, 1], [0, 0, -7]])
    assert list(c.Gamma) == [sympy.Rational(1, 70), sympy.Rational(1, 35), sympy.Rational(1, 7)]
    assert (c.A_gamma * c.Gamma + c.B) == sympy.zeros(3, 1)
    assert gamma_from_k(c.k) == (2, 5, 7)
    assert k_from_gamma([10, 10]) == (100, 20)


def test_cartpole_drag():
    nf = normal_form(bundled("cartpole-drag"))
    p = nf.problem
    s, theta, sdot, thetadot = p.states
    u = p.inputs[0]
    b = p.parameters["b"]
    assert nf.relative_degree == 2
    assert same(nf.xi[1], -thetadot * sympy.sin(theta))
    gamma = 10
    thetaddot = (-thetadot**2 * sympy.cos(theta) * sympy.sin(theta) + 2 * sympy.sin(theta)
                 + sympy.cos(theta) * u) / (1 + sympy.sin(theta) ** 2)
    mu_paper = (-thetaddot * sympy.sin(theta) - thetadot**2 * sympy.cos(theta)
                - 2 * gamma * thetadot * sympy.sin(theta) + gamma**2 * (sympy.cos(theta) - sympy.Rational(1, 2)))
    assert same(nf.mu, mu_paper)  # eq. cart-pole-mu
    # the given eta satisfies L_g eta = 0 exactly (checked by normal_form; re-check here)
    g = p.g[:, 0]
    for e in nf.eta:
        assert sympy.simplify(sum(sympy.diff(e, x) * g[i] for i, x in enumerate(p.states))) == 0
    # internal dynamics, compared in x (eta1 = s, eta2 = sdot cos(theta) - thetadot + b s)
    eta_of_x = dict(zip(nf.eta_symbols, nf.eta))
    q1 = nf.internal[0].subs(eta_of_x)
    q2 = nf.internal[1].subs(eta_of_x)
    assert same(q1, (-b * nf.eta[0] + nf.eta[1] + thetadot) / sympy.cos(theta))
    assert same(q2, -sympy.sin(theta) * (1 + sdot * thetadot))
    # singular set theta = 0 inside the safe set, and the non-injective map
    assert "theta = 0" in nf.singular_set.equations
    assert nf.singular_set.intersects_safe_set
    assert nf.inversion.injective is False
    assert any("one-to-one" in w for w in nf.warnings)
    assert any("theta = 0" in w for w in nf.warnings)
    # zero dynamics eq. cart-pole-zero-dynamics: thetadot = 0 on the manifold
    zd = zero_dynamics(nf)
    eta1, eta2 = nf.eta_symbols
    assert same(zd.q[0], (-b * eta1 + eta2) / sympy.cos(theta))
    assert same(zd.q[1], -sympy.sin(theta))


def test_linear_mimo():
    nf = normal_form(bundled("linear-mimo"))
    x = symbols(nf.problem)
    assert same(nf.mu, x["u1"] + 6 * x["x1"] + 5 * x["x2"])
    assert nf.linear.E_eta == sympy.Matrix([[0, 1]])  # the internal dynamics depend on u (Theorem 3)
    zd = zero_dynamics(nf)
    assert same(zd.q[0], nf.eta_symbols[0] + MU / 2 + x["u2"])
    assert zd.eliminated_input == x["u1"] and zd.free_inputs == (x["u2"],)


def test_cartpole_mimo_internal_depends_on_u():
    nf = normal_form(bundled("cartpole-mimo"))
    u1, u2 = nf.inputs
    assert nf.internal[1].has(u1) and nf.internal[1].has(u2)


def test_acc_affine_terms():
    nf = normal_form(bundled("acc"))
    assert nf.relative_degree == 1
    v0, T_h = nf.problem.parameters["v0"], nf.problem.parameters["T_h"]
    assert nf.linear.A_eta == sympy.Matrix([[-1 / T_h]])
    assert nf.linear.d_eta == sympy.Matrix([v0])


def test_internal_dynamics_match_the_vector_field_numerically():
    """q(eta(x), phi(x)) = d/dt eta(x) along f + g u at random points, for every bundled problem."""
    import numpy as np

    from certify.analysis.symbolic import numeric
    from helpers import PROBLEMS
    from certify.model.problem import load_problem

    rng = np.random.default_rng(0)
    for path in sorted(PROBLEMS.glob("*.toml")):
        nf = normal_form(load_problem(path))
        p = nf.problem
        subs = dict(zip(nf.eta_symbols, nf.eta)) | dict(zip(nf.phi_symbols, nf.phi))
        lhs = [q.subs(subs) for q in nf.internal]
        variables = list(p.states) + list(p.inputs)
        points = np.column_stack([rng.uniform(nf.box.low, nf.box.high, size=(50, p.n)),
                                  rng.uniform(-3, 3, size=(50, p.m))])
        got = numeric(lhs, variables)(points)
        want = numeric(list(nf.internal_x), variables)(points)
        ok = np.isfinite(got) & np.isfinite(want)
        assert np.allclose(got[ok], want[ok], atol=1e-8), path.name


def test_user_kappa_and_gamma_symbols():
    p = bundled("cartpole-drag")
    assert p.kappa is not None
    assert {str(s) for s in p.kappa.free_symbols} == {"eta2", "gamma"}
