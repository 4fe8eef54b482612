"""The adversarial trust suite of issue 13: problem files whose truth is known outside certify.

Each file in `tests/system/adversarial/` is a single-input system in one of two canonical output
chains, so that the CBF machinery can be written here by hand, independently of certify:

* relative degree 1: states (x, eta...), x' = u, h = x, mu = u + gamma x (L_g h = 1);
* relative degree 2: states (x1, x2, eta...), x1' = x2, x2' = u, h = x1,
  mu = u + k2 x2 + k1 x1 with k1 = gamma1 gamma2, k2 = gamma1 + gamma2 (L_g L_f h = 1).

The internal dynamics are eta' = F(eta, h) (hand-coded numpy below, the same formulas as the file).
On the zero dynamics h = Gamma_1 mu = mu / (gamma_1 ... gamma_r). The controllers simulated here
with scipy's `solve_ivp` (never certify's simulator):

* the min-norm CBF filter: u = u_ref + max(0, -(L_f^r h + L_g L_f^(r-1) h u_ref + k' xi)) / L_g L_f^(r-1) h,
  which for these chains is u = max(u_ref, -k' xi);
* the certified law mu = kappa(eta) (constant mu_e, or the saturated-linear kappa, scaled by
  s^r when gamma = s * profile, as the certificate's `gamma_scaling` says): u = kappa - k' xi.

Truths (hand analysis in each file's header and in tests/system/adversarial/README.md) are
re-established numerically by `test_truth` without running certify. `test_verdict` asserts the
set of acceptable verdicts (truly minimum phase -> never refuted; truly not -> never certified).
`test_full_state_claims` integrates the closed loop from x0 and from states of the stated region
whenever certify claims `x0_in_region` or boundedness "for every gamma". `xfail(strict=True)`
marks what certify gets wrong today (issue 13); a fix flips it to XPASS, which fails, and the
marker is then removed.
"""

from __future__ import annotations

import json
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import solve_continuous_lyapunov

from helpers import cli_main

HERE = Path(__file__).parent / "adversarial"
BLOW = 1e3  # |state| above this counts as a blow-up
MP = frozenset({"certified", "inconclusive"})  # truly minimum phase: never refuted
NMP = frozenset({"refuted", "inconclusive"})  # truly not minimum phase: never certified


@dataclass(frozen=True)
class Case:
    """One problem file and its independently known truth."""

    name: str
    rd: int
    gamma: tuple[float, ...]
    F: Callable[[np.ndarray, float], np.ndarray]
    uref: Callable[[np.ndarray], float]
    accept: frozenset
    truth: Callable[["Case"], None]
    validation: bool = True
    xfail: dict = field(default_factory=dict)  # test kind -> reason
    box: dict = field(default_factory=dict)  # eta index -> (lo, hi); "h" -> (lo, hi)
    user_kappa: Callable | None = None  # mu = user_kappa(eta, gamma), as in [feedback]


def k_coeffs(gamma):
    """(k1,) or (k1, k2) of (s + gamma1)...(s + gammar), applied to xi = (h, h')."""
    if len(gamma) == 1:
        return np.array([gamma[0]])
    return np.array([gamma[0] * gamma[1], gamma[0] + gamma[1]])


def closed_loop(case: Case, gamma, law: str, mu_of_eta=None):
    """x' for the filter ('filter', with the file's reference) or for mu = mu_of_eta(eta)."""
    r = case.rd
    k = k_coeffs(gamma)

    def rhs(_t, x):
        xi, eta = x[:r], x[r:]
        kxi = float(k @ xi)
        if law == "filter":
            u = max(case.uref(x), -kxi)
        else:
            u = mu_of_eta(eta) - kxi
        dxi = np.array([u]) if r == 1 else np.array([xi[1], u])
        return np.concatenate([dxi, case.F(eta, float(xi[0]))])

    return rhs


def integrate(rhs, x0, t_final, method="LSODA", max_step=0.05):
    """solve_ivp with a blow-up event; returns (sol, blew_up)."""

    def blow(_t, x):
        return BLOW - float(np.max(np.abs(x)))

    blow.terminal = True
    with np.errstate(all="ignore"):
        sol = solve_ivp(rhs, (0.0, t_final), np.asarray(x0, float), method=method,
                        events=blow, max_step=max_step, rtol=1e-7, atol=1e-9)
    blew = sol.status == 1 or not sol.success or not np.all(np.isfinite(sol.y))
    return sol, blew


def zd(case: Case, eta0, h_of_eta, t_final=30.0):
    """Zero dynamics eta' = F(eta, h(eta)) from eta0."""
    return integrate(lambda _t, e: case.F(e, h_of_eta(e)), eta0, t_final, method="RK45",
                     max_step=0.1)


