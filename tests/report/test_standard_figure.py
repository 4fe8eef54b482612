"""The standard figure: filter-active intervals and the reference along the run, checked against hand values."""

from __future__ import annotations

import numpy as np

from certify.report.standard_figure import active_intervals, filter_activity, reference_along, standard_figure
from certify.validation.simulate import simulate

from helpers import bundled


def test_active_intervals_are_the_runs_of_true():
    t = np.arange(7.0)
    flags = np.array([False, True, True, False, False, True])
    assert active_intervals(t, flags) == [(1.0, 3.0), (5.0, 6.0)]
    assert active_intervals(t, np.zeros(6, dtype=bool)) == []


def test_filter_activity_is_a_relative_gap():
    u_ref = np.array([[1.0], [1.0], [0.0]])
    u = np.array([[1.0], [1.5], [1e-9]])
    assert filter_activity(u, u_ref).tolist() == [False, True, False]


def test_reference_is_evaluated_on_the_run_and_the_figure_is_written(tmp_path):
    problem = bundled("nonlinear-spiral")  # reference u = -2 x1 - 2 x2 (the problem file)
    run = simulate(problem, "filter", t_final=6.0)
    u_ref = reference_along(problem, run)
    x = run.x[: len(run.u)]
    assert np.allclose(u_ref[:, 0], -2 * x[:, 0] - 2 * x[:, 1])
    active = filter_activity(run.u, u_ref)
    # h = x1 starts at 0.2 > 0 with the reference pulling it down: the filter is idle at first, then acts
    assert not active[0] and active.any()
    path = standard_figure(problem, run, tmp_path / "figure.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
