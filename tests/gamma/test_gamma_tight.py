"""Issue 15 item 6: the certified gamma_min of a saturated kappa against the true threshold, on a small suite.

Each truth is established here, outside certify's code: the systems' matrices are written by hand, the
CBF boundary law u = kappa_gamma(eta) - k(gamma)' xi (mu = kappa) is integrated by an RK4 written below,
and the unsaturated closed loop's eigenvalues are computed exactly (numpy) from the same matrices. Only
the kappa (mu_e, K, eta_e: the object under test) is read from the certificate.

The true threshold of the full-state claim "x0 lies in a region from which every state converges to the
equilibrium at this gamma" is at least (a) the smallest gamma above which the unsaturated closed loop is
Hurwitz (the equilibrium lies inside the unsaturated piece, where the loop is linear), and (b) the smallest
gamma above which the trajectory from x0 converges. The certified gamma_min must never be below either
(soundness), and the goal of the issue is certified / threshold <= 2.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

SUITE = Path(__file__).parent / "tight_suite"
PROBLEMS = Path(__file__).parents[2] / "problems"


def _chain(r: int, n: int, coupling: np.ndarray, internal: np.ndarray):
    """x = (xi_1..xi_r, eta): xi a chain of integrators with u at xi_r, eta' = internal eta + coupling x1."""
    A = np.zeros((n, n))
    for i in range(r - 1):
        A[i, i + 1] = 1.0
    A[r:, r:] = internal
    A[r:, 0] = coupling
    b = np.zeros(n)
    b[r - 1] = 1.0
    return A, b


def _pair(sigma: float, omega: float) -> np.ndarray:
    return np.array([[sigma, omega], [-omega, sigma]])


# name: (problem file, r, A, b) written from the file's [dynamics] by hand
CASES = {
    "linear-complex-pair": (PROBLEMS / "linear-complex-pair.toml", 2, *_chain(2, 4, np.array([1.0, 0.0]), _pair(0.2, 1.0))),
    "r2-complex-pair-spread": (SUITE / "r2-complex-pair-spread.toml", 2,
                               *_chain(2, 4, np.array([1.0, 0.0]), _pair(0.3, 1.5))),
    "r3-complex-pair": (SUITE / "r3-complex-pair.toml", 3, *_chain(3, 5, np.array([1.0, 0.0]), _pair(0.2, 1.0))),
    "r3-complex-pair-fast": (SUITE / "r3-complex-pair-fast.toml", 3,
                             *_chain(3, 5, np.array([1.0, 0.0]), _pair(0.4, 2.0))),
}


class BoundaryLaw:
    """mu = kappa_gamma(eta): u = s^r max(0, mu_e - K (eta - eta_e)) - k(gamma)' xi, gamma_i = c_i gamma."""

    def __init__(self, A, b, r, ratios, gamma_ref, mu_e, K, eta_e):
        self.A, self.b, self.r = A, b, r
        self.ratios, self.gamma_ref = np.asarray(ratios), gamma_ref
        self.mu_e, self.K, self.eta_e = mu_e, np.asarray(K), np.asarray(eta_e)

    def k(self, gamma: float) -> np.ndarray:
        """mu = u + k' xi: (s + gamma_1)..(s + gamma_r) = s^r + a_1 s^(r-1) + .. + a_r, k = (a_r, .., a_1)."""
        a = np.poly(-gamma * self.ratios)
        return a[1:][::-1]

    def unsaturated(self, gamma: float) -> tuple[np.ndarray, np.ndarray]:
        """x' = M x + c where kappa > 0 (affine)."""
        s = gamma / self.gamma_ref
        r = self.r
        gain = np.concatenate([self.k(gamma), s**r * self.K])
        return self.A - np.outer(self.b, gain), self.b * s**r * (self.mu_e + self.K @ self.eta_e)

    def hurwitz(self, gamma: float) -> bool:
        return bool(np.linalg.eigvals(self.unsaturated(gamma)[0]).real.max() < 0)

    def equilibrium(self, gamma: float) -> np.ndarray:
        M, c = self.unsaturated(gamma)
        return np.linalg.solve(M, -c)

    def converges(self, gammas: np.ndarray, x0: np.ndarray, t_final: float = 80.0, dt: float = 4e-3) -> np.ndarray:
        """RK4 from x0 at every gamma at once; converged: |x(T) - x_e| <= 1e-4 (1 + |x0 - x_e|)."""
        gammas = np.asarray(gammas, dtype=float)
        s = gammas / self.gamma_ref
        r = self.r
        ks = np.array([self.k(g) for g in gammas])
        x = np.tile(x0, (len(gammas), 1))

        def f(x):
            kappa = s**r * np.maximum(0.0, self.mu_e - (x[:, r:] - self.eta_e) @ self.K)
            u = kappa - np.einsum("gi,gi->g", ks, x[:, :r])
            return x @ self.A.T + np.outer(u, self.b)

        for _ in range(int(t_final / dt)):
            k1 = f(x)
            k2 = f(x + dt / 2 * k1)
            k3 = f(x + dt / 2 * k2)
            k4 = f(x + dt * k3)
            x = np.clip(x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), -1e12, 1e12)
        xe = np.array([self.equilibrium(g) for g in gammas])
        return np.linalg.norm(x - xe, axis=1) <= 1e-4 * (1 + np.linalg.norm(x0 - xe, axis=1))


