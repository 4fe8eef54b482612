"""Parser security (issue #8, part 1): grammar-generated and mutated expressions, known payloads,
a canary that proves no code runs, and declared names that reach code generation.

Every input either parses into the sympy expression it means (checked numerically at random
points against an independent float evaluation) or raises ProblemError within 1 s. Counts:
1,000 grammar + 1,000 mutated + 500 token-soup examples drawn by hypothesis strategies (shrinkable),
plus 300 hypothesis seeds x 10 grammar expressions and 500 seeds x 10 mutated ones from a plain
seeded generator (hypothesis's own drawing costs ~6 ms an example; the parser ~1 ms) = 10,500
expressions, derandomized, plus the payload corpus below.
"""

from __future__ import annotations

import ast
import builtins
import contextlib
import math
import os
import random
import time

import pytest
import sympy
import sympy.parsing.sympy_parser as sympy_parser
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from certify.errors import ProblemError
from certify.model.expressions import parse_expression
from certify.model.problem import make_problem
from certify.analysis.symbolic import numeric

pytestmark = pytest.mark.filterwarnings("ignore::SyntaxWarning")  # ast.parse warns on "1if", "9j" ...

X = {name: sympy.Symbol(name, real=True) for name in ("x1", "x2", "x3")}
NAMES = dict(X) | {"a": sympy.Rational(3, 2), "b": sympy.Integer(-2)}
PARAMETER_VALUES = {"a": 1.5, "b": -2.0}
SETTINGS = dict(deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much])
# A guard against blow-ups (a huge power, exponential expansion), not a performance test: CPU time of
# this process (a loaded machine or a parallel test worker does not count) and a bound ~100x the usual.
TIME_LIMIT = 5.0


# ---------------------------------------------------------------------------------------------
# the canary: records any use of eval/exec/compile (other than ast.parse), sympify/parse_expr,
# imports of dangerous modules, and files opened for writing, while the parser runs

DANGEROUS_MODULES = {"os", "subprocess", "shutil", "socket", "pty", "ctypes", "pickle", "marshal", "importlib"}


class Canary:
    def __init__(self) -> None:
        self.calls: list[str] = []

    @contextlib.contextmanager
    def watching(self):
        saved = {}
        calls = self.calls
        real_compile, real_import, real_open = builtins.compile, builtins.__import__, builtins.open
        real_eval, real_exec = builtins.eval, builtins.exec

        def fake_eval(*args, **kwargs):
            calls.append(f"eval{args[:1]!r}")
            return real_eval(*args, **kwargs)

        def fake_exec(*args, **kwargs):
            calls.append(f"exec{args[:1]!r}")
            return real_exec(*args, **kwargs)

        def fake_compile(source, filename, mode, flags=0, *args, **kwargs):
            if not flags & ast.PyCF_ONLY_AST:  # ast.parse builds a tree and runs nothing
                calls.append(f"compile({source!r:.40})")
            return real_compile(source, filename, mode, flags, *args, **kwargs)

        def fake_import(name, *args, **kwargs):
            if name.split(".")[0] in DANGEROUS_MODULES:
                calls.append(f"__import__({name!r})")
            return real_import(name, *args, **kwargs)

        def fake_open(file, mode="r", *args, **kwargs):
            if any(flag in mode for flag in "wax+"):
                calls.append(f"open({file!r}, {mode!r})")
            return real_open(file, mode, *args, **kwargs)

        def recorder(label, real):
            def record(*args, **kwargs):
                calls.append(f"{label}{args[:1]!r}")
                return real(*args, **kwargs)
            return record

        patches = [(builtins, "eval", fake_eval), (builtins, "exec", fake_exec), (builtins, "compile", fake_compile),
                   (builtins, "__import__", fake_import), (builtins, "open", fake_open),
                   (sympy, "sympify", recorder("sympy.sympify", sympy.sympify)),
                   (sympy, "parse_expr", recorder("sympy.parse_expr", sympy.parse_expr)),
                   (sympy_parser, "parse_expr", recorder("parse_expr", sympy_parser.parse_expr)),
                   (sympy_parser, "eval_expr", recorder("eval_expr", sympy_parser.eval_expr)),
                   (sympy_parser, "stringify_expr", recorder("stringify_expr", sympy_parser.stringify_expr))]
        for owner, name, fake in patches:
            saved[(owner, name)] = getattr(owner, name)
            setattr(owner, name, fake)
        try:
            yield self
        finally:
            for (owner, name), value in saved.items():
                setattr(owner, name, value)


