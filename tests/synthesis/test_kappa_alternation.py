"""The V <-> kappa alternation ([synthesis] kappa_alternations): larger certified regions, truths set outside certify.

* cubic-designed-alternation (z' = z + z^3 + mu): in one dimension a certificate's truth is a sign analysis
  done here with numpy's polynomial roots: the closed loop F = z + z^3 + kappa has no zero in the certified
  interval but z_e, F > 0 left of it and < 0 right of it, and kappa >= 0 on the interval. The one-shot search
  (the designed square) certifies an interval without eta(x0) = -0.6; the alternation's contains it.
* nonlinear-spiral: our own RK4 of eta1' = eta1/5 + eta2 + kappa/25, eta2' = -eta1 - eta1^3/10 + eta2/5 under
  the certified kappa: sampled states of the certified ellipse converge with kappa >= 0 along the way; the
  basin estimate is the grid of the domain box whose trajectories do so. The region (V <= 0.00485 before)
  grows by two orders of magnitude and contains eta(x0) = (0.1, 0.1). This is the default: the bundled file has
  no [synthesis] table, and ``kappa_alternations = 0`` gives the designed square's certificate.
* the default escalates by itself (``kappa_alternations`` unset): on both problems it runs the alternation
  because eta(x0) lies outside the designed square's region (the sign analysis / the ellipse test above say
  so), and the certificate says why; with eta(x0) inside the square's interval it keeps the square; when the
  alternation finds nothing in its budget the square's certificate stands unchanged but for a note (monotone).
* tampering with the result (kappa, rho, the kappa >= 0 proof) breaks ``certify check``; the settings are
  validated like the other [synthesis] keys.
"""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import numpy as np
import pytest

from certify.certificate.check import check_certificate
from certify.errors import ProblemError
from certify.model.problem import problem_from_text
from certify.model.synthesis_settings import AUTO_KAPPA_ALTERNATIONS, parse_synthesis
from certify.sos import Polynomial
from certify.synthesis.alternation import quadratic_P
from certify.synthesis.settings import Search
from certify.synthesis.verdict import certify_problem

from helpers import polynomial_values, shared_certificate, spiral_one_shot

ROOT = Path(__file__).resolve().parents[2]
CUBIC = ROOT / "tests" / "system" / "nonlinear_suite" / "cubic-designed-alternation.toml"
SPIRAL = ROOT / "problems" / "nonlinear-spiral.toml"


def _certificate(text: str, source: str) -> dict:
    return json.loads(certify_problem(problem_from_text(text, source=source)).dumps())


@pytest.fixture(scope="module")
def cubic() -> tuple[dict, dict]:
    text = CUBIC.read_text()
    return (_certificate(text.replace("kappa_alternations = 8", "kappa_alternations = 0"), "cubic one-shot"),
            _certificate(text, CUBIC.name))


@pytest.fixture(scope="module")
def spiral() -> tuple[dict, dict]:
    """(kappa_alternations = 0, the default): the bundled file has no [synthesis] table."""
    return (json.loads(shared_certificate(spiral_one_shot()).dumps()), _certificate(SPIRAL.read_text(), SPIRAL.name))


def _kappa_coefficients(data: dict) -> np.ndarray:
    """kappa(z) of a 1-D certificate as numpy polynomial coefficients (highest first), from its w polynomial."""
    kappa_w = Polynomial.from_dict(data["proof"]["kappa_nonnegative"]["polynomial"]) if "kappa_nonnegative" in \
        data["proof"] else None
    z_e = data["eta_e"][0]
    if kappa_w is None:  # the designed square: (2 mu_e - K (z - z_e))^2 / (4 mu_e)
        mu_e, K = data["kappa"]["mu_e"], data["kappa"]["K"][0]
        return np.polymul([-K, 2 * mu_e + K * z_e], [-K, 2 * mu_e + K * z_e]) / (4 * mu_e)
    in_w = np.array([float(kappa_w.evaluate(np.array([x]))) for x in (-1.0, 0.0, 1.0, 2.0, 3.0)])
    coefficients_w = np.polyfit([-1.0, 0.0, 1.0, 2.0, 3.0], in_w, kappa_w.degree)
    return np.polyval(np.poly1d(coefficients_w), np.poly1d([1.0, -z_e])).coeffs  # w = z - z_e


def _interval(data: dict) -> tuple[float, float]:
    V = Polynomial.from_dict(data["V"]["polynomial"])
    radius = math.sqrt(data["region"]["rho"] / quadratic_P(V, V.variables)[0, 0])
    return data["eta_e"][0] - radius, data["eta_e"][0] + radius