def true_threshold(law: BoundaryLaw, x0: np.ndarray, upper: float, step: float = 0.01) -> float:
    """The smallest gamma of a 1 % grid below ``upper`` above which every grid gamma is Hurwitz and converges
    from x0 (the truth the certified gamma_min is compared with)."""
    grid = np.geomspace(0.2 * upper, upper, int(np.log(5) / np.log1p(step)) + 1)
    ok = np.array([law.hurwitz(g) for g in grid]) & law.converges(grid, x0)
    if not ok[-1]:
        return float("inf")
    bad = np.nonzero(~ok)[0]
    assert bad.size, "the grid must reach down to a failing gamma"
    return float(grid[bad[-1] + 1])


@pytest.fixture(scope="module")
def certificates():
    import certify as cf

    out = {}
    for name, (path, *_) in CASES.items():
        problem = cf.load_problem(path)
        out[name] = (problem, cf.certify(problem, validation=False))
    return out


def _law(name, problem, certificate) -> BoundaryLaw:
    _, r, A, b = CASES[name]
    kappa = certificate.kappa
    gamma = certificate.gamma
    assert kappa["kind"] == "saturated-linear"
    assert kappa["gamma_scaling"]["power"] == r
    return BoundaryLaw(A, b, r, gamma["profile"], float(kappa["gamma_scaling"]["gamma_min"]), float(kappa["mu_e"]),
                       kappa["K"], kappa["eta_e"])


@pytest.mark.parametrize("name", list(CASES))
def test_certified_gamma_min_is_sound_and_within_two_of_the_true_threshold(certificates, name):
    problem, certificate = certificates[name]
    gamma = certificate.gamma
    assert certificate.verdict == "certified" and gamma["gamma_min"] is not None and gamma["x0_in_region"]
    law = _law(name, problem, certificate)
    certified = float(gamma["gamma_min"])
    x0 = np.array(problem.x0, dtype=float)
    threshold = true_threshold(law, x0, upper=certified)
    print(f"{name}: certified gamma_min {certified:.4g}, true threshold {threshold:.4g}, "
          f"ratio {certified / threshold:.3f}")
    assert certified >= threshold * (1 - 0.011), "certified below the true threshold: unsound"
    assert certified / threshold <= RATIO_BOUND


RATIO_BOUND = 1.75
"""The issue's goal is 2; measured ratios (the half-space product g L with L free, lambda = 0.01 min(rates)):
linear-complex-pair 1.27, r3-complex-pair 1.30, r3-complex-pair-fast 1.23, r2-complex-pair-spread 1.65 (with the
earlier fixed-direction band: 1.31, 1.34, 1.35, 2.05)."""