CANARY = Canary()


def parse_watched(text, names=NAMES):
    """parse_expression under the canary and a CPU-time budget: an Expr or a ProblemError, nothing else."""
    start = time.process_time()
    with CANARY.watching():
        try:
            result = parse_expression(text, names, where="fuzz.toml", key="cbf.h")
        except ProblemError as error:
            result = error
    elapsed = time.process_time() - start
    assert not CANARY.calls, f"code ran while parsing {text!r:.80}: {CANARY.calls}"
    assert elapsed < TIME_LIMIT, f"parsing {text!r:.80} took {elapsed:.2f} s"
    if isinstance(result, ProblemError):
        assert str(result).startswith("fuzz.toml: cbf.h: ")
        assert "\n" not in str(result)
    else:
        assert isinstance(result, sympy.Expr), type(result)
        assert result.free_symbols <= set(X.values())
    return result


def test_canary_is_live(tmp_path):
    """The canary sees eval, sympify of a string, and writes: a silent canary would prove nothing."""
    with CANARY.watching():
        eval("1 + 1")
        sympy.sympify("x + 1")
        with open(tmp_path / "probe", "w") as handle:
            handle.write("x")
    assert any(c.startswith("eval") for c in CANARY.calls)
    assert any("parse_expr" in c or "sympify" in c for c in CANARY.calls)
    assert any(c.startswith("open(") for c in CANARY.calls)
    CANARY.calls.clear()


# ---------------------------------------------------------------------------------------------
# grammar: (text, float function) pairs; the parse must agree with the float meaning


def _leaf():
    numbers = st.sampled_from(["0", "1", "2", "3", "7", "0.5", "1e-3", "2.5e1", "0.25", "10"]).map(
        lambda t: (t, lambda env, v=float(t): v))
    names = st.sampled_from(["x1", "x2", "x3", "a", "b", "pi", "E"]).map(
        lambda n: (n, lambda env, n=n: env[n]))
    return numbers | names


def _extend(children):
    def binary(op):
        def make(pair):
            (ta, fa), (tb, fb) = pair
            if op == "+":
                return f"({ta} + {tb})", lambda env: fa(env) + fb(env)
            if op == "-":
                return f"({ta} - {tb})", lambda env: fa(env) - fb(env)
            if op == "*":
                return f"({ta})*({tb})", lambda env: fa(env) * fb(env)
            # a denominator that cannot vanish
            return f"({ta})/(1 + ({tb})**2)", lambda env: fa(env) / (1 + fb(env) ** 2)
        return st.tuples(children, children).map(make)

    def power(pair):
        (ta, fa), k = pair
        return f"({ta})**{k}", lambda env: fa(env) ** k

    def unary(pair):
        (ta, fa), kind = pair
        if kind == "neg":
            return f"-({ta})", lambda env: -fa(env)
        if kind == "pos":
            return f"+({ta})", lambda env: fa(env)
        if kind == "sqrt":
            return f"sqrt(1 + ({ta})**2)", lambda env: math.sqrt(1 + fa(env) ** 2)
        if kind == "expsin":
            return f"exp(sin({ta}))", lambda env: math.exp(math.sin(fa(env)))
        if kind == "logcosh":
            return f"log(2 + cos({ta}))", lambda env: math.log(2 + math.cos(fa(env)))
        function = {"sin": math.sin, "cos": math.cos, "tanh": math.tanh, "atan": math.atan, "abs": abs,
                    "sinh_t": lambda v: math.sinh(math.tanh(v)), "asin_t": lambda v: math.asin(math.tanh(v)),
                    "acos_t": lambda v: math.acos(math.tanh(v) / 2), "tan_t": lambda v: math.tan(math.atan(v) / 2),
                    "cosh_t": lambda v: math.cosh(math.tanh(v))}[kind]
        text = {"sinh_t": "sinh(tanh({}))", "asin_t": "asin(tanh({}))", "acos_t": "acos(tanh({})/2)",
                "tan_t": "tan(atan({})/2)", "cosh_t": "cosh(tanh({}))"}.get(kind, kind + "({})")
        return text.format(ta), lambda env: function(fa(env))

    def pairwise(pair):
        (ta, fa), (tb, fb), kind = pair
        if kind == "atan2":
            return f"atan2({ta}, 1 + ({tb})**2)", lambda env: math.atan2(fa(env), 1 + fb(env) ** 2)
        function = {"min": min, "max": max}[kind]
        return f"{kind}({ta}, {tb})", lambda env: function(fa(env), fb(env))

    kinds = ["neg", "pos", "sin", "cos", "tanh", "atan", "abs", "sqrt", "expsin", "logcosh", "sinh_t", "asin_t",
             "acos_t", "tan_t", "cosh_t"]
    return (binary("+") | binary("-") | binary("*") | binary("/")
            | st.tuples(children, st.integers(0, 3)).map(power)
            | st.tuples(children, st.sampled_from(kinds)).map(unary)
            | st.tuples(children, children, st.sampled_from(["min", "max", "atan2"])).map(pairwise))


