"""Fixes in error messages: "did you mean" for misspelt names, and quoting an unquoted expression."""

from __future__ import annotations

import pytest

from certify.errors import ProblemError
from certify.model.problem import load_problem

PROBLEM = '''[problem]
name = "two-mass"
[system]
states = ["p1", "v1"]
inputs = ["u"]
[dynamics]
f = ["{f0}", "0"]
g = [["0"], ["1"]]
[cbf]
h = {h}
gamma = [1, 1]
'''


def _load(tmp_path, f0="v1", h='"1 - p1"'):
    path = tmp_path / "p.toml"
    path.write_text(PROBLEM.format(f0=f0, h=h))
    return load_problem(path)


@pytest.mark.parametrize("typo, meant", [("vv1", "v1"), ("P1", "p1"), ("sinn(p1)", "sin")])
def test_misspelt_names_get_a_did_you_mean(tmp_path, typo, meant):
    with pytest.raises(ProblemError) as caught:
        _load(tmp_path, f0=typo)
    assert f"did you mean '{meant}'?" in str(caught.value) and "dynamics.f[0]" in str(caught.value)


def test_no_guess_for_a_name_unlike_any_declared(tmp_path):
    with pytest.raises(ProblemError) as caught:
        _load(tmp_path, f0="zzzzzz")
    assert "did you mean" not in str(caught.value)


def test_an_unquoted_expression_gets_the_quoted_form(tmp_path):
    with pytest.raises(ProblemError) as caught:
        _load(tmp_path, h="1 - p1")
    assert 'quote them, e.g. h = "1 - p1"' in str(caught.value)
    assert str(tmp_path / "p.toml") in str(caught.value)
