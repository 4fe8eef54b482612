"""[inputs] polytope: parsed exactly, parameters move it, one-entry rows fold into the box (problem-format.md).

The bad cases (shapes, empty, flat, unbounded U) are files of tests/bad_problems (tests/cli/test_bad_problems.py).
"""

import sympy

from certify.model.input_bounds import input_rows
from certify.model.problem import make_problem, problem_from_text

BASE = """
[problem]
name = "two-inputs"
[system]
states = ["p", "v"]
inputs = ["u1", "u2"]
[parameters]
c = 2.5
[dynamics]
f = ["v", "0"]
g = [["0", "0"], ["1", "2"]]
[cbf]
h = "1 - p"
gamma = [1, 2]
[inputs]
"""
DIAMOND = 'polytope = { A = [[1, 1], [1, -1], [-1, 1], [-1, -1]], b = ["c", "c", "c", "c"] }\n'


def _load(table: str, **overrides):
    return problem_from_text(BASE + table, source="t.toml", overrides=overrides or None)


def test_diamond_is_exact_and_follows_parameters():
    problem = _load(DIAMOND)
    assert problem.input_bounds == {} and problem.has_input_bounds
    assert [b for _, b in problem.input_polytope] == [sympy.Rational(5, 2)] * 4
    assert problem.input_polytope[1][0] == (1, -1)
    assert [b for _, b in _load(DIAMOND, c=0.1).input_polytope] == [sympy.Rational(1, 10)] * 4


def test_one_entry_rows_fold_into_the_box():
    # 2 u1 <= 3 is the side u1 <= 3/2, tighter than the box's 4; -u2 <= 1 is u2 >= -1; u1 + u2 <= 2 stays a row
    problem = _load('bounds = { u1 = [-1, 4], u2 = [-3, 1] }\n'
                    'polytope = { A = [[2, 0], [0, -1], [1, 1]], b = [3, 1, 2] }\n')
    u1, u2 = problem.inputs
    assert problem.input_bounds == {u1: (-1, sympy.Rational(3, 2)), u2: (-1, 1)}
    assert problem.input_polytope == (((1, 1), 2),)
    # U's rows: each finite box side, then the polytope's
    assert len(input_rows(problem)) == 5


def test_toml_subtable_spelling_and_python_api_agree():
    sub = _load('[inputs.polytope]\nA = [[1, 1], [1, -1], [-1, 1], [-1, -1]]\nb = ["c", "c", "c", "c"]\n')
    assert sub.input_polytope == _load(DIAMOND).input_polytope
    api = make_problem(name="two-inputs", states=["p", "v"], inputs=["u1", "u2"], h="1 - p", f=["v", "0"],
                       g=[["0", "0"], ["1", "2"]], gamma=[1, 2],
                       input_polytope={"A": [[1, 1], [1, -1], [-1, 1], [-1, -1]], "b": [2.5] * 4})
    assert api.input_polytope == sub.input_polytope
