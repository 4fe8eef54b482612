"""Numerical robustness (issue #8, part 4) and the bad-input CLI contract for `run` (part 2).

* rescaled problems (x -> s x, s = 1e-3 .. 1e3, via make_problem) keep their verdicts;
* ill-conditioned zero dynamics give a right verdict or an inconclusive one that says so;
* every SOS solve has a time limit: a tiny one gives "unknown" with "time limit" in the message;
* the size guard refuses an over-large program with a message suggesting DSOS/SDSOS or a lower degree;
* `certify analyze` and `certify run --out DIR` on every bad problem: exit 2, one line, no traceback,
  and a pre-existing certificate in DIR stays byte-identical.
"""

from __future__ import annotations

import hashlib
import io
import contextlib
from pathlib import Path

import numpy as np
import pytest
import sympy

from certify.cli import main
from certify.model.problem import make_problem
from certify.sos import Polynomial, SOSProgram
from certify.synthesis.verdict import certify_problem

from helpers import BAD_PROBLEMS, bundled

SCALES = ["1e-3", "1e-1", "1", "10", "1e3"]


def rescaled(name: str, scale: str, pattern=None):
    """The bundled problem in y with x_i = s_i y_i (s_i = s**pattern[i]); [reference]/[simulation] dropped."""
    p = bundled(name)
    s = sympy.Rational(scale)
    powers = pattern or [1] * p.n
    factors = [s**k for k in powers]
    to_y = {x: f * x for x, f in zip(p.states, factors)}
    f = [sympy.expand(p.f[i].subs(to_y, simultaneous=True) / factors[i]) for i in range(p.n)]
    g = [[sympy.expand(p.g[i, j].subs(to_y, simultaneous=True) / factors[i]) for j in range(p.m)] for i in range(p.n)]
    h = sympy.expand(p.h.subs(to_y, simultaneous=True))
    bounds = {str(x): [float(lo / c), float(hi / c)] for (x, (lo, hi)), c in
              ((item, factors[p.states.index(item[0])]) for item in p.bounds.items())}
    rates = {"gamma": [float(v) for v in p.gamma]} if p.gamma else {"k": [float(v) for v in p.k]}
    return make_problem(name=p.name, states=[str(x) for x in p.states], inputs=[str(u) for u in p.inputs], f=f, g=g,
                        h=h, domain={"bounds": bounds}, **rates)


@pytest.mark.parametrize("scale", SCALES)
@pytest.mark.parametrize("name, verdict", [("linear-siso-minphase", "certified"), ("linear-siso-nonminphase", "refuted"),
                                           ("linear-complex-pair", "certified")])
def test_rescaled_linear_problems_keep_their_verdicts(name, verdict, scale):
    assert certify_problem(rescaled(name, scale)).verdict == verdict


@pytest.mark.parametrize("scale", ["1e-3", "1e-1", "10", "1e3"])
def test_unevenly_rescaled_linear_problem_keeps_its_verdict(scale):
    """x1 -> s x1, x3 -> x3 / s: A_eta's entries spread over s^2."""
    assert certify_problem(rescaled("linear-siso-minphase", scale, [1, 1, -1])).verdict == "certified"


@pytest.mark.parametrize("scale", ["1e-3", "1e-1", "1", "10", "1e3"])
def test_rescaled_polynomial_problem_keeps_its_verdict(scale):
    certificate = certify_problem(rescaled("polynomial-duffing", scale))
    assert certificate.verdict == "certified", certificate.reason


@pytest.mark.parametrize("spread", [1e-6, 1e6])
def test_ill_conditioned_hurwitz_zero_dynamics_are_not_refuted(spread):
    """Eigenvalues -1 and -spread (and a near-defective coupling): certified, or inconclusive saying why."""
    M = np.array([[-1.0, 1e3], [0.0, -spread]])
    names = ["z1", "z2"]
    f = ["x2", "0"] + [f"({M[i, 0]:.17g})*z1 + ({M[i, 1]:.17g})*z2 + x1" for i in range(2)]
    p = make_problem(name="ill", states=["x1", "x2", *names], inputs=["u"], f=f, g=[["0"], ["1"], ["0"], ["0"]],
                     h="x1", gamma=[2, 3])
    certificate = certify_problem(p)
    assert certificate.verdict in ("certified", "inconclusive"), certificate.reason
    if certificate.verdict == "inconclusive":
        assert "ill-conditioned" in certificate.reason or "rescal" in certificate.reason


