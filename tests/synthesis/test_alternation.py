"""The V <-> multiplier alternation ([synthesis] alternations) on nonlinear-spiral: a larger certified region.

Truths: the zero dynamics eta1' = eta1/5 + eta2 + mu/25, eta2' = -eta1 - eta1^3/10 + eta2/5 under the
documented square design kappa = (2 mu_e - K (eta - eta_e))^2 / (4 mu_e) are integrated here by our own
RK4 on a grid of the domain box |eta_i| <= 1.5: the basin estimate is the grid cells that converge to eta_e.
The certified ellipse {(eta - eta_e)' P (eta - eta_e) <= rho} must lie in that basin (sampled), and the
alternation's record of volumes must grow monotonically, well beyond the first certificate's.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from certify.certificate.check import check_certificate
from certify.model.problem import problem_from_text
from certify.sos import Polynomial
from certify.synthesis.alternation import quadratic_P
from certify.synthesis.verdict import certify_problem

SPIRAL = Path(__file__).resolve().parents[2] / "problems" / "nonlinear-spiral.toml"


def _rk4_grid(f, points: np.ndarray, t_final: float, dt: float = 0.01) -> np.ndarray:
    y = points.copy()
    for _ in range(int(t_final / dt)):
        k1 = f(y)
        k2 = f(y + dt / 2 * k1)
        k3 = f(y + dt / 2 * k2)
        k4 = f(y + dt * k3)
        y = np.clip(y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), -1e3, 1e3)
    return y


def test_alternation_grows_the_spiral_region_inside_the_simulated_basin():
    text = SPIRAL.read_text() + "\n[synthesis]\nalternations = 8\nkappa_alternations = 0\n"  # the square kept
    data = json.loads(certify_problem(problem_from_text(text, source="nonlinear-spiral + alternations")).dumps())
    assert data["verdict"] == "certified" and check_certificate(json.loads(json.dumps(data))).passed
    record = data["proof"]["multipliers"]["alternation_volumes"]
    assert all(b > a for a, b in zip(record, record[1:])) and record[-1] >= 2 * record[0]
    kappa = data["kappa"]
    mu_e, K, eta_e = kappa["mu_e"], np.array(kappa["K"]), np.array(kappa["eta_e"])
    law = lambda e: (2 * mu_e - (e - eta_e) @ K) ** 2 / (4 * mu_e)
    f = lambda e: np.stack([e[:, 0] / 5 + e[:, 1] + law(e) / 25, -e[:, 0] - e[:, 0] ** 3 / 10 + e[:, 1] / 5], axis=1)
    V = Polynomial.from_dict(data["V"]["polynomial"])
    P, rho = quadratic_P(V, V.variables), data["region"]["rho"]
    certified_area = math.pi * rho / math.sqrt(np.linalg.det(P))
    axis = np.linspace(-1.5, 1.5, 61)
    grid = np.array([(a, b) for a in axis for b in axis])
    rng = np.random.default_rng(5)
    directions = rng.normal(size=(200, 2))
    directions /= np.sqrt(np.einsum("ij,jk,ik->i", directions, P, directions))[:, None]
    inside = eta_e + directions * math.sqrt(rho) * rng.uniform(0, 1, size=(200, 1))
    converged = np.linalg.norm(_rk4_grid(f, np.vstack([grid, inside]), 60.0) - eta_e, axis=1) < 1e-3  # one batch
    basin_area = converged[: len(grid)].mean() * 9.0
    assert np.all(converged[len(grid):])
    print(f"alternation: volumes {record[0]:.4g} -> {record[-1]:.4g}; certified area {certified_area:.4g}, "
          f"simulated basin in the box {basin_area:.4g} ({certified_area / basin_area:.2%})")
    assert certified_area < basin_area