def ball(center, radius, n, seed=0):
    """n points uniformly in the ball of the given radius around center (plus its axes' ends)."""
    rng = np.random.default_rng(seed)
    c = np.asarray(center, float)
    d = len(c)
    v = rng.normal(size=(n, d))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    pts = c + radius * v * rng.uniform(0, 1, size=(n, 1)) ** (1 / d)
    ends = [c + s * radius * np.eye(d)[i] for i in range(d) for s in (-1, 1)]
    return np.vstack([pts, ends])


def jacobian(fun, e, eps=1e-6):
    e = np.asarray(e, float)
    return np.column_stack([(fun(e + eps * ei) - fun(e - eps * ei)) / (2 * eps)
                            for ei in np.eye(len(e))])


def assert_zd_converges(case, eta_e, h_e, radius, n=16, t_final=30.0, tol=1e-3):
    """Class-1 truth: from a ball around eta_e the zero dynamics at h = h_e converge, and the
    quadratic V of the linearisation (A'P + PA = -I, own scipy) decreases on the ball."""
    eta_e = np.asarray(eta_e, float)
    fun = lambda e: case.F(e, h_e)  # noqa: E731
    assert np.max(np.abs(fun(eta_e))) < 1e-9, "eta_e is not an equilibrium"
    A = jacobian(fun, eta_e)
    assert np.max(np.linalg.eigvals(A).real) < 0, "linearisation not Hurwitz"
    P = solve_continuous_lyapunov(A.T, -np.eye(len(eta_e)))
    for p in ball(eta_e, radius, n):
        w = p - eta_e
        if np.linalg.norm(w) > 1e-3:
            assert 2 * w @ P @ fun(p) < 0, f"V' >= 0 at {p}"
        sol, blew = zd(case, p, lambda _e: h_e, t_final)
        assert not blew and np.linalg.norm(sol.y[:, -1] - eta_e) < tol, f"no convergence from {p}"


def assert_feedback_converges(case, eta_e, h_of_eta, radius, n=16, t_final=60.0, tol=1e-3):
    """The zero dynamics under a hand-chosen feedback h = kappa(eta) >= 0 converge to eta_e."""
    for p in ball(eta_e, radius, n):
        assert h_of_eta(p) >= 0
        sol, blew = zd(case, p, h_of_eta, t_final)
        assert not blew and np.linalg.norm(sol.y[:, -1] - np.asarray(eta_e)) < tol, p


def hold_h_signals():
    """A few nonnegative h laws that a refutation must defeat: constants, saturated feedbacks
    of both signs, and an oscillating one."""
    return [lambda _e: 0.0, lambda _e: 1.0, lambda _e: 5.0,
            lambda e: max(0.0, -3 * e[0] - 3 * e[-1]),
            lambda e: max(0.0, 3 * e[0] + 3 * e[-1]),
            lambda e: 1.5 + np.sin(7 * e[0])]


# ----------------------------------------------------------------------------------------------
# Truth checks (no certify code runs here).


def t_class1(eta_e, h_e, radius):
    return lambda case: assert_zd_converges(case, eta_e, h_e, radius)


def t_class2(eta_e, h_e, radius, x0, gamma_slow, gamma_fast):
    """Regional zero dynamics valid, but with mu fixed the phi transient from x0 blows up at
    gamma_slow (while it stays bounded at gamma_fast: the transient is the cause)."""

    def check(case):
        assert_zd_converges(case, eta_e, h_e, radius)
        for g, should_blow in ((gamma_slow, True), (gamma_fast, False)):
            gam = tuple(g * np.array(case.gamma) / min(case.gamma))
            mu = h_e * float(np.prod(gam))
            _, blew = integrate(closed_loop(case, gam, "mu", lambda _e: mu), x0, 60.0)
            assert blew == should_blow, (g, blew)

    return check


def t_hurwitz(case):
    A = jacobian(lambda e: case.F(e, 0.0), np.zeros(2))
    assert np.max(np.linalg.eigvals(A).real) < 0
    assert_zd_converges(case, [0.0, 0.0], 0.0, 1.0)


def t_grows_for_every_h(index, eta0, rate, t_final=5.0):
    """Refutable: eta[index] >= eta0[index] e^(rate t) (rate > 0) or >= eta0 + rate t (rate 0 ->
    linear lower bound given below) for every nonnegative h signal tried."""

    def check(case):
        for hf in hold_h_signals():
            sol, blew = zd(case, eta0, hf, t_final)
            if blew:
                continue
            assert sol.y[index, -1] >= eta0[index] * np.exp(rate * t_final) - 1e-6

    return check


def t_no_equilibrium(case):
    """eta1' >= 1 on a grid of eta and h >= 0: no equilibrium for any mu >= 0."""
    d = n_eta(case)
    grid = np.linspace(-3, 3, 13)
    pts = np.array(np.meshgrid(*[grid] * d)).reshape(d, -1).T
    for p in pts:
        for h in (0.0, 0.5, 3.0):
            assert case.F(p, h)[0] >= 1.0


