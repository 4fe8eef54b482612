"""``certify check CERT.json --x0 ...``: is this state in the certified full-state region, and which claim covers it?"""

from __future__ import annotations

import contextlib
import io
import json

import numpy as np
from scipy.integrate import solve_ivp

from certify.cli.main import main
from helpers import PROBLEMS, bundled_run


def _check(path, *extra) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["check", str(path), *extra])
    return code, out.getvalue(), err.getvalue()


def _certificate(name: str):
    out, _, _ = bundled_run()
    return out / name / "certificate.json"


def test_x0_of_the_problem_is_placed_as_the_certificate_says():
    path = _certificate("linear-complex-pair")
    data = json.loads(path.read_text())
    x0 = [str(v) for v in (1.0, 0.0, 0.5, 0.5)]  # [simulation] x0 of the problem
    code, out, _ = _check(path, "--x0", *x0, "--json")
    assert code == 0
    answer = json.loads(out)["x0"]
    assert answer["inside"] is True and "composite" in answer["claim"]
    assert answer["gamma"]["values"] == [data["gamma"]["gamma_min"]]


def test_a_far_state_is_not_covered_and_the_text_says_so():
    code, out, _ = _check(_certificate("linear-complex-pair"), "--x0", "1e3", "0", "0", "0")
    assert code == 0 and "NOT covered" in out


def test_a_global_linear_claim_covers_every_state():
    code, out, _ = _check(_certificate("linear-siso-minphase"), "--x0", "50", "-3", "7")
    assert code == 0 and "covered: the full-state claim is global" in out


def test_a_refutation_covers_no_state():
    code, out, _ = _check(_certificate("linear-siso-nonminphase"), "--x0", "0", "0", "0")
    assert code == 0 and "no full-state claim" in out


def test_a_wrong_number_of_values_is_bad_input():
    code, _, err = _check(_certificate("linear-complex-pair"), "--x0", "1", "2")
    assert code == 2 and "--x0 needs 4 numbers" in err and "Traceback" not in err


def test_a_covered_state_stays_bounded_in_an_independent_simulation():
    """linear-complex-pair under the certified law, integrated here (not by certify) from a covered state."""
    import tomllib

    path = _certificate("linear-complex-pair")
    data = json.loads(path.read_text())
    problem = tomllib.loads((PROBLEMS / "linear-complex-pair.toml").read_text())
    assert problem["problem"]["name"] == "linear-complex-pair"
    code, out, _ = _check(path, "--x0", "1.0", "0", "0.5", "0.5", "--json")
    assert code == 0 and json.loads(out)["x0"]["inside"] is True
    import certify as cf
    from certify.synthesis.kappa import kappa_expression

    p = cf.load_problem(PROBLEMS / "linear-complex-pair.toml")
    nf = cf.analyze(p)
    certificate = cf.certify(p, validation=False)
    gamma = data["gamma"]["gamma_min"]
    import sympy

    kappa = kappa_expression(certificate, nf).subs(sympy.Symbol("gamma", positive=True), gamma)
    eta_fn = sympy.lambdify(p.states, list(nf.eta), "numpy")
    kappa_fn = sympy.lambdify(list(nf.eta_symbols), kappa, "numpy")
    ratios = np.array(data["gamma"]["composite"]["ratios"]) * gamma
    k = np.poly(-ratios)[1:][::-1]  # s^r + k_r s^(r-1) + ... + k_1
    f = sympy.lambdify(p.states, list(p.f), "numpy")
    g = np.array(p.g, dtype=float).ravel()
    xi_fn = sympy.lambdify(p.states, list(nf.xi), "numpy")
    LfR = sympy.lambdify(p.states, nf.mu.subs({u: 0 for u in p.inputs}) - sum(
        kc * xi for kc, xi in zip(np.poly(-np.array([float(v) for v in nf.cascade.gamma]))[1:][::-1], nf.xi)), "numpy")
    LgLf = float(sympy.diff(nf.mu, p.inputs[0]))

    def rhs(_t, x):
        xi = np.array(xi_fn(*x), dtype=float)
        mu_target = float(kappa_fn(*np.array(eta_fn(*x), dtype=float)))
        u = (mu_target - float(LfR(*x)) - float(k @ xi)) / LgLf
        return np.array(f(*x), dtype=float).ravel() + g * u

    run = solve_ivp(rhs, (0, 20), [1.0, 0, 0.5, 0.5], max_step=0.01, rtol=1e-8, atol=1e-10)
    assert run.success and np.max(np.abs(run.y)) < 1e3