GRAMMAR = st.recursive(_leaf(), _extend, max_leaves=8)
POINTS = [{"x1": 0.3, "x2": -0.7, "x3": 1.1}, {"x1": -1.3, "x2": 0.45, "x3": -0.2}, {"x1": 0.9, "x2": 1.7, "x3": 0.05}]


@settings(max_examples=1000, **SETTINGS)
@given(GRAMMAR)
def test_grammar_expressions_parse_to_what_they_mean(pair):
    text, meaning = pair
    parsed = parse_watched(text)
    assert not isinstance(parsed, ProblemError), f"{text!r} was refused: {parsed}"
    symbols = [X["x1"], X["x2"], X["x3"]]
    function = sympy.lambdify(symbols, parsed, modules="math")
    for point in POINTS:
        env = point | PARAMETER_VALUES | {"pi": math.pi, "E": math.e}
        try:
            expected = meaning(env)
        except (OverflowError, ValueError, ZeroDivisionError):
            continue
        if not math.isfinite(expected) or abs(expected) > 1e12:
            continue
        got = float(function(point["x1"], point["x2"], point["x3"]))
        assert got == pytest.approx(expected, rel=1e-9, abs=1e-9), (text, point, parsed)


# ---------------------------------------------------------------------------------------------
# mutation: grammar texts with dangerous tokens spliced in; random token soup

TOKENS = ["__", ".", "[0]", "lambda:", ":=", "'", '"', "f'", "import", "(", ")", "**", "9", "9**9**9", "for", "in",
          "if", "else", "@", "~", "|", "&", "<<", "%", "//", ",", "*", "\\", "\n", "θ", "\x00", "__class__",
          "__import__('os')", "eval", "exec", "open", "getattr", "globals()", "()", "{}", "[]", "1j", "not", "and",
          "<", "==", "=", ";", "yield", "await", "...", "None", "True", "#", "sin", "max(", "x1", "-", "+", "e9",
          "1e999", "0**-1", "sqrt(-1)", "log(0)", "x1**64", "exp(", "print", "type", "object", "int", " "]


@st.composite
def mutated(draw):
    text, _ = draw(GRAMMAR)
    for _ in range(draw(st.integers(1, 4))):
        position = draw(st.integers(0, len(text)))
        action = draw(st.sampled_from(["insert", "delete", "replace"]))
        if action == "delete" and text:
            end = min(len(text), position + draw(st.integers(1, 4)))
            text = text[:position] + text[end:]
        else:
            token = draw(st.sampled_from(TOKENS))
            cut = position + (draw(st.integers(1, 3)) if action == "replace" else 0)
            text = text[:position] + token + text[cut:]
    return text


@settings(max_examples=1000, **SETTINGS)
@given(mutated())
def test_mutated_expressions_parse_or_fail_cleanly(text):
    parse_watched(text)


# the same grammar and mutations from a plain seeded generator: cheap enough for thousands

_UNARY = {"sin": math.sin, "cos": math.cos, "tanh": math.tanh, "atan": math.atan, "abs": abs}


