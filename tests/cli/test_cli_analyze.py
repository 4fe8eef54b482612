"""`certify analyze`: text, LaTeX and the JSON keys of problem-format.md."""

import json

import pytest

from certify.cli import main

from helpers import PROBLEMS

REQUIRED = {"relative_degree", "xi", "phi", "mu", "k", "gamma", "Gamma", "A_gamma", "T", "eta",
            "internal_dynamics", "zero_dynamics", "singular_set", "linear", "warnings"}


def test_json_has_the_contract_keys(capsys):
    assert main(["analyze", str(PROBLEMS / "linear-siso-minphase.toml"), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert REQUIRED <= set(data)
    assert {"A_eta", "B_eta"} <= set(data)
    assert data["relative_degree"] == 2 and data["Gamma"] == [1 / 6, 1 / 3]
    assert data["A_gamma"] == [[-2.0, 1.0], [0.0, -3.0]]
    assert data["singular_set"] == [] and data["linear"] is True


def test_json_for_a_folder_is_a_list(capsys):
    assert main(["analyze", str(PROBLEMS), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert len(data) == len(list(PROBLEMS.glob("*.toml")))
    cartpole = next(d for d in data if d["problem"] == "cartpole-drag")
    assert cartpole["singular_set"] == ["theta = 0"] and cartpole["linear"] is False
    assert any("one-to-one" in w for w in cartpole["warnings"])


def test_text_and_latex(capsys):
    assert main(["analyze", str(PROBLEMS / "cartpole-drag.toml")]) == 0
    text = capsys.readouterr().out
    assert "relative degree r = 2" in text and "singular set" in text and "warning:" in text
    assert main(["analyze", str(PROBLEMS / "cartpole-drag.toml"), "--latex"]) == 0
    assert r"\Gamma" in capsys.readouterr().out


def test_usage_errors_exit_2(capsys):
    assert main(["analyze", "no-such-file.toml"]) == 2
    assert "file not found" in capsys.readouterr().err


def _invariant_zeros(A, b, c):
    """Finite roots of det [sI - A, -b; c, 0] = 0 (the Rosenbrock system matrix), by a generalised eigenproblem."""
    import numpy as np
    import scipy.linalg

    n = A.shape[0]
    M = np.block([[A, b.reshape(n, 1)], [-c.reshape(1, n), np.zeros((1, 1))]])
    N = np.block([[np.eye(n), np.zeros((n, 1))], [np.zeros((1, n)), np.zeros((1, 1))]])
    values = scipy.linalg.eigvals(M, N)
    return sorted((complex(v) for v in values if np.isfinite(v)), key=lambda z: (round(z.real, 9), round(z.imag, 9)))


@pytest.mark.parametrize("name, expected_here", [("linear-complex-pair", "the unstable zeros are complex"),
                                                 ("linear-siso-nonminphase", "a real zero > 0"),
                                                 ("linear-siso-minphase", "A_eta is Hurwitz")])
def test_zeros_are_the_invariant_zeros_and_poles_the_eigenvalues_of_A(name, expected_here):
    import numpy as np
    import sympy

    from certify.analysis.normal_form import normal_form
    from certify.cli.analyze import text_report, zeros_and_poles

    from helpers import bundled

    problem = bundled(name)
    A = np.array(sympy.Matrix(problem.f).jacobian(problem.states), dtype=float)
    b = np.array(problem.g, dtype=float)[:, 0]
    c = np.array([float(problem.h.diff(s)) for s in problem.states])  # h is linear in x
    nf = normal_form(problem)
    zeros, poles = zeros_and_poles(nf)
    key = lambda z: (round(z.real, 9), round(z.imag, 9))  # noqa: E731
    assert np.allclose(sorted(map(complex, zeros), key=key), _invariant_zeros(A, b, c), atol=1e-8)
    assert np.allclose(sorted(map(complex, poles), key=key), sorted(map(complex, np.linalg.eigvals(A)), key=key))
    report = text_report(nf)
    assert "= eigenvalues of A_eta" in report and "Prop. 1" in report and expected_here in report