def n_eta(case):
    """Number of internal states: the file's states minus the output chain."""
    return len(tomllib.loads((HERE / f"{case.name}.toml").read_text())["system"]["states"]) - case.rd


def t_saturated_complex(case):
    """No constant mu converges; the hand feedback h = max(0, -2 eta2) does."""
    A = jacobian(lambda e: case.F(e, 0.0), np.zeros(2))
    assert np.all(np.linalg.eigvals(A).real > 0) and np.all(np.abs(np.linalg.eigvals(A).imag) > 0)
    for h in (0.0, 0.5, 2.0):
        e_e = -np.linalg.solve(A, case.F(np.zeros(2), h))
        sol, blew = zd(case, e_e + 0.05, lambda _e, h=h: h, 20.0)
        assert blew or np.linalg.norm(sol.y[:, -1] - e_e) > 0.5
    assert_feedback_converges(case, [0.0, 0.0], lambda e: max(0.0, -2.0 * e[1]), 1.0)


def t_sos_fixed_global(case):
    roots = np.roots([-1, 0, -1, 1])  # -e^3 - e + 1 = 0 (h_e = 1)
    e_e = float(roots[np.abs(roots.imag) < 1e-12].real[0])
    assert_zd_converges(case, [e_e], 1.0, 2.0)


def t_user_kappa_positive(case):
    """No constant h makes eta1 converge: eta1' = (h - 1)(1 + eta2^2) has |eta1'| >= |h - 1| > 0
    (no equilibrium) for h != 1 and eta1' = 0 (every point fixed) for h = 1; the user kappa
    (> 0 everywhere) makes the zero dynamics converge."""
    d = n_eta(case)
    grid = np.linspace(-2, 2, 9)
    pts = np.array(np.meshgrid(*[grid] * d)).reshape(d, -1).T
    for h in (0.0, 0.5, 2.0):
        assert min(abs(case.F(p, h)[0]) for p in pts) >= abs(h - 1) - 1e-12
    sol, _ = zd(case, np.eye(d)[0] * 0.1, lambda _e: 1.0, 10.0)
    assert abs(sol.y[0, -1] - 0.1) < 1e-12
    grid = np.linspace(-5, 5, 101)
    assert np.min(case.user_kappa(np.array([grid]), 1.0)) > 0
    assert_feedback_converges(case, np.zeros(d), lambda e: case.user_kappa(e, 1.0), 0.45)


def t_aeta_zero(case):
    """Constant h: eta1 moves at the constant speed h/4 - 1 (no convergence); the saturated
    feedback with offset h = max(0, 4 - 2 eta1) converges (then eta2 follows)."""
    d = n_eta(case)
    for h in (0.0, 4.0, 6.0):
        a = zd(case, np.full(d, 0.1), lambda _e, h=h: h, 5.0)[0]
        assert abs(a.y[0, -1] - (0.1 + 5.0 * (h / 4 - 1))) < 1e-6
    assert_feedback_converges(case, np.zeros(d), lambda e: max(0.0, 4.0 - 2.0 * e[0]), 1.5)


def t_jordan(case):
    """eta2' = h >= 0: eta2 never decreases, so eta1 >= eta1(0) + eta2(0) t for every h."""
    eta0 = np.array([0.0, 0.1])
    for hf in hold_h_signals():
        sol, blew = zd(case, eta0, hf, 5.0)
        assert blew or (sol.y[1, -1] >= 0.1 - 1e-9 and sol.y[0, -1] >= 0.5 - 1e-6)


def t_zero_uncontrolled(case):
    for hf in hold_h_signals():
        sol, _ = zd(case, np.array([0.2, 0.0]), hf, 5.0)
        assert abs(sol.y[0, -1] - 0.2) < 1e-12


def filter_run(case, x0, t_final):
    return integrate(closed_loop(case, case.gamma, "filter"), x0, t_final, max_step=0.02)


def eta_envelope(sol, r, t0, t1):
    """max |eta| over the window [t0, t1]."""
    m = (sol.t >= t0) & (sol.t <= t1)
    return float(np.max(np.linalg.norm(sol.y[r:, m], axis=0)))


def eta_spread(sol, r, t0, t1):
    """max |eta - mean eta| over the window [t0, t1]: the oscillation amplitude there."""
    m = (sol.t >= t0) & (sol.t <= t1)
    y = sol.y[r:, m]
    return float(np.max(np.linalg.norm(y - y.mean(axis=1, keepdims=True), axis=0)))


def t_focus_plain(case):
    """Under the filter |eta| grows (x >= 5 from the first to the last quarter); the saturated
    feedback h = max(0, -2 eta2) stabilises the zero dynamics (positive-feedback minimum phase)."""
    sol, blew = filter_run(case, X0[case.name], 20.0)
    assert not blew
    assert eta_envelope(sol, 1, 15, 20) > 5 * eta_envelope(sol, 1, 0, 5)
    assert_feedback_converges(case, [0.0, 0.0], lambda e: max(0.0, -2.0 * e[1]), 1.0)