def _sign_analysis(data: dict) -> tuple[float, float]:
    """The certified interval after checking its truth by the sign analysis of the module docstring."""
    low, high = _interval(data)
    kappa = _kappa_coefficients(data)
    F = np.polyadd([1.0, 0.0, 1.0, 0.0], kappa)  # z^3 + z + kappa(z)
    z_e = data["eta_e"][0]
    assert abs(np.polyval(F, z_e)) < 1e-9
    for roots, what in ((np.roots(F), "F"), (np.roots(kappa) if len(kappa) > 1 else [], "kappa")):
        real = [r.real for r in roots if abs(r.imag) < 1e-12 and low <= r.real <= high]
        assert all(abs(r - z_e) < 1e-6 for r in real) if what == "F" else not real, (what, real)
    grid = np.linspace(low, high, 2001)
    assert np.all(np.polyval(F, grid[grid < z_e - 1e-9]) > 0) and np.all(np.polyval(F, grid[grid > z_e + 1e-9]) < 0)
    assert np.all(np.polyval(kappa, grid) >= 0)
    return low, high


def test_cubic_alternation_certifies_an_interval_with_x0_the_one_shot_does_not(cubic):
    one_shot, alternated = cubic
    for data in cubic:
        assert data["verdict"] == "certified" and check_certificate(copy.deepcopy(data)).passed
    before, after = _sign_analysis(one_shot), _sign_analysis(alternated)
    z0 = -0.6
    assert not before[0] <= z0 <= before[1] and after[0] <= z0 <= after[1]
    assert after[1] - after[0] > 5 * (before[1] - before[0])
    assert alternated["kappa"]["alternation"]["target_inside"] is True
    record = alternated["proof"]["multipliers"]["alternation_volumes"]
    assert all(b > a for a, b in zip(record, record[1:]))
    print(f"cubic: one-shot interval [{before[0]:.4f}, {before[1]:.4f}], alternation [{after[0]:.4f}, {after[1]:.4f}]")


def _rk4(f, y: np.ndarray, t_final: float, dt: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """Our own RK4 of y' = f(y) for many states at once: (final states, min of kappa along the way)."""
    low = np.full(len(y), np.inf)
    for _ in range(int(t_final / dt)):
        k1 = f(y)
        k2 = f(y + dt / 2 * k1)
        k3 = f(y + dt / 2 * k2)
        k4 = f(y + dt * k3)
        y = np.clip(y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), -1e3, 1e3)
        low = np.minimum(low, f.kappa(y))
    return y, low


class _Spiral:
    """The spiral's zero dynamics under a certificate's kappa (the kappa from the certificate's numbers)."""

    def __init__(self, data: dict) -> None:
        self.eta_e = np.array(data["eta_e"])
        record = data["proof"].get("kappa_nonnegative")
        if record is not None:  # evaluated here (helpers.polynomial_values), a batch of states at once
            self.kappa_w = polynomial_values(record["polynomial"])
        else:
            mu_e, K = data["kappa"]["mu_e"], np.array(data["kappa"]["K"])
            self.kappa_w = None
            self.square = lambda w: (2 * mu_e - w @ K) ** 2 / (4 * mu_e)

    def kappa(self, eta: np.ndarray) -> np.ndarray:
        w = eta - self.eta_e
        return self.kappa_w(w) if self.kappa_w is not None else self.square(w)

    def __call__(self, eta: np.ndarray) -> np.ndarray:
        e1, e2 = eta[:, 0], eta[:, 1]
        return np.stack([e1 / 5 + e2 + self.kappa(eta) / 25, -e1 - e1**3 / 10 + e2 / 5], axis=1)


def _ellipse(data: dict):
    V = Polynomial.from_dict(data["V"]["polynomial"])
    P, rho = quadratic_P(V, V.variables), data["region"]["rho"]
    return P, rho, math.pi * rho / math.sqrt(np.linalg.det(P))


def test_spiral_alternation_grows_the_region_to_contain_x0_inside_the_simulated_basin(spiral):
    one_shot, alternated = spiral
    assert alternated["verdict"] == "certified" and check_certificate(copy.deepcopy(alternated)).passed
    eta0 = np.array([0.1, 0.1])  # eta = (x3, x4) of [simulation] x0
    areas = []
    for data in spiral:
        P, rho, area = _ellipse(data)
        d = eta0 - np.array(data["eta_e"])
        areas.append((area, float(d @ P @ d) <= rho))
    (before, x0_before), (after, x0_after) = areas
    assert not x0_before and x0_after and after > 50 * before
    flow = _Spiral(alternated)
    P, rho, _ = _ellipse(alternated)
    rng = np.random.default_rng(11)
    directions = rng.normal(size=(300, 2))
    directions /= np.sqrt(np.einsum("ij,jk,ik->i", directions, P, directions))[:, None]
    starts = flow.eta_e + directions * math.sqrt(rho) * np.sqrt(rng.uniform(0, 1, size=(300, 1)))
    axis = np.linspace(-1.5, 1.5, 41)
    grid = np.array([(a, b) for a in axis for b in axis])
    final, low = _rk4(flow, np.vstack([starts, eta0, grid]), 60.0)  # one batch: the rows are independent
    ok = (np.linalg.norm(final - flow.eta_e, axis=1) < 1e-3) & (low >= 0)
    assert np.all(ok[:301])
    basin = float(np.mean(ok[301:])) * 9.0
    print(f"spiral: certified area {before:.4g} (one-shot) -> {after:.4g} (alternation); simulated basin of the "
          f"alternation's kappa (kappa >= 0 along the way) in the box {basin:.4g} ({after / basin:.1%})")
    assert after <= basin


