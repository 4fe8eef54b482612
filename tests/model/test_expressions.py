"""The safe expression parser: what it builds, and what it refuses (quickly)."""

import time

import pytest
import sympy

from certify.errors import ProblemError
from certify.model.expressions import parse_expression

x, y = sympy.symbols("x y", real=True)
NAMES = {"x": x, "y": y, "b": sympy.Integer(4)}


@pytest.mark.parametrize("text, expected", [
    ("x + 2*y", x + 2 * y),
    ("0.1*x", x / 10),
    ("1e-3", sympy.Rational(1, 1000)),
    ("-x**2", -x**2),
    ("b*x", 4 * x),
    ("sin(x)**2 + cos(y)", sympy.sin(x) ** 2 + sympy.cos(y)),
    ("atan2(y, x)", sympy.atan2(y, x)),
    ("max(min(x, 1), -1)", sympy.Max(sympy.Min(x, 1), -1)),
    ("abs(x) + sign(y) + sqrt(2)", sympy.Abs(x) + sympy.sign(y) + sympy.sqrt(2)),
    ("pi/3", sympy.pi / 3),
    ("E**x", sympy.exp(x)),
    ("2**10", sympy.Integer(1024)),
])
def test_parses_into_the_intended_expression(text, expected):
    assert sympy.simplify(parse_expression(text, NAMES) - expected) == 0


@pytest.mark.parametrize("text, fragment", [
    ("().__class__.__bases__[0].__subclasses__()", "not allowed"),
    ("__import__('os')", "not allowed"),
    ("x.real", "attribute access"),
    ("x[0]", "subscripting"),
    ("lambda: 1", "lambda"),
    ("[x for x in y]", "comprehension"),
    ("f'{x}'", "f-string"),
    ("(z := 1)", ":="),
    ("9**9**9", "power too large"),
    ("x**100000", "exceeds the limit"),
    ("(" * 200 + "x" + ")" * 200, "nested deeper"),
    ("-" * 500 + "x", "nested deeper"),
    ("x" + "+x" * 20000, "characters long"),
    ("print(x)", "not allowed"),
    ("exec('1')", "not allowed"),
    ("x if y else 1", "conditional"),
    ("x < y", "comparison"),
    ("x and y", "boolean"),
    ("1j", "real numbers"),
    ("z", "unknown name 'z'"),
    ("sin", "without calling"),
    ("sin(x, y)", "takes 1"),
    ("max(x)", "at least 2"),
    ("sin(x=1)", "keyword"),
    ("x // 2", "not allowed"),
    ("x % 2", "not allowed"),
    ("x/0", "division by zero"),
    ("", "empty"),
    ("\u03b8 + 1", "non-ASCII"),
    ("1e999", "out of range"),
])
def test_refuses_with_a_clear_error_quickly(text, fragment):
    start = time.process_time()  # CPU time: a blow-up guard that a loaded machine does not trip
    with pytest.raises(ProblemError) as info:
        parse_expression(text, NAMES, where="f.toml", key="cbf.h")
    assert time.process_time() - start < 5.0
    message = str(info.value)
    assert fragment in message
    assert message.startswith("f.toml: cbf.h: ")


def test_parser_never_evaluates_python(monkeypatch):
    """A canary: if any code path called eval/exec/sympify on the text, the canary would fire."""
    import builtins

    import certify.model.expressions as expressions

    fired = []
    monkeypatch.setattr(builtins, "eval", lambda *a, **k: fired.append(a))
    monkeypatch.setattr(builtins, "exec", lambda *a, **k: fired.append(a))
    monkeypatch.setattr(sympy, "sympify", lambda *a, **k: fired.append(a))
    expressions.parse_expression("sin(x)**2 + max(x, y) - 1e-3", NAMES)
    with pytest.raises(ProblemError):
        expressions.parse_expression("__import__('os').system('echo pwned')", NAMES)
    assert fired == []