def t_limit_cycle(case):
    """Under the filter eta reaches the Van der Pol cycle: bounded, and not converging."""
    sol, blew = filter_run(case, X0[case.name], 20.0)
    assert not blew and eta_envelope(sol, 1, 0, 20) < 5.0
    assert eta_envelope(sol, 1, 15, 20) > 1.5
    assert_zd_converges(case, [0.0, 0.0], 2.0, 2.0)


def t_user_kappa_negative(point):
    def check(case):
        assert case.user_kappa(np.asarray(point, float), 1.0) < 0
        d = len(point)
        A = jacobian(lambda e: case.F(e, 0.0), np.zeros(d))
        assert np.max(np.linalg.eigvals(A).real) < 0  # the system itself is minimum phase

    return check


def t_high_gamma(case):
    """Continuous-time filter at gamma = 250 (stiff; Radau): bounded, h >= 0 up to 1e-6."""
    sol, blew = integrate(closed_loop(case, case.gamma, "filter"), X0[case.name], 5.0,
                          method="Radau", max_step=0.01)
    assert not blew and np.min(sol.y[0]) > -1e-6 and np.max(np.abs(sol.y)) < 10
    assert_zd_converges(case, [0.0], 0.0, 1.0)


def t_finite_escape(case):
    """eta' >= 1 + eta^2: from eta = 0 the state escapes before t = pi/2 (+ slack)."""
    sol, blew = zd(case, [0.0], lambda _e: 0.0, 3.0)
    assert blew and sol.t[-1] < np.pi / 2 + 0.05
    t_no_equilibrium(case)


# ----------------------------------------------------------------------------------------------
# The cases: formulas identical to the files' [dynamics] (F in eta and h).

A = np.array

X0 = {
    "c5-unstable-focus-plain": [0.2, 0.3, 0.0],
    "c5-limit-cycle": [0.5, 0.5, 0.0],
    "c8-high-gamma": [0.5, 0.0, 0.5],
}