def _spiral_field(gamma: float, kappa_ref, eta_e):
    """nonlinear-spiral (problems/nonlinear-spiral.toml, written by hand) under mu = kappa_gamma(eta):
    x1' = x2, x2' = u, x3' = 0.2 x3 + x4 + x1, x4' = -x3 + 0.2 x4 - 0.1 x3^3, h = x1, gamma = [g, g],
    u = (g/5)^2 kappa(x3, x4) - g^2 x1 - 2 g x2."""
    s = gamma / 5.0

    def f(x):
        u = s**2 * kappa_ref(x[2], x[3]) - gamma**2 * x[0] - 2 * gamma * x[1]
        return np.array([x[1], u, 0.2 * x[2] + x[3] + x[0], -x[2] + 0.2 * x[3] - 0.1 * x[2] ** 3])

    return f


def _linearisation_threshold(certified: float, kappa_ref, eta_e: np.ndarray) -> float:
    """The smallest gamma of a 1 % grid below ``certified`` above which the spiral's closed loop has a Hurwitz
    Jacobian (central differences of ``_spiral_field``) at its equilibrium (Newton from eta_e)."""

    def hurwitz(gamma):
        f = _spiral_field(gamma, kappa_ref, eta_e)
        x = np.array([-(0.2 * eta_e[0] + eta_e[1]), 0.0, *eta_e])  # x3' = 0 on the manifold
        for _ in range(50):  # Newton on f(x) = 0
            J = np.array([(f(x + 1e-6 * e) - f(x - 1e-6 * e)) / 2e-6 for e in np.eye(4)]).T
            x = x - np.linalg.solve(J, f(x))
        assert np.abs(f(x)).max() < 1e-9
        return bool(np.linalg.eigvals(J).real.max() < 0)

    grid = np.geomspace(0.2 * certified, certified, 162)
    ok = np.array([hurwitz(g) for g in grid])
    assert ok[-1] and not ok[0]
    return float(grid[np.nonzero(~ok)[0][-1] + 1])


def _spiral_kappa(data: dict):
    """(kappa_ref(eta1, eta2), eta_e) of a nonlinear-spiral certificate, rebuilt from its numbers: the designed
    square (mu_e, K; kappa_alternations = 0) or the V <-> kappa alternation's polynomial in w = eta - eta_e (the
    default, which escalates because eta(x0) lies outside the square's region)."""
    from certify.sos import Polynomial

    kappa = data["kappa"]
    assert kappa["kind"] == "polynomial" and data["meta"]["eta"] == ["x3", "x4"]
    eta_e = np.array(data["eta_e"], dtype=float)
    if "K" in kappa:
        mu_e, K = float(kappa["mu_e"]), np.array(kappa["K"])
        return (lambda a, b: (2 * mu_e - K @ (np.array([a, b]) - eta_e)) ** 2 / (4 * mu_e)), eta_e
    kappa_w = Polynomial.from_dict(data["proof"]["kappa_nonnegative"]["polynomial"])
    return (lambda a, b: float(kappa_w.evaluate(np.array([a, b]) - eta_e))), eta_e


SPIRAL_RATIO_BOUND = {"square": 2.0, "alternation": 2.0}
"""Measured certified / linearisation-threshold ratios: the designed square 3.536 / 2.699 = 1.31 (region around
the zero-dynamics target, x0 outside); the V <-> kappa alternation's kappa (the default since the escalation), with
x0 inside {W <= 1}: 6.845 / 2.042 = 3.35 with the linearisation's outer shape B only, 3.856 / 2.033 = 1.90 with the
kappa-shaped B (certify.gamma.composite._kappa_outer_shapes; our RK4 of ``_spiral_field`` from x0 converges for
gamma >= about 2.1)."""