def _quartic_program(**kwargs):
    prog = SOSProgram(("x", "y", "z"), **kwargs)
    x, y, z = Polynomial.variables_of(prog.variables)
    gamma = prog.scalar("gamma")
    prog.add_sos((x**2 + y**2 + z**2 + 1) ** 4 - gamma)
    prog.maximize(gamma)
    return prog


@pytest.mark.parametrize("limit", [1e-9, 1e-4])
def test_tiny_time_limit_gives_unknown_with_a_clear_message(limit):
    result = _quartic_program().solve(time_limit=limit)
    assert result.status == "unknown" and not result.feasible
    assert "time limit" in result.message


def test_iteration_limit_gives_unknown():
    result = _quartic_program().solve(max_iter=2)
    assert result.status == "unknown" and "iteration limit" in result.message


def test_size_guard_refuses_and_suggests_cheaper_cones():
    from certify.sos.program import ProgramTooLarge

    prog = _quartic_program(max_gram_entries=10)
    with pytest.raises(ProgramTooLarge) as error:
        prog.solve()
    message = str(error.value)
    assert "dsos" in message and "sdsos" in message and "lower degree" in message
    assert _quartic_program().solve().feasible  # under the default limit the same program solves


def test_size_guard_module_default_is_configurable(monkeypatch):
    import certify.sos.program as program
    from certify.sos.program import ProgramTooLarge

    monkeypatch.setattr(program, "MAX_GRAM_ENTRIES", 10)
    with pytest.raises(ProgramTooLarge):
        _quartic_program().solve()
    prog = _quartic_program()
    x, y, z = Polynomial.variables_of(prog.variables)
    dsos = SOSProgram(("x", "y", "z"))
    a, b, c = Polynomial.variables_of(dsos.variables)
    dsos.add_sos((a**2 + b**2 + c**2 + 1) ** 4, cone="dsos")  # DSOS blocks are not counted
    assert dsos.solve().status in ("feasible", "infeasible", "unknown")


# ---------------------------------------------------------------------------------------------
# bad input through `certify run`: nothing created or changed in the out folder

BAD = sorted(BAD_PROBLEMS.glob("*.toml"))


def _expected(path: Path) -> str:
    line = next(l for l in path.read_text().splitlines() if l.startswith("# expect: "))
    return line[len("# expect: "):].replace("{file}", str(path))


def _tree(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "dir"
            for p in sorted(folder.rglob("*"))}


@pytest.mark.parametrize("path", BAD, ids=[p.stem for p in BAD])
def test_run_on_bad_input_exits_2_and_leaves_the_out_folder_untouched(path, tmp_path):
    out = tmp_path / "out"
    existing = out / "linear-siso-minphase" / "certificate.json"
    existing.parent.mkdir(parents=True)
    existing.write_text('{"verdict": "certified", "note": "an earlier run"}\n')
    before = _tree(out)
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()) as stdout:
        code = main(["run", str(path), "--out", str(out), "--quiet", "--no-validation"])
    assert code == 2
    assert err.getvalue().strip() == _expected(path)
    assert err.getvalue().count("\n") == 1 and "Traceback" not in err.getvalue()
    assert stdout.getvalue() == ""
    assert _tree(out) == before


def test_run_process_on_a_bad_file_writes_nothing(tmp_path):
    import subprocess
    import sys

    path = BAD_PROBLEMS / "megabyte-expression.toml"
    done = subprocess.run([sys.executable, "-m", "certify", "run", str(path), "--out", str(tmp_path / "out")],
                          capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert done.stderr.strip() == _expected(path)
    assert list(tmp_path.iterdir()) == []