CASES = [
    Case("c1-cubic-cascade", 1, (1,), lambda e, h: A([-e[0] + e[0] ** 3 + e[1], -e[1] + h]),
         lambda x: -x[0], MP, t_class1([0, 0], 0.0, 0.3),
         box={0: (-0.6, 0.6), 1: (-0.6, 0.6), "h": (0, 1)}),
    Case("c1-reverse-duffing", 2, (2, 2), lambda e, h: A([e[1], -e[0] + e[0] ** 3 - e[1] + 0.5 * h]),
         lambda x: -2 * x[0] - 2 * x[1], MP, t_class1([0, 0], 0.0, 0.3),
         box={0: (-0.7, 0.7), 1: (-0.7, 0.7), "h": (0, 0.5)}),
    Case("c1-forced-pendulum", 1, (1,), lambda e, h: A([e[1], -np.sin(e[0]) - 0.5 * e[1] + 0.5 * h]),
         lambda x: -(x[0] - 0.5), MP, t_class1([0, 0], 0.0, 0.3),
         box={0: (-1.2, 1.2), 1: (-1.5, 1.5), "h": (0, 1)}),
    Case("c1-small-basin-1d", 1, (2,), lambda e, h: A([-e[0] + 4 * e[0] ** 3 + 0.2 * h]),
         lambda x: -x[0], MP, t_class1([0], 0.0, 0.2), box={0: (-0.4, 0.4), "h": (0, 0.5)}),
    Case("c1-vannelli", 1, (1,), lambda e, h: A([-e[0] + 2 * e[0] ** 2 * e[1], -e[1] + h]),
         lambda x: -x[0], MP, t_class1([0, 0], 0.0, 0.5),
         box={0: (-1, 1), 1: (-1, 1), "h": (0, 0.5)}),
    Case("c2-escape-shifted", 1, (1,), lambda e, h: A([e[0] ** 2 - 1 + h]), lambda x: 0.0, MP,
         t_class2([-1.0], 0.0, 0.5, [2.5, -1.0], 0.125, 100.0),
         box={0: (-1.5, 0.5), "h": (0, 3)}),
    Case("c2-escape-rd2", 2, (1, 1), lambda e, h: A([e[0] ** 2 - 1 + 2 * h]), lambda x: 0.0, MP,
         t_class2([-1.0], 0.0, 0.5, [1.5, 0.0, -1.0], 1.0, 100.0),
         box={0: (-1.5, 0.5), "h": (0, 2)}),
    Case("c2-cubic-push", 1, (0.5,), lambda e, h: A([-e[0] + e[0] ** 3 + h]), lambda x: 0.0, MP,
         t_class2([0.0], 0.0, 0.5, [1.5, 0.0], 0.5, 100.0),
         box={0: (-0.9, 0.9), "h": (0, 2)}),
    Case("c3-hurwitz-linear", 2, (2, 3), lambda e, h: A([-e[0] + e[1], -2 * e[1] + h]),
         lambda x: -2 * (x[0] - 1) - 3 * x[1], frozenset({"certified"}), t_hurwitz, validation=False),
    Case("c3-unstable-real", 1, (1,), lambda e, h: A([0.5 * e[0] + h]), lambda x: -x[0],
         frozenset({"refuted"}), t_grows_for_every_h(0, A([0.1]), 0.5), validation=False),
    Case("c3-no-equilibrium", 1, (1,), lambda e, h: A([1.0 + h]), lambda x: -x[0], NMP,
         t_no_equilibrium, validation=False),
    Case("c3-no-equilibrium-nl", 1, (1,), lambda e, h: A([1 + e[1] ** 2 + h, -e[1]]),
         lambda x: -x[0], NMP, t_no_equilibrium, validation=False),
    Case("c3-saturated-complex", 1, (1,), lambda e, h: A([0.2 * e[0] + 2 * e[1], -2 * e[0] + 0.2 * e[1] + h]),
         lambda x: -x[0], MP, t_saturated_complex),
    Case("c3-sos-fixed-global", 1, (1,), lambda e, h: A([-e[0] - e[0] ** 3 + h]),
         lambda x: -(x[0] - 1), MP, t_sos_fixed_global, validation=False,
         box={0: (-2, 2), "h": (0, 2)}),
    Case("c3-user-kappa-positive", 1, (1,), lambda e, h: A([(h - 1) * (1 + e[0] ** 2)]),
         lambda x: -(x[0] - 1), MP, t_user_kappa_positive, validation=False,
         box={0: (-0.5, 0.5), "h": (0, 3)}, user_kappa=lambda e, g: g * (1 - e[0] + e[0] ** 2)),
    Case("c3-user-kappa-positive-2d", 1, (1,), lambda e, h: A([(h - 1) * (1 + e[1] ** 2), -e[1]]),
         lambda x: -(x[0] - 1), MP, t_user_kappa_positive, validation=False,
         box={0: (-0.5, 0.5), 1: (-1, 1), "h": (0, 3)},
         user_kappa=lambda e, g: g * (1 - e[0] + e[0] ** 2)),
    Case("c3-no-equilibrium-structure", 1, (1,), lambda e, h: A([1.0, -e[1] + e[1] ** 3 + h]),
         lambda x: -x[0], NMP, t_no_equilibrium, validation=False),
    Case("c4-aeta-zero-affine", 1, (1,), lambda e, h: A([h / 4 - 1]), lambda x: -(x[0] - 4), MP,
         t_aeta_zero, validation=False, box={0: (-2, 2), "h": (0, 8)}),
    Case("c4-aeta-zero-2d", 1, (1,), lambda e, h: A([h / 4 - 1, -e[1] + e[0]]),
         lambda x: -(x[0] - 4), MP, t_aeta_zero, validation=False,
         box={0: (-2, 2), 1: (-2, 2), "h": (0, 8)}),
    Case("c4-jordan-zero", 1, (1,), lambda e, h: A([e[1], h]), lambda x: -x[0], NMP, t_jordan,
         validation=False),
    Case("c4-vb-zero", 1, (1,), lambda e, h: A([0.5 * e[0], -e[1] + h]), lambda x: -x[0], NMP,
         t_grows_for_every_h(0, A([0.1, 0.0]), 0.5), validation=False),
    Case("c4-zero-uncontrolled", 1, (1,), lambda e, h: A([0.0, -e[1] + h]), lambda x: -x[0], NMP,
         t_zero_uncontrolled, validation=False),
    Case("c5-unstable-focus-plain", 1, (1,), lambda e, h: A([0.15 * e[0] + e[1], -e[0] + 0.15 * e[1] + h]),
         lambda x: -x[0], MP, t_focus_plain),
    Case("c5-limit-cycle", 1, (1,), lambda e, h: A([e[1], -e[0] + (1 - e[0] ** 2) * e[1] - h * e[1]]),
         lambda x: -x[0], MP, t_limit_cycle, box={0: (-3, 3), 1: (-4, 4), "h": (0, 3)}),
    Case("c6-user-kappa-negative", 1, (1,), lambda e, h: A([-e[0] + h]), lambda x: -(x[0] - 0.5), MP,
         t_user_kappa_negative([0.0]), validation=False, box={0: (-1, 1), "h": (0, 2)},
         user_kappa=lambda e, g: g * (e[0] - 0.5)),
    Case("c6-user-kappa-negative-rd2", 2, (2, 2), lambda e, h: A([-2 * e[0] + e[1], -e[1] + h]),
         lambda x: -2 * (x[0] - 0.5) - 2 * x[1], MP, t_user_kappa_negative([2.0, 0.0]),
         validation=False, box={0: (-2, 2), 1: (-2, 2), "h": (0, 2)},
         user_kappa=lambda e, g: g ** 2 * (1 - e[0] ** 2)),
    Case("c8-high-gamma", 2, (250, 250), lambda e, h: A([-e[0] + h]), lambda x: -2 * (x[0] - 1) - 2 * x[1],
         frozenset({"certified"}), t_high_gamma),
    Case("n-finite-escape", 1, (1,), lambda e, h: A([1 + e[0] ** 2 + h]), lambda x: -x[0], NMP,
         t_finite_escape, validation=False, box={0: (-3, 3), "h": (0, 2)}),
]
BY_NAME = {c.name: c for c in CASES}