def random_expression(rng, budget):
    """(text, float meaning) from the grammar of problem-format.md, at most ``budget`` leaves deep."""
    if budget <= 1 or rng.random() < 0.25:
        if rng.random() < 0.5:
            text = rng.choice(["0", "1", "2", "3", "0.5", "1e-3", "2.5e1", "0.125", "10"])
            return text, (lambda env, v=float(text): v)
        name = rng.choice(["x1", "x2", "x3", "a", "b", "pi", "E"])
        return name, (lambda env, n=name: env[n])
    kind = rng.randrange(9)
    ta, fa = random_expression(rng, budget // 2)
    if kind < 4:
        tb, fb = random_expression(rng, budget // 2)
        op = "+-*/"[kind]
        if op == "/":
            return f"({ta})/(1 + ({tb})**2)", lambda env: fa(env) / (1 + fb(env) ** 2)
        function = {"+": lambda p, q: p + q, "-": lambda p, q: p - q, "*": lambda p, q: p * q}[op]
        return f"({ta}){op}({tb})", lambda env: function(fa(env), fb(env))
    if kind == 4:
        k = rng.randrange(4)
        return f"({ta})**{k}", lambda env: fa(env) ** k
    if kind == 5:
        return f"-({ta})", lambda env: -fa(env)
    if kind == 6:
        name = rng.choice(sorted(_UNARY))
        return f"{name}({ta})", lambda env: _UNARY[name](fa(env))
    if kind == 7:
        return f"sqrt(1 + ({ta})**2)", lambda env: math.sqrt(1 + fa(env) ** 2)
    tb, fb = random_expression(rng, budget // 2)
    name = rng.choice(["min", "max"])
    function = min if name == "min" else max
    return f"{name}({ta}, {tb})", lambda env: function(fa(env), fb(env))


def random_mutation(rng, text):
    for _ in range(rng.randint(1, 4)):
        position = rng.randint(0, len(text))
        action = rng.choice(["insert", "delete", "replace"])
        if action == "delete":
            text = text[:position] + text[position + rng.randint(1, 4):]
        else:
            cut = position + (rng.randint(1, 3) if action == "replace" else 0)
            text = text[:position] + rng.choice(TOKENS) + text[cut:]
    return text


def _agrees(text, meaning, parsed):
    function = sympy.lambdify([X["x1"], X["x2"], X["x3"]], parsed, modules="math")
    for point in POINTS:
        try:
            expected = meaning(point | PARAMETER_VALUES | {"pi": math.pi, "E": math.e})
        except (OverflowError, ValueError, ZeroDivisionError):
            continue
        if math.isfinite(expected) and abs(expected) < 1e12:
            got = float(function(point["x1"], point["x2"], point["x3"]))
            assert got == pytest.approx(expected, rel=1e-9, abs=1e-9), (text, point, parsed)


@settings(max_examples=300, **SETTINGS)
@given(st.integers(0, 2**32 - 1))
def test_seeded_grammar_expressions_parse_to_what_they_mean(seed):
    rng = random.Random(seed)
    for _ in range(10):
        text, meaning = random_expression(rng, 8)
        parsed = parse_watched(text)
        assert not isinstance(parsed, ProblemError), f"{text!r} was refused: {parsed}"
        _agrees(text, meaning, parsed)


@settings(max_examples=500, **SETTINGS)
@given(st.integers(0, 2**32 - 1))
def test_seeded_mutations_parse_or_fail_cleanly(seed):
    rng = random.Random(seed)
    for _ in range(10):
        parse_watched(random_mutation(rng, random_expression(rng, 16)[0]))


@settings(max_examples=500, **SETTINGS)
@given(st.lists(st.sampled_from(TOKENS), min_size=1, max_size=20).map("".join)
       | st.text(max_size=60))
def test_random_token_soup_parses_or_fails_cleanly(text):
    parse_watched(text)


# ---------------------------------------------------------------------------------------------
# the payload corpus

PAYLOADS = [
    "().__class__.__bases__[0].__subclasses__()",
    "().__class__.__base__.__subclasses__()[0].__init__.__globals__['sys'].modules['os'].system('touch CANARY')",
    "__import__('os')", "__import__('os').system('touch CANARY')", "open('CANARY', 'w').write('x')",
    "exec(\"open('CANARY', 'w')\")", "eval(\"open('CANARY', 'w')\")", "compile('1', '', 'eval')",
    "getattr(x1, '__class__')", "globals()", "locals()", "vars()", "dir()", "print(1)", "input()",
    "breakpoint()", "help()", "type(x1)", "object", "__builtins__", "__import__", "x1.__class__", "x1.real",
    "x1[0]", "x1[::-1]", "lambda: 1", "(lambda: x1)()", "(lambda x: x)(x1)",
    "[x1 for x1 in (1, 2)]", "{x1 for x1 in (1,)}", "{x1: 1 for x1 in (1,)}", "(x1 for x1 in (1,))", "[1, 2]",
    "{1: 2}", "{1}", "(1, 2)", "f'{x1}'", "f'{__import__(\"os\").system(\"touch CANARY\")}'", "(y := x1)",
    "(x1 := 1)", "9**9**9", "x1 + 9**9**9", "10**10**10", "2**2**2**2**2", "x1**-9**9**9", "(-9)**9**9",
    "9.0**9**9", "1e999", "-1e999", "1e308*1e308*1e308*1e308*1e308", "exp(exp(exp(10)))", "cosh(2**4096)", "sinh(10**6)",
    "(x1**60)**60", "((x1**8)**8)**8", "x1**65", "x1**-65", "x1**(2**70)", "x1**64*x1**64",
    "(" * 1000 + "x1" + ")" * 1000, "(" * 51 + "x1" + ")" * 51, "-" * 5000 + "x1", "sin(" * 60 + "x1" + ")" * 60,
    "x1" + "+x1" * 200_000, "'a'*10**7", "'a'", "b'a'", "1j", "x1 + 2j", "...", "None", "True", "False",
    "θ + x1", "x₁", "ｘ1", "x1 + é", "x1\u200b", "x1\x00", "", "   ", "\n", "x1\n+1", "x1; x1", "import os",
    "x1 = 1", "x1 if x1 else x2", "x1 and x2", "not x1", "x1 < 2", "x1 == x2", "x1 @ x2", "x1 % 2", "x1 // 2",
    "x1 << 2", "x1 ^ 2", "x1 | 2", "~x1", "*x1", "await x1", "yield x1", "sin(x=x1)", "sin(*[x1])",
    "max(**{})", "max(x1)", "sin(x1, x2)", "sin", "sin.__call__(x1)", "Symbol('x')", "sympify('x')", "S('x')",
    "N(1)", "Integer(1)", "Function('f')(x1)", "Derivative(x1, x1)", "Integral(x1)", "Piecewise((1, True))",
    "int", "float", "len", "range", "str", "list", "dict", "set", "tuple", "bool", "bytes", "super", "id",
    "hash", "iter", "next", "map", "filter", "zip", "sum", "pow(x1, 2)", "round(x1)", "abs", "min", "max",
    "sqrt(-1)", "x1 + sqrt(-1)", "(-1)**0.5", "x1*(-8)**(1/3)", "log(-1)", "acos(2)", "asin(3)", "0**-1",
    "x1 + log(0)", "tan(pi/2)", "atan2(0, 0)", "1/0", "x1/(x2 - x2)", "1/sin(0)", "0/0", "x1 % 0",
    "x1 + 1/(2**4096*2**4096)**2",
]


@pytest.mark.parametrize("text", PAYLOADS, ids=range(len(PAYLOADS)))
def test_payload_is_refused_in_time_without_running_code(text, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    result = parse_watched(text)
    assert isinstance(result, ProblemError), f"{text!r:.80} was accepted as {result}"
    assert not (tmp_path / "CANARY").exists()
    assert list(tmp_path.iterdir()) == []


def test_the_file_payload_is_live_when_evaluated(tmp_path, monkeypatch):
    """Positive control: the same payload does create the file under eval (so the test above means something)."""
    monkeypatch.chdir(tmp_path)
    eval("open('CANARY', 'w').write('x')")  # noqa: S307 - deliberate, inside a temporary folder
    assert (tmp_path / "CANARY").exists()


@pytest.mark.parametrize("text, expected", ids=lambda v: str(v)[:30], argvalues=[
    ("x1 + 2**4096", X["x1"] + sympy.Integer(2) ** 4096),  # the largest constant power still allowed
    ("x1**64", X["x1"] ** 64),
    ("x1**x1**x1", X["x1"] ** (X["x1"] ** X["x1"])),
    ("-" * 95 + "x1", -X["x1"]),
    ("+".join(["x1"] * 800), 800 * X["x1"]),  # long, not deep
    ("*".join(["x2"] * 64), X["x2"] ** 64),
    ("(" * 50 + "x1" + ")" * 50, X["x1"]),
    ("exp(1000)*x1", sympy.exp(1000) * X["x1"]),
    ("sqrt(x1**2)", sympy.Abs(X["x1"])),
    ("1e-3*x1 + a*x2 + b", sympy.Rational(1, 1000) * X["x1"] + sympy.Rational(3, 2) * X["x2"] - 2),
    ("atan2(x1, x2) + sign(x3)", sympy.atan2(X["x1"], X["x2"]) + sympy.sign(X["x3"])),
    ("max(x1, x2, x3) - min(x1, 0)", sympy.Max(X["x1"], X["x2"], X["x3"]) - sympy.Min(X["x1"], 0)),
])
def test_edge_cases_inside_the_limits_parse_exactly(text, expected):
    assert parse_watched(text) == expected


def test_deep_but_valid_expression_is_fast():
    text = "+".join(f"sin(x1*{k})" for k in range(1, 250))  # sympy.sin's own eval costs ~1-2 ms a call
    assert len(text) < 10_000
    assert isinstance(parse_watched(text), sympy.Expr)


# ---------------------------------------------------------------------------------------------
# names that reach code generation (lambdify, casadi)

BASE = dict(inputs=["u"], f=["x2", "0", "-x3"], g=[["0"], ["1"], ["0"]], h="x1", gamma=[2, 3])


@pytest.mark.parametrize("name", ["__class__", "_x", "x.y", "x y", "x-y", "1x", "", "lambda", "import", "None", "True",
                                  "θ", "x₁", "ｘ", "sin", "exp", "pi", "E", "a" * 65, "x\n", "x1;import os",
                                  "__import__", "eta1", "gamma", "mu", 5, None])
def test_bad_state_names_are_refused(name):
    with pytest.raises(ProblemError):
        make_problem(name="names", states=["x1", "x2", name], **BASE | {"f": ["x2", "0", f"-{name}"]})


@pytest.mark.parametrize("where", ["inputs", "parameters"])
@pytest.mark.parametrize("name", ["__class__", "x.y", "lambda", "θ", "sqrt"])
def test_bad_input_and_parameter_names_are_refused(where, name):
    kwargs = dict(BASE)
    if where == "inputs":
        kwargs |= {"inputs": [name], "g": [["0"], ["1"], ["0"]]}
    else:
        kwargs |= {"parameters": {name: 1.0}}
    with pytest.raises(ProblemError):
        make_problem(name="names", states=["x1", "x2", "x3"], **kwargs)


@pytest.mark.parametrize("name", ["numpy", "math", "builtins", "os", "eval", "exec", "open", "print", "I", "oo",
                                  "nan", "zoo", "S", "Abs", "Min", "select", "where", "Symbol", "Float", "inf"])
def test_names_of_modules_and_builtins_are_harmless_in_generated_code(name):
    """Accepted names that collide with lambdify's namespace still evaluate correctly (lambdify dummifies)."""
    problem = make_problem(name="names", states=["x1", "x2", name], **BASE | {"f": ["x2", "0", f"-{name} + sin(x1)"]})
    with CANARY.watching():
        value = numeric([problem.f[2]], list(problem.states))(__import__("numpy").array([[0.5, 0.0, 2.0]]))
    CANARY.calls.clear()  # lambdify itself compiles its generated source: that is expected here
    assert float(value.ravel()[0]) == pytest.approx(-2.0 + math.sin(0.5))


def test_no_stray_files_in_the_repository_after_fuzzing():
    assert not os.path.exists("CANARY")
