"""Figures: files are written, with one panel per signal, and the paper figures exist."""

import pytest

from certify.report.figures import Signal, paper_figures, plot_comparison
from certify.model.problem import load_problem
from certify.validation.simulate import simulate


@pytest.fixture(scope="module")
def siso():
    return load_problem("problems/linear-siso-nonminphase.toml")


def test_plot_comparison_writes_a_png(siso, tmp_path):
    runs = [simulate(siso, "reference", t_final=2.0, dt=0.01), simulate(siso, "filter", t_final=2.0, dt=0.01)]
    path = plot_comparison(runs, ["unfiltered", "filtered"], tmp_path / "a" / "cmp.png", "test",
                           [Signal("state", "x1", "x1", lines=((0.0, "0"),)), Signal("input", "u", "u"),
                            Signal("eta", 0, "eta"), Signal("h", None, "h"), Signal("mu", None, "mu")])
    assert path.exists() and path.stat().st_size > 10_000
    with pytest.raises(ValueError):
        plot_comparison(runs, ["one"], tmp_path / "b.png")


def test_paper_figure_for_a_bundled_problem(siso, tmp_path):
    paths = paper_figures(siso, tmp_path, t_final=3.0)
    assert [p.name for p in paths] == ["linear-sys-ex.png"]
    assert paths[0].parent == tmp_path / "linear-siso-nonminphase"
    assert paths[0].stat().st_size > 10_000


def test_paper_figures_unknown_problem(tmp_path):
    from certify.model.problem import make_problem

    problem = make_problem(name="other", states=["x1", "x2"], inputs=["u"], f=["x2", "0"], g=[["0"], ["1"]],
                           h="x1", k=[1])
    with pytest.raises(KeyError):
        paper_figures(problem, tmp_path)