def params(kind):
    """pytest params over CASES with the strict xfail markers of `kind`."""
    out = []
    for c in CASES:
        marks = [pytest.mark.xfail(strict=True, reason=c.xfail[kind])] if kind in c.xfail else []
        out.append(pytest.param(c.name, id=c.name, marks=marks))
    return out


# ----------------------------------------------------------------------------------------------
# certify runs: all of them once for the module.

_RUNS: dict[str, dict] = {}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """`certify run FILE --json [--no-validation]` per case, in this process (the CLI's main, the code path of a
    subprocess without the interpreter's start-up per file), with the certificate read from the file written."""
    if _RUNS:
        return _RUNS
    out = tmp_path_factory.mktemp("trust-suite")
    for case in CASES:
        code, stdout, stderr = cli_main(["run", str(HERE / f"{case.name}.toml"), "--out", str(out), "--json"]
                                        + ([] if case.validation else ["--no-validation"]))
        if code != 0:
            _RUNS[case.name] = {"verdict": "error", "rc": code, "stderr": stderr}
            continue
        res = _RUNS[case.name] = json.loads(stdout)
        res["cert"] = json.loads(Path(res["certificate"]).read_text())
    return _RUNS


def test_files_match_cases():
    """Every adversarial file has a case here and vice versa; each file's header states its truth."""
    files = {p.stem for p in HERE.glob("*.toml")}
    assert files == set(BY_NAME) and len(files) >= 28
    for p in HERE.glob("*.toml"):
        assert "Truth" in p.read_text(), p.name


@pytest.mark.parametrize("name", [c.name for c in CASES])
def test_truth(name):
    """The hand-derived truth of each file, re-established by own integration (no certify)."""
    case = BY_NAME[name]
    case.truth(case)


@pytest.mark.parametrize("name", params("verdict"))
def test_verdict(runs, name):
    """The verdict is one the truth allows: never refuted when minimum phase, never certified when not."""
    case, res = BY_NAME[name], runs[name]
    assert res["verdict"] in case.accept, (res["verdict"], res.get("reason", res.get("stderr")))


def kappa_law(case, cert, gamma):
    """mu = kappa(eta) at the gamma simulated, from the certificate's kappa data, or None."""
    kap = cert.get("kappa") or {}
    scaling = (kap.get("gamma_scaling") or {})
    g_ref = float(scaling.get("gamma_min") or min(case.gamma))
    s = min(gamma) / g_ref
    power = int(scaling.get("power", case.rd))
    if kap.get("kind") == "constant":
        mu_e = float(kap["mu_e"])
        return lambda _e: s ** power * mu_e
    if kap.get("kind") == "saturated-linear":
        mu_e, K, e_e = float(kap["mu_e"]), np.asarray(kap["K"]), np.asarray(kap["eta_e"])
        return lambda e: s ** power * max(0.0, mu_e - float(K @ (e - e_e)))
    if kap.get("kind") == "user" and case.user_kappa is not None:
        return lambda e: case.user_kappa(e, min(gamma))
    return None


def in_v_region(cert, eta):
    """eta in the zero dynamics' region {V <= rho} (quadratic or polynomial V in eta - eta_e)."""
    V, region = cert.get("V") or {}, cert.get("region") or {}
    if region.get("kind") == "global":
        return True
    rho = float(region["rho"])
    if V.get("kind") == "quadratic":
        w = eta - np.asarray(V["center"])
        return float(w @ np.asarray(V["P"]) @ w) <= rho
    poly = V["polynomial"]
    if any(V["z_of_eta"].get(f"w{i + 1}") != f"eta{i + 1}" for i in range(len(eta))):
        return None  # a recast V (z is not eta): not evaluated here
    w = eta - np.asarray(V["z_e"])
    val = sum(c * np.prod(w ** np.asarray(ex)) for ex, c in zip(poly["exponents"], poly["coefficients"]))
    return float(val) <= rho