def test_polynomial_kappa_gamma_min_is_sound_and_within_bound_of_the_linearisation_threshold():
    """nonlinear-spiral (polynomial kappa): the claim needs the equilibrium exponentially stable, so the smallest
    gamma above which the closed loop's Jacobian at the equilibrium is Hurwitz is a lower bound of the true
    threshold. results/ holds the designed square (kappa_alternations = 0) or, after the escalation, the
    alternation's kappa; the ratio bound is the kind's (``SPIRAL_RATIO_BOUND``)."""
    import json

    data = json.loads((Path(__file__).parents[2] / "results" / "nonlinear-spiral" / "certificate.json").read_text())
    kappa_ref, eta_e = _spiral_kappa(data)
    kind = "square" if "K" in data["kappa"] else "alternation"
    certified = float(data["gamma"]["gamma_min"])
    threshold = _linearisation_threshold(certified, kappa_ref, eta_e)
    print(f"nonlinear-spiral ({kind}): certified {certified:.4g}, linearisation threshold {threshold:.4g}, "
          f"ratio {certified / threshold:.3f}")
    assert certified >= threshold * (1 - 0.011) and certified / threshold <= SPIRAL_RATIO_BOUND[kind]
    assert kind == "square" or data["gamma"]["x0_in_region"] is True


def test_saturated_polynomial_kappa_gets_a_checked_composite():
    """spiral-saturated (issue 15 item 2): kappa = max(0, p), p = 2 - 20 eta1 + 4 eta2 (the file's [feedback]);
    the composite has two pieces {p >= 0}, {p <= 0} with SOS multipliers; gamma_min is re-checked from the file,
    tampering fails the check, and it is not below the linearisation threshold (the equilibrium has p > 0)."""
    import copy
    import json

    import certify as cf
    from certify.certificate.check import check_certificate
    from certify.gamma.checks import check_composite

    problem = cf.load_problem(Path(__file__).parents[2] / "tests/system/nonlinear_suite/spiral-saturated.toml")
    certificate = cf.certify(problem, validation=False)
    assert certificate.kappa["kind"] == "saturated-polynomial"
    data = json.loads(certificate.dumps())
    report = check_certificate(data)
    assert report.passed, report.failures()
    composite = data["gamma"]["composite"]
    assert [len(p["halfspace_multipliers"]) for p in composite["pieces"]] == [1, 1]
    import sympy

    from certify.gamma.closed_loop import kappa_expression

    simulated = kappa_expression(certificate, cf.analyze(problem))  # what simulations of the law use
    assert simulated.has(sympy.Max)  # max(0, p), not p
    eta_e = np.array(certificate.kappa["eta_e"])

    def kappa_ref(a, b):
        return max(0.0, 2 - 20 * a + 4 * b)

    assert kappa_ref(*eta_e) > 0
    certified = float(data["gamma"]["gamma_min"])
    threshold = _linearisation_threshold(certified, kappa_ref, eta_e)
    print(f"spiral-saturated: certified {certified:.4g}, linearisation threshold {threshold:.4g}, "
          f"ratio {certified / threshold:.3f}")
    assert certified >= threshold * (1 - 0.011) and certified / threshold <= 2.0
    tampers = {
        "multiplier dropped": lambda c: c["pieces"][1].pop("halfspace_multipliers"),
        "pieces swapped": lambda c: c["pieces"].reverse(),
        "half-set flipped": lambda c: c["pieces"][1].__setitem__("halfspaces", c["pieces"][0]["halfspaces"]),
        "saturated piece dropped": lambda c: c["pieces"].pop(),
    }
    for label, tamper in tampers.items():
        bad = copy.deepcopy(composite)
        tamper(bad)
        try:
            failed = [name for name, ok, _ in check_composite(bad) if not ok]
        except (KeyError, ValueError) as error:
            failed = [repr(error)]
        assert failed, label


