"""A sweep over an input bound records filter feasibility per point: the threshold by hand is u_max = 4.

problems/linear-siso-bounded.toml: mu_max = u_max + 6 x1 + 5 x2 on the cascade's safe set S_phi =
{x1 >= 0, phi_2 = 2 x1 + x2 >= 0} within the domain (x1 in [0, 2], x2 in [-2, 2]):
mu_max - 3 phi_2 = u_max + 2 x2 >= u_max - 4, attained at (1, -2) (phi_2 = 0), so the minimum is u_max - 4.
(On the larger S = {x1 >= 0} it would be u_max - 10 at (0, -2), a state outside S_phi.)
"""

import csv
import math

from certify.model.problem import load_problem
from certify.pipeline.sweep import run_sweep
from helpers import PROBLEMS


def test_feasibility_switches_at_the_hand_threshold(tmp_path):
    problem = load_problem(PROBLEMS / "linear-siso-bounded.toml")
    result = run_sweep(problem, {"u_max": [3.9, 4.0]}, workers=0, csv_path=tmp_path / "s.csv",
                       figure_path=tmp_path / "s.png")
    assert [p.feasibility for p in result.points] == ["refuted", "certified"]
    assert [p.verdict for p in result.points] == ["certified", "certified"]  # min phase ignores the bound
    rows = list(csv.DictReader((tmp_path / "s.csv").open()))
    assert [r["feasibility"] for r in rows] == ["refuted", "certified"]
    assert (tmp_path / "s.png").stat().st_size > 0
    again = run_sweep(problem, {"u_max": [3.9, 4.0]}, workers=0, csv_path=tmp_path / "s.csv")
    assert again.resumed == 2 and [p.feasibility for p in again.points] == ["refuted", "certified"]


def test_the_admissible_gamma_max_follows_the_hand_threshold(tmp_path):
    """From x0 the law mu = kappa needs u(x0) = 0.375 g^2 + 5 g (tests/gamma/test_bounded_full_state.py), so no gamma
    above (-5 + sqrt(25 + 1.5 u_max)) / 0.75 is admissible: 0.389 for u_max = 2, 1.108 for 6, 2.077 for 12. The sweep
    reports the top of the exact continuum, which lies above the last admissible grid gamma 0.125 * 2^k (0.25, 1, 2)
    and below the hand threshold."""
    problem = load_problem(PROBLEMS / "linear-siso-bounded.toml")
    result = run_sweep(problem, {"u_max": [2.0, 6.0, 12.0]}, workers=0, csv_path=tmp_path / "s.csv")
    thresholds = [(-5 + math.sqrt(25 + 1.5 * u)) / 0.75 for u in (2.0, 6.0, 12.0)]
    tops = [p.gamma_max_bounded for p in result.points]
    assert all(grid < top < threshold and top > 0.84 * threshold
               for grid, top, threshold in zip([0.25, 1.0, 2.0], tops, thresholds)), (tops, thresholds)
    rows = list(csv.DictReader((tmp_path / "s.csv").open()))
    assert [float(r["gamma_max_bounded"]) for r in rows] == tops
    # the interval's lower end is the grid's first gamma, 2^-4 gamma_ref with gamma_ref = 2 (k = [6, 5]: gamma = (2, 3))
    # and without bounds gamma does not matter (fixed input): the figure must not draw a threshold
    assert [p.gamma_lo_bounded for p in result.points] == [0.125] * 3
    assert [p.gamma_grid_low for p in result.points] == [0.125] * 3
    assert [r["gamma_matters"] for r in rows] == ["False"] * 3
    again = run_sweep(problem, {"u_max": [2.0, 6.0, 12.0]}, workers=0, csv_path=tmp_path / "s.csv")
    assert [p.gamma_max_bounded for p in again.points] == tops
    assert [(p.gamma_lo_bounded, p.gamma_matters) for p in again.points] == [(0.125, False)] * 3