def _escalated(data: dict) -> dict:
    """The alternation log of a certificate the default escalated, after checking that it says why."""
    log = data["kappa"]["alternation"]
    assert log["automatic"] is True and "outside the region of the first V" in log["trigger"]
    assert log["first"]["target_inside"] is False and log["final"]["volume"] > log["first"]["volume"]
    assert any(n.startswith("synthesis escalation: eta(x0)") and "eta(x0) inside" in n for n in data["notes"])
    return log


def test_spiral_default_escalates_and_says_why(spiral):
    one_shot, default = spiral
    assert "K" in one_shot["kappa"] and "alternation" not in one_shot["kappa"]
    assert not any("escalation" in n for n in one_shot["notes"])
    log = _escalated(default)
    assert log["first"]["rho"] == pytest.approx(one_shot["region"]["rho"])


def test_cubic_default_escalates_like_the_explicit_setting():
    text = CUBIC.read_text().replace("kappa_alternations = 8\n", "")
    data = _certificate(text, "cubic, kappa_alternations unset")
    assert data["verdict"] == "certified" and check_certificate(copy.deepcopy(data)).passed
    _escalated(data)
    low, high = _sign_analysis(data)
    assert low <= -0.6 <= high


def test_cubic_default_keeps_the_square_when_it_contains_x0():
    """x0 = (0.25, -0.05): eta(x0) = -0.05 lies in the square's interval [-0.0997, 0] (the first test's sign
    analysis), so the default does not escalate and gives the explicit 0's certificate."""
    text = CUBIC.read_text().replace("kappa_alternations = 8\n", "").replace("x0 = [0.25, -0.6]", "x0 = [0.25, -0.05]")
    data = _certificate(text, "cubic, x0 inside the square's interval")
    assert data["verdict"] == "certified" and "K" in data["kappa"] and "alternation" not in data["kappa"]
    assert not any("escalation" in n for n in data["notes"])
    low, high = _sign_analysis(data)
    assert low <= -0.05 <= high


def test_the_first_certificate_stands_when_the_alternation_finds_nothing(cubic):
    """A budget spent before the first equilibrium: the escalation is tried and recorded, the square kept."""
    text = CUBIC.read_text().replace("kappa_alternations = 8", "alternation_time = 1e-9")
    data = _certificate(text, "cubic, no alternation time")
    one_shot = cubic[0]
    assert data["verdict"] == "certified" and data["kappa"]["K"] == one_shot["kappa"]["K"]
    assert data["region"]["rho"] == one_shot["region"]["rho"] and _interval(data) == _interval(one_shot)
    assert any("escalation" in n and "the designed square's certificate is kept" in n for n in data["notes"])


def _fails(data: dict, mutate) -> bool:
    tampered = copy.deepcopy(data)
    mutate(tampered)
    return not check_certificate(tampered).passed


def test_tampered_alternation_certificates_fail_the_check(cubic, spiral):
    for data in (cubic[1], spiral[1]):
        assert "K" not in data["kappa"] and "kappa_nonnegative" in data["proof"]
        assert _fails(data, lambda d: d["region"].update(rho=d["region"]["rho"] * 1.5))
        assert _fails(data, lambda d: d["proof"].pop("kappa_nonnegative"))
        assert _fails(data, lambda d: d["kappa"].update(expression=d["kappa"]["expression"] + " + 0.01"))
        assert _fails(data, lambda d: d["proof"]["kappa_nonnegative"].update(rho=d["region"]["rho"] * 0.5))
        assert _fails(data, lambda d: d["kappa"].update(K=[0.0] * len(d["eta_e"]), mu_e=d["mu_e"]))


def test_alternation_settings_are_validated():
    def fail(key: str, message: str) -> Exception:
        return ProblemError(message, where="test", key=key)

    unset, zero = parse_synthesis({}, fail), parse_synthesis({"kappa_alternations": 0}, fail)
    assert unset.kappa_alternations is None and zero.kappa_alternations == 0  # automatic vs never
    assert (Search(unset).kappa_automatic, Search(unset).kappa_rounds) == (True, AUTO_KAPPA_ALTERNATIONS)
    assert (Search(zero).kappa_automatic, Search(zero).kappa_rounds) == (False, 0)
    assert "when the designed square's region misses eta(x0)" in unset.describe()
    assert "V-kappa" not in zero.describe()
    settings = parse_synthesis({"kappa_alternations": 3, "kappa_degree": 3, "alternation_time": 5}, fail)
    assert (settings.kappa_alternations, settings.kappa_degree, settings.alternation_time) == (3, 3, 5.0)
    assert "3 V-kappa alternation rounds" in settings.describe()
    for bad in ({"kappa_alternations": -1}, {"kappa_alternations": 1.5}, {"kappa_degree": 0}, {"kappa_degree": 5},
                {"kappa_degree": True}, {"alternation_time": 0}, {"alternation_time": float("nan")}):
        with pytest.raises(ProblemError) as error:
            parse_synthesis(bad, fail)
        assert f"synthesis.{next(iter(bad))}" in str(error.value) or error.value.key == f"synthesis.{next(iter(bad))}"
