"""`certify simulate --controller minphase` warns about a negative [feedback] kappa, and
`certify simulate FILE --certificate CERT.json` runs the certified kappa (refusing foreign files).

The problem is z' = z + z^3 + h, x' = u, h = x (tests/synthesis/problems/user-kappa-negative.toml):
mu = u + gamma x, so the minphase controller sets u = kappa(z) - gamma x, and the closed loop is
x' = kappa(z) - x, z' = z + z^3 + x at gamma = 1 (by hand); our own scipy integration of that
loop under the certified kappa must agree with the simulated run.
"""

from __future__ import annotations

import functools
import json
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from certify.cli import main
from certify.model.problem import load_problem
from certify.synthesis.verdict import certify_problem

from helpers import PROBLEMS

PROBLEM = Path(__file__).resolve().parents[1] / "synthesis" / "problems" / "user-kappa-negative.toml"


def test_minphase_with_a_negative_user_kappa_warns_on_one_line(capsys):
    """kappa = 0.5 + z is -0.5 at z = -1, inside the domain: the run uses it, so it must warn."""
    assert main(["simulate", str(PROBLEM), "--controller", "minphase", "--t-final", "0.5", "--json"]) == 0
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("warning: the [feedback] kappa is not >= 0 on the domain (min -")
    assert "barrier constraint can be violated" in lines[0]
    json.loads(captured.out)


def test_minphase_with_a_nonnegative_user_kappa_does_not_warn(capsys):
    accepted = PROBLEM.with_name("user-kappa-accepted.toml")
    assert main(["simulate", str(accepted), "--controller", "minphase", "--t-final", "0.5", "--json"]) == 0
    assert capsys.readouterr().err == ""


@functools.lru_cache(maxsize=1)
def _certified() -> str:
    return certify_problem(load_problem(PROBLEM)).dumps()


def _certificate(tmp_path: Path) -> tuple[Path, dict]:
    text = _certified()
    path = tmp_path / "certificate.json"
    path.write_text(text)
    return path, json.loads(text)["kappa"]


def test_simulate_runs_the_certified_kappa(tmp_path, capsys):
    path, kappa = _certificate(tmp_path)
    mu_e, K, z_e = kappa["mu_e"], kappa["K"][0], kappa["eta_e"][0]
    designed = lambda z: (2 * mu_e - K * (z - z_e)) ** 2 / (4 * mu_e)
    x0 = [mu_e + 0.01, z_e - 0.01]
    assert main(["simulate", str(PROBLEM), "--certificate", str(path), "--x0", *map(str, x0), "--t-final", "3",
                 "--dt", "0.001", "--json"]) == 0
    captured = capsys.readouterr()
    assert captured.err == ""  # the certified kappa is >= 0: no warning
    data = json.loads(captured.out)
    assert data["controller"] == "minphase" and data["gamma"] == [1.0]
    ours = solve_ivp(lambda t, s: [designed(s[1]) - s[0], s[1] + s[1] ** 3 + s[0]], (0, 3), x0, rtol=1e-10, atol=1e-12)
    assert np.allclose(data["final_state"], ours.y[:, -1], atol=2e-3)
    # the user's kappa 0.5 + z would give a different run: the comparison can fail
    theirs = solve_ivp(lambda t, s: [0.5 + s[1] - s[0], s[1] + s[1] ** 3 + s[0]], (0, 3), x0, rtol=1e-10)
    assert not np.allclose(data["final_state"], theirs.y[:, -1], atol=2e-3)


def test_simulate_runs_at_the_certified_gamma_min(tmp_path, capsys):
    path, _ = _certificate(tmp_path)
    data = json.loads(path.read_text())
    data["gamma"] = {"gamma_min": 2.5}
    path.write_text(json.dumps(data))
    assert main(["simulate", str(PROBLEM), "--certificate", str(path), "--t-final", "0.2", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["gamma"] == [2.5]
    assert main(["simulate", str(PROBLEM), "--certificate", str(path), "--gamma", "4", "--t-final", "0.2", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["gamma"] == [4.0]


def test_a_certificate_for_another_problem_is_refused(tmp_path, capsys):
    path, _ = _certificate(tmp_path)
    assert main(["simulate", str(PROBLEMS / "acc.toml"), "--certificate", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "the certificate is for another problem" in err[0]


def test_a_certificate_without_kappa_is_refused(tmp_path, capsys):
    path, _ = _certificate(tmp_path)
    data = json.loads(path.read_text())
    data["kappa"] = None
    path.write_text(json.dumps(data))
    assert main(["simulate", str(PROBLEM), "--certificate", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "has no kappa" in err[0]


def test_certificate_with_another_controller_is_a_usage_error(tmp_path, capsys):
    path, _ = _certificate(tmp_path)
    assert main(["simulate", str(PROBLEM), "--certificate", str(path), "--controller", "filter"]) == 2
    assert "minphase" in capsys.readouterr().err


def test_an_every_gamma_claim_runs_at_the_problems_own_gamma(capsys):
    # the committed certificate of linear-siso-minphase claims a bounded full state for every gamma > 0
    certificate = PROBLEMS.parent / "results" / "linear-siso-minphase" / "certificate.json"
    assert main(["simulate", str(PROBLEMS / "linear-siso-minphase.toml"), "--certificate", str(certificate),
                 "--t-final", "0.2", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["gamma"] == [2.0, 3.0]  # k = [6, 5]: (s + 2)(s + 3)
