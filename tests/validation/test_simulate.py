"""Closed-loop runs reproduce the paper's Sections V-VI; casadi agrees with scipy; Monte Carlo."""

import json
import math

import numpy as np
import pytest

from certify.cli import main
from certify.validation.montecarlo import box_sampler, monte_carlo
from certify.model.problem import load_problem
from certify.validation.simulate import compare, simulate

THETA_MAX = math.pi / 3


@pytest.fixture(scope="module")
def problems():
    names = ["linear-siso-minphase", "linear-siso-nonminphase", "cartpole-drag", "linear-mimo", "cartpole-mimo"]
    return {name: load_problem(f"problems/{name}.toml") for name in names}


def test_linear_minphase_both_converge_and_filter_keeps_x1(problems):
    p = problems["linear-siso-minphase"]
    ref, cbf = simulate(p, "reference"), simulate(p, "filter")
    for run in (ref, cbf):
        assert run.converged and run.bounded
        assert run.final_state == pytest.approx([1.25, 0.0, 3.75], abs=1e-4)
        assert run.distance_to_equilibrium < 1e-4
    assert ref.min_h < 0                      # the unfiltered LQR dips below x1 = 0 from this x0
    assert cbf.min_h >= -1e-9 and cbf.safe     # the filter keeps x1 >= 0
    assert np.sum(cbf.mu < 1e-9) > 100         # ... and it really intervened (barrier constraint active)
    assert cbf.state("x3")[-1] == pytest.approx(3.75, abs=1e-4)   # the paper's eta = x3 -> eta_e = 3.75


def test_linear_nonminphase_filter_blows_up(problems):
    p = problems["linear-siso-nonminphase"]
    ref, cbf = simulate(p, "reference"), simulate(p, "filter")
    assert ref.converged and ref.final_state == pytest.approx([1.25, 0.0, -3.75], abs=1e-4)
    assert cbf.min_h >= -1e-9
    assert cbf.blew_up and not cbf.bounded and cbf.t_final < p.t_final
    assert any(e.startswith("blow-up") and "x3" in e for e in cbf.events)
    assert abs(cbf.state("x3")[-1]) > 1e5 and abs(cbf.state("x1")[-1]) < 1e-6


def test_cartpole_drag_needs_large_gamma(problems):
    p = problems["cartpole-drag"]
    runs = {"baseline": simulate(p, "baseline", t_final=12.0),
            "gamma=2": simulate(p, "minphase", gamma=2.0, t_final=12.0),
            "gamma=10": simulate(p, "minphase", gamma=10.0, t_final=12.0)}
    for run in runs.values():
        assert np.max(np.abs(run.state("theta"))) <= THETA_MAX + 1e-6
        assert run.safe
    assert not runs["baseline"].bounded and "drifting" in runs["baseline"].bounded_reason
    assert not runs["gamma=2"].bounded
    assert runs["gamma=10"].bounded and runs["gamma=10"].converged
    assert runs["gamma=10"].distance_to_equilibrium < 1e-4
    # the gamma = 10 run converges to theta = 0, the singular set: reported, the law stays finite
    events = [e for e in runs["gamma=10"].events if e.startswith("singular control")]
    assert events and "no clamping" in events[0]
    assert runs["gamma=10"].min_lglf < 1e-3
    assert np.max(np.abs(runs["gamma=10"].u)) < 20


def test_linear_mimo_equality_keeps_eta_bounded(problems):
    p = problems["linear-mimo"]
    plain = simulate(p, "plain", t_final=12.0)
    designed = simulate(p, "filter", t_final=12.0, dt=0.002)
    assert not plain.bounded and plain.state("x3")[-1] > 1e4   # blows up (|x3| > 1e6) at t = 13.8 s
    assert designed.bounded and designed.min_h >= -1e-7
    assert np.max(np.abs(designed.state("x3"))) < 2


def test_cartpole_mimo_clf_cbf_qp(problems):
    p = problems["cartpole-mimo"]
    ref = simulate(p, "reference", t_final=10.0)
    plain = simulate(p, "plain", t_final=10.0)
    clf = simulate(p, "clf-cbf-qp", t_final=10.0, dt=0.002)
    assert np.max(ref.state("theta")) > THETA_MAX and not ref.safe
    assert np.max(plain.state("theta")) <= THETA_MAX + 1e-6 and plain.safe
    assert not plain.bounded and "s still drifting" in plain.bounded_reason
    assert clf.bounded and clf.safe and not clf.qp_infeasible
    assert np.max(clf.state("theta")) <= THETA_MAX + 1e-6
    assert math.degrees(clf.state("theta")[-1]) == pytest.approx(55.0, abs=0.05)
    assert np.max(np.abs(clf.state("s"))) < 0.2