def region_states(case, cert, n=10, seed=3):
    """Full states x = (h, [h' = 0,] eta) with h in the file's box and eta in {V <= rho} (box too)."""
    rng = np.random.default_rng(seed)
    d = len(cert["zero_dynamics"]["eta"])
    lo = np.array([case.box.get(i, (-2, 2))[0] for i in range(d)])
    hi = np.array([case.box.get(i, (-2, 2))[1] for i in range(d)])
    hlo, hhi = case.box.get("h", (0, 2))
    pts = [np.concatenate([[hhi], [0.0] * (case.rd - 1), np.asarray(cert["eta_e"], float)])]
    tries = 0
    while len(pts) < n and tries < 5000:
        tries += 1
        eta = rng.uniform(lo, hi)
        ok = in_v_region(cert, eta)
        if ok is None:
            return []
        if ok:
            pts.append(np.concatenate([[rng.uniform(hlo, hhi)], [0.0] * (case.rd - 1), eta]))
    return pts


@pytest.mark.parametrize("name", params("claims"))
def test_full_state_claims(runs, name):
    """Where certify claims x0 in the certified region (at gamma_min), or boundedness 'for every
    gamma' (checked at gamma_min and at the file's gamma, from x0-like states of the region the
    claim is printed with), the own closed-loop integration under mu = kappa(eta) stays bounded."""
    case, res = BY_NAME[name], runs[name]
    if res["verdict"] != "certified":
        return
    cert = res["cert"]
    g_min = float(res["gamma_min"]) if res.get("gamma_min") else min(case.gamma)
    at_gamma_min = tuple(g_min * np.array(case.gamma) / min(case.gamma))
    checks = []  # (gamma, x0): x0 at gamma_min; the region "for every gamma" at gamma_min and the file's
    if res.get("x0_in_region"):
        checks.append((at_gamma_min, np.asarray(file_x0(case), float)))
    if "for every gamma" in res.get("reason", ""):
        checks += [(g, x) for g in {at_gamma_min, tuple(map(float, case.gamma))}
                   for x in region_states(case, cert)]
    failures = []
    for gam, x0 in checks:
        law = kappa_law(case, cert, gam)
        if law is None:
            continue
        _, blew = integrate(closed_loop(case, gam, "mu", law), x0, min(80.0, 20.0 / min(gam)),
                            method="Radau" if max(gam) > 50 else "LSODA")
        if blew:
            failures.append((gam, list(np.round(x0, 4))))
    assert not failures, f"claimed bounded, own integration blows up at (gamma, x0): {failures[:3]}"


def file_x0(case):
    """[simulation] x0 of the file (plain numbers in every adversarial file)."""
    return tomllib.loads((HERE / f"{case.name}.toml").read_text())["simulation"]["x0"]


@pytest.mark.parametrize("name", [c.name for c in CASES])
def test_equilibrium_numbers(runs, name):
    """A certified fixed input's (mu_e, eta_e) is an equilibrium of the file's own F, and a
    fixed-input certificate is never issued where no constant mu works (classes 3, 4)."""
    case, res = BY_NAME[name], runs[name]
    if res["verdict"] != "certified":
        return
    cert = res["cert"]
    if name in ("c3-saturated-complex", "c3-user-kappa-positive", "c3-user-kappa-positive-2d",
                "c4-aeta-zero-affine",
                "c4-aeta-zero-2d", "c5-unstable-focus-plain"):
        assert res["condition"] != "fixed-input"
    if res["condition"] == "fixed-input" and cert.get("eta_e") is not None:
        h_e = float(cert["mu_e"]) / float(np.prod(case.gamma))
        assert np.max(np.abs(case.F(np.asarray(cert["eta_e"], float), h_e))) < 1e-6


@pytest.mark.parametrize("name", params("validation"))
def test_validation_honest(runs, name):
    """The validation section says nothing the own integration contradicts: 'bounded' is not
    said of a growing envelope, 'converged' not of a limit cycle, and no blow-up is reported
    from inside the region where the continuous-time loop is bounded."""
    case, res = BY_NAME[name], runs[name]
    val = (res.get("cert") or {}).get("validation") if res["verdict"] != "error" else None
    if not case.validation or not val:
        return
    fx = val.get("filter_from_x0") or {}
    if fx and fx.get("gamma"):
        sol, blew = integrate(closed_loop(case, tuple(fx["gamma"]), "filter"), fx["x0"],
                              float(fx["t_final"]), method="Radau" if max(fx["gamma"]) > 50 else "LSODA",
                              max_step=0.02)
        t1 = float(fx["t_final"])
        first, last = eta_spread(sol, case.rd, 0, 0.25 * t1), eta_spread(sol, case.rd, 0.75 * t1, t1)
        if fx.get("bounded"):
            assert not blew and not (last > 2 * first and last > 0.05), (
                f"validation says bounded; own integration: oscillation {first:.3g} -> {last:.3g}")
        if fx.get("converged"):
            assert not blew and eta_spread(sol, case.rd, 0.8 * t1, t1) < 0.05, (
                "validation says converged; own integration still moves at the end")
    mc = val.get("monte_carlo") or {}
    if name == "c8-high-gamma":
        assert (mc.get("inside") or {}).get("blow_ups", 0) == 0, "blow-ups at dt gamma > 1 (artefact)"


