"""Parameter sweeps: the linear SISO verdict switches at a = 0; process pool, Dask, resume, gamma grids."""

from __future__ import annotations

import csv
import json

import pytest

import certify as cf
from certify.cli import main
from certify.errors import ProblemError
from certify.pipeline.sweep import parse_grid, run_sweep, variant

SISO = "problems/linear-siso-minphase.toml"
GRID = {"a": cf.grid(-2, 2, 9)}


@pytest.fixture(scope="module")
def siso():
    return cf.load_problem(SISO)


def _check_switch_at_zero(result) -> None:
    for point in result.points:
        a = point.values["a"]
        if a < 0:
            assert point.verdict == "certified", point
        elif a > 0:
            assert point.verdict == "refuted", point
    # a = 0: A_eta = 0 has the eigenvalue 0; mu >= 0 can never make eta decrease: not certified
    assert result.verdict_at(a=0.0) != "certified"
    (where, before, after), = result.switches()
    assert before == "certified" and where["a_low"] == -0.5 and where["a_high"] == 0.0


def test_parse_grid():
    assert parse_grid("a=-2:2:5") == ("a", [-2.0, -1.0, 0.0, 1.0, 2.0])
    assert parse_grid("gamma=1,2.5") == ("gamma", [1.0, 2.5])
    for bad in ("a", "a=1:2", "a=1:2:x", "a=1:2:0", "=3", "a=nan"):
        with pytest.raises(ProblemError):
            parse_grid(bad)


def test_gamma_variant_scales_the_profile(siso):
    assert [float(g) for g in variant(siso, {"gamma": 4.0}).gamma] == [4.0, 6.0]  # k = [6, 5]: gamma (2, 3)
    assert float(variant(siso, {"a": 0.5}).parameters["a"]) == 0.5
    with pytest.raises(ProblemError, match="not a \\[parameters\\] entry"):
        run_sweep(siso, {"b": [1.0]}, workers=0)


def test_linear_siso_switches_at_zero_in_process_and_resumes(siso, tmp_path):
    path = tmp_path / "a.csv"
    result = run_sweep(siso, GRID, workers=0, csv_path=path, figure_path=tmp_path / "a.png")
    _check_switch_at_zero(result)
    assert (tmp_path / "a.png").stat().st_size > 10_000
    rows = list(csv.DictReader(path.open()))
    assert [float(r["a"]) for r in rows] == GRID["a"]
    # interrupt: keep the header and 4 finished lines plus a torn one; resuming redoes only the rest
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(lines[:5]) + lines[5][:6])
    seen = []
    again = run_sweep(siso, GRID, workers=0, csv_path=path, progress=lambda done, total, p: seen.append(p.values["a"]))
    assert again.resumed == 4 and sorted(seen) == GRID["a"][4:]
    _check_switch_at_zero(again)
    assert len(list(csv.DictReader(path.open()))) == 9


def test_process_pool_cli(tmp_path, capsys):
    code = main(["sweep", SISO, "--param", "a=-2:2:5", "--out", str(tmp_path), "--workers", "2", "--json"])
    assert code == 0
    data = json.loads(capsys.readouterr().out)
    assert data["counts"]["certified"] == 2 and data["counts"]["refuted"] == 3
    assert data["switches"] == [{"between": {"a_low": -1.0, "a_high": 0.0}, "from": "certified", "to": "refuted"}]
    assert (tmp_path / "linear-siso-minphase" / "sweep-a.png").exists()


def test_dask_local_cluster(tmp_path, capsys):
    distributed = pytest.importorskip("dask.distributed", reason="pip install 'dask[distributed]' (test extra)")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        code = main(["sweep", SISO, "--param", "a=-2:2:9", "--out", str(tmp_path), "--scheduler",
                     cluster.scheduler_address, "--quiet"])
        assert code == 0, capsys.readouterr().err
        out = capsys.readouterr().out
        assert "verdict changes from certified to refuted between a = -0.5 and 0" in out
        with distributed.Client(cluster) as client:  # an existing Client works too
            result = run_sweep(cf.load_problem(SISO), {"a": [-1.0, 0.0]}, scheduler=client)
    assert [p.verdict for p in result.points][0] == "certified" and result.verdict_at(a=0.0) != "certified"


def test_two_dimensional_sweep_with_gamma(siso, tmp_path):
    result = run_sweep(siso, {"a": [-1.0, 1.0], "gamma": [1.0, 5.0]}, workers=0, figure_path=tmp_path / "ag.png")
    assert [p.verdict for p in result.points] == ["certified", "certified", "refuted", "refuted"]
    assert (tmp_path / "ag.png").exists()
    assert "| a | gamma | verdict | gamma_min |" in result._repr_markdown_()


def test_cli_bad_input(capsys):
    assert main(["sweep", SISO, "--param", "zeta=1:2:3"]) == 2
    assert "cannot sweep 'zeta'" in capsys.readouterr().err
    assert main(["sweep", SISO, "--param", "a=1:2:3", "--param", "a=1,2"]) == 2
