""""bounded" is never said of a growing oscillation (issue 13, symptom 5).

Truths come from outside certify: hand-made trajectories whose envelope is known in closed form,
and the focus problems in tests/validation/problems/, integrated here with scipy's solve_ivp.
"""

from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from certify.model.problem import load_problem
from certify.validation.montecarlo import monte_carlo
from certify.validation.simulate import growing_envelope, simulate, window_extremes

HERE = Path(__file__).parent / "problems"
T = np.linspace(0.0, 30.0, 30001)


def _grows(x: np.ndarray) -> bool:
    centres = np.array([part.mean() for part in np.array_split(T, 8)])
    lows, highs = window_extremes(x[:, None])
    return growing_envelope(centres, lows[:, 0], highs[:, 0], scale=1.0) is not None


@pytest.mark.parametrize("name, trajectory, grows", [
    ("growing sinusoid", 0.36 * np.exp(0.3 * T) * np.sin(T), True),
    ("growing fast oscillation", 0.01 * np.exp(0.1 * T) * np.sin(7 * T), True),
    ("decaying sinusoid", np.exp(-0.2 * T) * np.sin(T), False),
    ("bounded limit cycle", 2.0 + np.sin(T), False),
    ("limit cycle with a slow period", np.sin(0.7 * T + 1.0), False),
    ("growing oscillation around an offset", 5.0 + 0.1 * np.exp(0.2 * T) * np.sin(2 * T), True),
    ("slow linear drift (the drift test's case, not an envelope)", 0.05 * T, False),
    ("slow saturating approach", 1 - np.exp(-T / 10), False),
    ("very slow approach to a nonzero value", 10 * (1 - np.exp(-T / 50)), False),
    ("converged round-off noise", 1e-12 * np.random.default_rng(0).normal(size=T.size) * (1 + T), False),
])
def test_window_envelope_on_hand_made_trajectories(name, trajectory, grows):
    assert _grows(trajectory) is grows, name


def _truth(sigma: float, x0, t_final: float = 30.0) -> np.ndarray:
    """The closed loop of the focus problems, by hand: the filter is inactive, u = -x (see the files)."""
    def rhs(_t, y):
        x, e1, e2 = y
        return [-x, sigma * e1 + e2 + x, -e1 + sigma * e2]

    solution = solve_ivp(rhs, (0.0, t_final), x0, method="DOP853", rtol=1e-10, atol=1e-12, dense_output=True)
    return solution.sol(T[T <= t_final]).T


@pytest.mark.parametrize("name, sigma, bounded", [("focus-growing", 0.2, False), ("focus-centre", 0.0, True),
                                                   ("focus-decaying", -0.2, True)])
def test_focus_problems_against_scipy(name, sigma, bounded):
    problem = load_problem(HERE / f"{name}.toml")
    truth = _truth(sigma, problem.x0)
    eta_norm = np.linalg.norm(truth[:, 1:], axis=1)
    late, middle = eta_norm[T > 25].max(), eta_norm[(T > 14) & (T < 16)].max()
    if bounded:
        assert late < 1.1 * max(middle, 0.5)            # the truth: no growth over the second half
    else:
        assert late > 10 * middle                      # the truth: the envelope grows ...
        assert np.sum(np.diff(np.sign(truth[T > 15, 1])) != 0) >= 4   # ... and oscillates
    run = simulate(problem, "filter")
    assert run.bounded is bounded, run.bounded_reason
    if not bounded:
        assert "growing oscillation" in run.bounded_reason and "envelope x" in run.bounded_reason
        assert not run.blew_up                         # it is the envelope test that says so, not a blow-up
    # the same trajectory as scipy's, up to the sampled (held) control: O(dt) = 1e-3 relative
    assert np.all(np.abs(run.x[::1000] - truth[::1000]) <= 1e-2 * (1 + np.abs(truth[::1000])))


@pytest.mark.parametrize("name, sigma, bounded", [("focus-growing", 0.2, False), ("focus-centre", 0.0, True)])
def test_monte_carlo_applies_the_envelope_test(name, sigma, bounded):
    problem = load_problem(HERE / f"{name}.toml")
    starts = np.array([[1.0, 0.3, 0.0], [0.5, -0.2, 0.4], [2.0, 0.1, -0.1]])
    for start in starts:                              # the truth, by scipy: growth over the second half, or none
        eta = np.linalg.norm(_truth(sigma, start)[:, 1:], axis=1)
        assert (eta[T > 25].max() > 10 * eta[(T > 14) & (T < 16)].max()) is not bounded
    batch = monte_carlo(problem, "filter", inside_sampler=lambda _rng, count: starts[:count], runs=len(starts))
    assert bool(batch.inside.bounded.all()) is bounded and not batch.inside.blew_up.any()
    if not bounded:
        # the batch's drift test (no monotonicity asked) or its envelope test, whichever fires first
        assert all(("drifting" in reason or "growing envelope" in reason) and " e" in reason
                   for reason in batch.inside.reasons)