@pytest.mark.parametrize("name, controller, options", [
    ("linear-siso-minphase", "filter", {}),
    ("linear-siso-nonminphase", "filter", {}),
    ("cartpole-drag", "baseline", {}),
    ("cartpole-drag", "minphase", {"gamma": 10.0}),
    ("linear-mimo", "filter", {}),
    ("cartpole-mimo", "clf-cbf-qp", {}),
])
def test_casadi_agrees_with_scipy(problems, name, controller, options):
    """Same sampled-data loop, two integrators: RK4 in casadi vs DOP853 (rtol 1e-10) per period."""
    p = problems[name]
    fast = simulate(p, controller, t_final=1.0, **options)
    reference = simulate(p, controller, t_final=1.0, method="scipy", **options)
    agreement = compare(fast, reference)
    assert agreement["samples"] == 1001
    assert agreement["max_rel"] < 1e-6


def test_json_has_the_contract_keys(problems):
    data = simulate(problems["linear-siso-minphase"], "filter", t_final=1.0).to_json()
    for key in ("controller", "gamma", "min_h", "max_abs_eta", "final_state", "bounded", "converged", "events",
                "t_final"):
        assert key in data
    json.dumps(data, allow_nan=False)
    assert isinstance(data["max_abs_eta"], list) and isinstance(data["bounded"], bool)


def test_monte_carlo_flags_divergence_inside(problems):
    bad = monte_carlo(problems["linear-siso-nonminphase"], "filter", runs=8, t_final=8.0,
                      inside_sampler=box_sampler([0.5, -0.5, 0.5], [1.0, 0.0, 2.0]))
    assert bad.diverged and len(bad.divergent_inside) == 8 and "DIVERGED" in bad.message
    good = monte_carlo(problems["linear-siso-minphase"], "filter", runs=8, t_final=15.0,
                       inside_sampler=box_sampler([0.5, -0.5, 0.5], [1.0, 0.0, 20.0]),
                       outside_sampler=box_sampler([0.5, -0.5, 0.5], [1.0, 0.0, 2.0]), outside_runs=3)
    assert not good.diverged and good.fraction_bounded == 1.0 and good.fraction_converged == 1.0
    assert good.outside.count == 3
    json.dumps(good.to_json(), allow_nan=False)


def test_monte_carlo_matches_single_runs(problems):
    p = problems["cartpole-drag"]
    batch = monte_carlo(p, "minphase", gamma=10.0, runs=3, t_final=6.0,
                        inside_sampler=box_sampler([-0.1, 0.3, -0.1, -0.1], [0.1, 0.6, 0.1, 0.1]))
    for i in range(3):
        single = simulate(p, "minphase", gamma=10.0, x0=batch.inside.x0[i], t_final=6.0)
        assert batch.inside.final_state[i] == pytest.approx(single.final_state, abs=1e-9)
        assert batch.inside.min_h[i] == pytest.approx(single.min_h, abs=1e-9)


def test_monte_carlo_qp_path(problems):
    result = monte_carlo(problems["linear-mimo"], "filter", runs=2, t_final=4.0, dt=0.01,
                         inside_sampler=box_sampler([1.0, -1.0, -1.0], [2.0, 0.0, 1.0]))
    assert not result.diverged


def test_cli_simulate(capsys, tmp_path):
    code = main(["simulate", "problems/linear-siso-nonminphase.toml", "--json", "--t-final", "2"])
    assert code == 0
    data = json.loads(capsys.readouterr().out)
    assert data["controller"] == "filter" and data["t_final"] == pytest.approx(2.0)
    code = main(["simulate", "problems/linear-siso-minphase.toml", "--controller", "reference", "--t-final", "1",
                 "--plot", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert code == 0 and "min h" in out
    assert (tmp_path / "linear-siso-minphase" / "simulate-reference.png").exists()


@pytest.mark.parametrize("argv, message", [
    (["problems/linear-mimo.toml", "--x0", "1", "2"], "--x0 has 2 numbers"),
    (["problems/linear-mimo.toml", "--controller", "minphase"], "kappa"),
    (["problems/linear-mimo.toml", "--controller", "clf-cbf-qp"], "CLF"),
    (["problems/linear-mimo.toml", "--gamma", "-2"], "positive"),
    (["problems/linear-mimo.toml", "--param", "a"], "NAME=NUMBER"),
    (["problems/nope.toml"], "not found"),
])
def test_cli_bad_arguments(capsys, argv, message):
    assert main(["simulate", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


def test_cli_lqr_on_nonlinear_is_a_problem_error(tmp_path, capsys):
    text = open("problems/cartpole-drag.toml").read().replace(
        'u = ["0"]             # no performance objective: the pole falls and the filter catches it',
        'lqr = { Q = [1, 1, 1, 1], R = [1] }')
    path = tmp_path / "bad.toml"
    path.write_text(text)
    assert main(["simulate", str(path)]) == 2
    assert "linear" in capsys.readouterr().err
