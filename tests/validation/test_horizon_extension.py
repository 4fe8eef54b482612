"""A state converging slowly to a non-zero equilibrium is not "unbounded" (certify.validation.horizon).

slow-approach: x1' = u, h = x1, x2' = (1 - x2)/5 (uncontrolled). By hand: x2(t) = 1 - (1 - x2(0)) e^{-t/5},
bounded for every input, so the fixed-input certificate (A_eta = -1/5) is right and no run can diverge. Over
t_final = 5 from x2(0) = 0, |x2| rises from 0.53 to 0.63 over the last quarter: the drift test alone called
that "still drifting", the filter "NOT bounded" and the certificate "inconclusive: internal inconsistency".
"""
from pathlib import Path

import numpy as np

from certify.model.problem import load_problem, problem_from_text
from certify.pipeline.run import run_problem
from certify.validation.horizon import EXTENSIONS, is_drift
from certify.validation.montecarlo import monte_carlo
from helpers import INTERNAL_STATE_PROBLEM

HERE = Path(__file__).parent / "problems"


def _x2(t: float, x20: float) -> float:
    return 1.0 - (1.0 - x20) * np.exp(-t / 5.0)


def test_a_slow_approach_stays_certified_and_bounded():
    assert _x2(5.0, 0.0) - _x2(3.75, 0.0) > 0.05  # the hand solution does rise over the last quarter
    outcome = run_problem(load_problem(HERE / "slow-approach.toml"))
    certificate = outcome.certificate
    assert certificate.verdict == "certified", certificate.reason
    run = certificate.validation["filter_from_x0"]
    assert run["bounded"] and "re-run over t = 20" in run["horizon_rule"]
    assert abs(run["final_state"][1] - _x2(run["t_final"], 0.0)) < 1e-6  # x2 is uncontrolled: the hand solution
    mc = certificate.validation["monte_carlo"]
    assert not mc["diverged"] and "alarm" not in certificate.validation


DRIFT = INTERNAL_STATE_PROBLEM.format(name="linear-drift", states='"x2"', f='"1/5"', g='["0"]',
                                      bounds="x2 = [-1000, 1000]", x0="0")
"""x2' = 1/5 whatever the input: x2(t) = x2(0) + t/5 by hand, unbounded and never leaving its wide box by t = 80."""


def test_a_true_drift_stays_undecided_over_the_longest_horizon():
    problem = problem_from_text(DRIFT, source="linear-drift.toml")
    starts = np.array([[0.5, 0.0], [1.0, -0.5]])
    result = monte_carlo(problem, "filter", inside_sampler=lambda _rng, count: starts[:count], runs=2,
                         extend_drifting=True)
    assert result.diverged and all(is_drift(reason) for reason in result.inside.reasons)
    assert all(f"over t = {5.0 * EXTENSIONS[-1]:.4g}" in reason for reason in result.inside.reasons)
    assert result.message.startswith("UNDECIDED")
    # x2 = x2(0) + t/5 by hand, over the longest horizon
    assert np.allclose(result.inside.final_state[:, 1], starts[:, 1] + 5.0 * EXTENSIONS[-1] / 5.0, atol=1e-9)


def test_without_extension_a_batch_is_judged_over_t_final_alone():
    problem = problem_from_text(DRIFT, source="linear-drift.toml")
    starts = np.array([[0.5, 0.0]])
    result = monte_carlo(problem, "filter", inside_sampler=lambda _rng, count: starts[:count], runs=1)
    assert is_drift(result.inside.reasons[0]) and "over t =" not in result.inside.reasons[0]
    assert np.allclose(result.inside.final_state[:, 1], 5.0 / 5.0, atol=1e-9)  # x2(5) = 1 by hand