def test_saturated_polynomial_kappa_in_one_dimension_against_the_hand_threshold():
    """cubic-user-kappa-regional: x1' = u, h = x1, z' = z + z^3 + x1, kappa = max(0, -3 z - 1/2), r = 1.
    By hand: mu = u + gamma x1 = kappa_gamma = (gamma/1) kappa, so x1' = -gamma x1 + gamma kappa(z). At the
    equilibrium (z_e the root of z^3 - 2 z - 1/2 in (-0.26, -0.25), kappa(z_e) > 0) the Jacobian is
    [[-gamma, -3 gamma], [1, 1 + 3 z_e^2]]: det = gamma (2 - 3 z_e^2) > 0, trace < 0 iff gamma > 1 + 3 z_e^2.
    The certified gamma_min must not be below that, and x0 (in the region) must converge (RK4 here)."""
    import json

    import certify as cf
    from certify.certificate.check import check_certificate

    problem = cf.load_problem(Path(__file__).parents[2] / "tests/system/nonlinear_suite/cubic-user-kappa-regional.toml")
    certificate = cf.certify(problem, validation=False)
    data = json.loads(certificate.dumps())
    assert certificate.kappa["kind"] == "saturated-polynomial" and check_certificate(data).passed
    roots = np.roots([1.0, 0.0, -2.0, -0.5])
    (z_e,) = [z.real for z in roots if abs(z.imag) < 1e-12 and -0.26 < z.real < -0.25]
    threshold = 1 + 3 * z_e**2
    certified = float(data["gamma"]["gamma_min"])
    print(f"cubic-user-kappa-regional: certified {certified:.4g}, hand threshold {threshold:.4g}, "
          f"ratio {certified / threshold:.3f}")
    assert threshold <= certified <= 2 * threshold
    assert data["gamma"]["x0_in_region"]
    x, dt = np.array(problem.x0, dtype=float), 1e-3

    def f(x):
        return np.array([-certified * x[0] + certified * max(0.0, -3 * x[1] - 0.5), x[1] + x[1] ** 3 + x[0]])

    x = _rk4_converges(f, x, dt, 60.0)
    assert abs(x[1] - z_e) < 1e-3


def _rk4_converges(f, x, dt: float = 1e-3, t_final: float = 60.0) -> np.ndarray:
    """RK4 of x' = f(x) from x; returns x(t_final)."""
    for _ in range(int(t_final / dt)):
        k1 = f(x)
        k2 = f(x + dt / 2 * k1)
        k3 = f(x + dt / 2 * k2)
        k4 = f(x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def test_alternated_kappa_composite_is_checked_sound_and_within_two():
    """nonlinear-spiral by default (kappa from the V <-> kappa alternation, >= 0 proved on a region only): the
    composite's outer set B is shaped by kappa >= 0 (issue 15 item 6), x0 lies in {W <= 1}, the certificate passes
    ``certify check`` and fails it with one number of B edited, gamma_min is not below the linearisation threshold
    (Jacobian of ``_spiral_field``, written by hand) and within 2 of it, and our RK4 from x0 at gamma_min converges."""
    import copy
    import json

    import certify as cf
    from certify.certificate.check import check_certificate

    from helpers import bundled_run

    problem = cf.load_problem(PROBLEMS / "nonlinear-spiral.toml")
    out, _, failures = bundled_run()  # this session's `certify run problems/nonlinear-spiral.toml --no-validation`
    assert not [f for f in failures if "nonlinear-spiral" in f]
    data = json.loads((out / "nonlinear-spiral" / "certificate.json").read_text())
    kappa_ref, eta_e = _spiral_kappa(data)
    assert "K" not in data["kappa"] and data["gamma"]["x0_in_region"] is True
    report = check_certificate(data)
    assert report.passed, report.failures()
    tampered = copy.deepcopy(data)
    tampered["gamma"]["composite"]["outer"]["M"][2][2] *= 0.9
    assert not check_certificate(tampered).passed
    certified = float(data["gamma"]["gamma_min"])
    threshold = _linearisation_threshold(certified, kappa_ref, eta_e)
    print(f"nonlinear-spiral (alternation, fresh): certified {certified:.4g}, linearisation threshold "
          f"{threshold:.4g}, ratio {certified / threshold:.3f}")
    assert certified >= threshold * (1 - 0.011) and certified / threshold <= SPIRAL_RATIO_BOUND["alternation"]
    f = _spiral_field(certified, kappa_ref, eta_e)
    x_end = _rk4_converges(f, np.array(problem.x0, dtype=float))
    assert np.abs(f(x_end)).max() < 1e-4 and abs(x_end[2] - eta_e[0]) < 1e-2 and abs(x_end[3] - eta_e[1]) < 1e-2
