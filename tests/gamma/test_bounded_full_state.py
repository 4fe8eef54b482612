"""The full state under input bounds: the admissible gammas of linear-siso-bounded (certify/gamma/bounded.py).

Truths by hand and by a small RK4 integrator written here. The law mu = kappa_gamma with the profile
(1, 1.5) at gamma_1 = g: k = (1.5 g^2, 2.5 g), kappa_gamma = 7.5 (g / 2)^2, L_f^2 h = 0, so
u = kappa_gamma - k1 x1 - k2 x2 and x1'' = u, independent of x3. From x0 = (1, -2, 20) the input
starts at u(x0) = 0.375 g^2 + 5 g and (the loop is overdamped) that is its largest magnitude (checked by
the integrator), so the law needs more than u_max iff 0.375 g^2 + 5 g > u_max: for u_max = 1.5 above
g = 0.2936, for u_max = 12 above g = 2.076. The certified interval must lie below these thresholds and
(on the grid 0.125 * 2^k) reach the grid point just below them.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from certify.analysis.normal_form import normal_form
from certify.gamma.bounded import bounded_full_state
from certify.model.problem import load_problem
from certify.synthesis.verdict import certify_problem
from helpers import PROBLEMS


def largest_input(g: float, t_final: float = 200.0, dt: float = 1e-3) -> float:
    """max |u(t)| of the law mu = kappa_gamma from x0 (own RK4 on x1' = x2, x2' = u)."""
    k1, k2, kappa = 1.5 * g * g, 2.5 * g, 7.5 * (g / 2) ** 2

    def flow(x):
        return np.array([x[1], kappa - k1 * x[0] - k2 * x[1]])

    x, largest = np.array([1.0, -2.0]), 0.0
    for _ in range(int(t_final / dt)):
        largest = max(largest, abs(kappa - k1 * x[0] - k2 * x[1]))
        a = flow(x)
        b = flow(x + dt / 2 * a)
        c = flow(x + dt / 2 * b)
        d = flow(x + dt * c)
        x = x + dt / 6 * (a + 2 * b + 2 * c + d)
    return largest


def threshold(u_max: float) -> float:
    """The g with 0.375 g^2 + 5 g = u_max (the hand threshold above which x0 needs more than u_max)."""
    return (-5 + math.sqrt(25 + 1.5 * u_max)) / 0.75


@pytest.mark.parametrize("u_max, interval", [(1.5, [0.125, 0.25]), (12.0, [0.125, 2.0])])
def test_the_admissible_gammas_are_below_the_hand_threshold(u_max, interval):
    problem = load_problem(PROBLEMS / "linear-siso-bounded.toml", {"u_max": u_max})
    nf = normal_form(problem)
    entry = bounded_full_state(nf, certify_problem(problem, nf=nf))
    assert entry["gamma_interval"] == interval
    assert interval[1] < threshold(u_max) < 2 * interval[1]  # the next grid gamma is truly inadmissible
    for g in interval:
        assert largest_input(g) <= u_max  # the integrator agrees at both ends
    assert largest_input(2 * interval[1], t_final=20.0) > u_max
    claimed = [s for s in entry["steps"] if s["outcome"] == "admissible"]
    assert [s["gamma"] for s in claimed] == [g for g in entry["grid"] if interval[0] <= g <= interval[1]]


def test_the_largest_input_is_the_initial_one():
    for g in (0.25, 1.0):
        assert largest_input(g, t_final=50.0) == pytest.approx(0.375 * g * g + 5 * g, rel=1e-12)