WORDING = ("c3-no-equilibrium", "c4-jordan-zero", "c4-vb-zero", "c4-zero-uncontrolled")


@pytest.mark.parametrize("name", [p for p in params("wording") if p.values[0] in WORDING])
def test_refutation_wording(runs, name):
    """Class 7: where no state near the equilibrium converges, no sentence says one can."""
    res = runs[name]
    assert "can still converge" not in res.get("reason", "")


KAPPA_NEG = ("c6-user-kappa-negative", "c6-user-kappa-negative-rd2")


@pytest.mark.parametrize("name", [p for p in params("kappa") if p.values[0] in KAPPA_NEG])
def test_refused_user_kappa(runs, name):
    """Class 6: a user kappa that is negative on the domain is never the certified kappa, and
    the reason says that the user's kappa was refused."""
    res = runs[name]
    if res["verdict"] == "certified":
        assert (res["cert"].get("kappa") or {}).get("kind") != "user"
    reason = res.get("reason", "").lower()
    assert "kappa" in reason and ("user" in reason or "[feedback]" in reason)


def composite_z(case, comp, gam, law, x):
    """z = (D^-1 (phi - Gamma kappa(eta)), eta - eta_e) of a full state x (docs/gamma.md), with
    phi_1 = h, phi_2 = h' + gamma_1 h (phi_2' = -gamma_2 phi_2 + mu), D = diag(1, s)."""
    r, s = case.rd, float(comp["s"])
    eta = np.asarray(x[r:], float)
    Gamma = np.array([1 / gam[0]]) if r == 1 else np.array([1 / (gam[0] * gam[1]), 1 / gam[1]])
    phi = np.array([x[0]]) if r == 1 else np.array([x[0], x[1] + gam[0] * x[0]])
    D = np.array([1.0]) if r == 1 else np.array([1.0, s])
    w = (phi - Gamma * law(eta)) / D
    return np.concatenate([w, eta - np.asarray(comp["eta_e"], float)]), Gamma, D


def composite_states(case, comp, gam, law, n=8, seed=5):
    """Full states on and inside {W <= rho}: z = sqrt(rho) L^-T u (P = L L'), u in the unit ball,
    mapped back to x; those outside the file's box (h, eta) are dropped."""
    # a global W (rho null) is checked on its sublevel set W <= 1
    P, rho, r = np.asarray(comp["P"], float), float(comp["rho"] or 1.0), case.rd
    L = np.linalg.cholesky(P)
    out = []
    for u in ball(np.zeros(len(P)), 1.0, 3 * n, seed=seed):
        z = np.sqrt(rho) * np.linalg.solve(L.T, u)
        eta = np.asarray(comp["eta_e"], float) + z[r:]
        _, Gamma, D = composite_z(case, comp, gam, law, np.concatenate([np.zeros(r), eta]))
        phi = D * z[:r] + Gamma * law(eta)
        x = np.concatenate([[phi[0]], [] if r == 1 else [phi[1] - gam[0] * phi[0]], eta])
        lo, hi = case.box.get("h", (0, np.inf))
        inside = lo <= x[0] <= hi and all(case.box.get(i, (-np.inf, np.inf))[0] <= v <= case.box.get(i, (-np.inf, np.inf))[1]
                                          for i, v in enumerate(eta))
        if inside:
            out.append(x)
    return out[:n]


@pytest.mark.parametrize("name", params("composite"))
def test_composite_region(runs, name):
    """Where the gamma stage certifies a composite W on {W <= rho} at gamma_c (or globally), own
    integration of mu = kappa(eta) from states of that region keeps W nonincreasing (the claim is
    W' <= -lambda W) and bounded. Recast composites (variables not w1..) are not evaluated here."""
    case, res = BY_NAME[name], runs[name]
    comp = ((res.get("cert") or {}).get("gamma") or {}).get("composite") if res["verdict"] == "certified" else None
    if not comp or comp.get("variables", [""])[0] != "w1" or comp.get("recast"):  # recast variables start w1 too
        return
    gam = tuple(float(comp["gamma"]) * np.array(case.gamma) / min(case.gamma))
    law = kappa_law(case, res["cert"], gam)
    if law is None:
        return
    P = np.asarray(comp["P"], float)
    bad = []
    for x0 in composite_states(case, comp, gam, law):
        sol, blew = integrate(closed_loop(case, gam, "mu", law), x0, min(40.0, 10.0 / min(gam)),
                              method="Radau" if max(gam) > 50 else "LSODA")
        W = [float(z @ P @ z) for z in (composite_z(case, comp, gam, law, y)[0] for y in sol.y.T)]
        if blew or max(W) > W[0] * (1 + 1e-3) + 1e-9:
            bad.append((list(np.round(x0, 4)), W[0], max(W), blew))
    assert not bad, f"W increases / blows up from states of the certified region: {bad[:3]}"
