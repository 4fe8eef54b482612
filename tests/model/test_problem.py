"""The problem model: TOML and Python construction, splitting xdot, parameters."""

import pytest
import sympy

from certify.errors import ProblemError
from certify.model.problem import load_problem, make_problem

from helpers import PROBLEMS, bundled


def test_every_bundled_problem_loads():
    names = sorted(p.stem for p in PROBLEMS.glob("*.toml"))
    assert {"linear-siso-minphase", "linear-siso-nonminphase", "cartpole-drag", "linear-mimo",
            "cartpole-mimo"} <= set(names)
    assert len(names) >= 8
    for name in names:
        problem = load_problem(PROBLEMS / f"{name}.toml")
        assert problem.name == name


def test_xdot_is_split_into_f_and_g():
    p = bundled("cartpole-drag")
    s, theta, sdot, thetadot = p.states
    u = p.inputs[0]
    assert p.g[3, 0] == sympy.cos(theta) / (1 + sympy.sin(theta) ** 2)
    assert sympy.simplify(p.xdot[2] - (p.f[2] + p.g[2, 0] * u)) == 0
    assert not p.f.has(u)


def test_parameters_reference_earlier_ones_and_can_be_overridden():
    p = bundled("cartpole-drag")
    assert p.parameters["theta_max"] == sympy.pi / 3
    assert p.h == sympy.cos(p.states[1]) - sympy.Rational(1, 2)
    q = p.with_parameters(b=2.0)
    assert q.parameters["b"] == 2 and p.parameters["b"] == 4
    with pytest.raises(ProblemError, match="unknown parameter"):
        p.with_parameters(nope=1.0)


def test_python_api_with_strings_and_sympy():
    x1, x2, x3 = sympy.symbols("x1 x2 x3", real=True)
    a = -1
    from_strings = make_problem(name="demo", states=["x1", "x2", "x3"], inputs=["u"],
                                f=["x2", "0", "3*x1 + x2 + a*x3"], g=[["0"], ["1"], ["0"]], h="x1",
                                k=[6, 5], parameters={"a": a})
    from_sympy = make_problem(name="demo", states=["x1", "x2", "x3"], inputs=["u"],
                              f=[x2, 0, 3 * x1 + x2 + a * x3], g=[[0], [1], [0]], h=x1, k=[6, 5])
    assert from_strings.f == from_sympy.f and from_strings.g == from_sympy.g and from_strings.h == from_sympy.h
    with pytest.raises(ProblemError, match="unknown symbol"):
        make_problem(name="demo", states=["x1"], inputs=["u"], xdot=[sympy.Symbol("zz") + sympy.Symbol("u")],
                     h=x1, gamma=[1])
    with pytest.raises(ProblemError, match="not allowed"):
        make_problem(name="demo", states=["x1"], inputs=["u"], xdot=[sympy.gamma(x1) + sympy.Symbol("u")],
                     h=x1, gamma=[1])


def test_linearity_flag():
    assert bundled("linear-siso-minphase").is_linear
    assert bundled("acc").is_linear
    assert not bundled("cartpole-drag").is_linear
    assert not bundled("polynomial-duffing").is_linear


def test_problem_is_frozen_and_hashes_its_text():
    p = bundled("acc")
    with pytest.raises(AttributeError):
        p.name = "other"  # type: ignore[misc]
    assert len(p.sha256) == 64
