"""[inputs] bounds: parsed exactly, parameters move them, one open side allowed (problem-format.md)."""

import sympy

from certify.model.problem import problem_from_text

BASE = """
[problem]
name = "double-integrator"
[system]
states = ["p", "v"]
inputs = ["u"]
[parameters]
u_max = 2.5
[dynamics]
f = ["v", "0"]
g = [["0"], ["1"]]
[cbf]
h = "1 - p"
gamma = [1, 2]
"""


def _box(table: str, **overrides):
    problem = problem_from_text(BASE + table, source="t.toml", overrides=overrides or None)
    return {str(u): pair for u, pair in problem.input_bounds.items()}


def test_no_table_means_unbounded():
    assert _box("") == {}


def test_box_is_exact_and_follows_parameters():
    box = _box('[inputs]\nbounds = { u = ["-u_max", "2*u_max"] }\n')
    assert box == {"u": (sympy.Rational(-5, 2), sympy.Integer(5))}
    assert _box('[inputs]\nbounds = { u = [-0.1, 0.3] }\n')["u"] == (sympy.Rational(-1, 10), sympy.Rational(3, 10))
    swept = _box('[inputs]\nbounds = { u = ["-u_max", "u_max"] }\n', u_max=7.0)
    assert swept["u"] == (-7, 7)


def test_one_open_side():
    assert _box("[inputs]\nbounds = { u = [0, inf] }\n")["u"] == (0, sympy.oo)
    assert _box("[inputs]\nbounds = { u = [-inf, 3] }\n")["u"] == (-sympy.oo, 3)
