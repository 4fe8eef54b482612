"""The problem model: a validated, symbolic description of xdot = f(x) + g(x) u with a CBF h.

A ``Problem`` is built from a TOML file (``load_problem``) or from Python
(``make_problem``, strings or sympy expressions). Both go through ``problem_from_data``, which
checks every key of ../shared/problem-format.md and raises ``ProblemError`` naming the file,
the key path and the fix. Expression strings are parsed by ``certify.model.expressions`` only.
"""

from __future__ import annotations

import difflib
import hashlib
import json
import re
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import sympy

from certify.model.synthesis_settings import KEYS, SynthesisSettings, parse_synthesis
from certify.errors import ProblemError
from certify.model.expressions import check_sympy_expression, parse_expression, validate_name
from certify.model.input_bounds import InputBox, InputPolytope, admissible_inputs
from certify.model.toml_hints import toml_quote_hint

NAME_RE = r"[a-z0-9-]+"

_SCHEMA: dict[str, set[str]] = {
    "problem": {"name", "title", "description"},
    "system": {"states", "inputs"},
    "inputs": {"bounds", "polytope"},  # input bounds, certify/model/input_bounds.py
    "parameters": set(),  # any declared name
    "dynamics": {"xdot", "f", "g"},
    "cbf": {"h", "gamma", "k"},
    "internal": {"eta", "style"},
    "domain": {"bounds", "constraints"},
    "feedback": {"kappa"},
    "filter": {"equalities", "clf", "clf_rate", "clf_relaxed"},
    "reference": {"u", "lqr"},
    "simulation": {"x0", "t_final", "dt"},
    "synthesis": KEYS,
}
INTERNAL_STYLES = ("h-only", "plain")
"""Automatic internal coordinates: 'h-only' (dynamics see phi only through phi_1 = h where
possible, DESIGN.md) or 'plain' (a basis of the null space of g, the paper's choice)."""


@dataclass(frozen=True)
class LQRSpec:
    """LQR reference controller u = -K (x - x_e) for linear systems (diagonal or full Q, R)."""

    Q: sympy.ImmutableMatrix
    R: sympy.ImmutableMatrix
    x_e: tuple[sympy.Expr, ...]


@dataclass(frozen=True)
class FilterSpec:
    """Extra terms of the safety-filter QP (problem-format.md [filter])."""

    equalities: tuple[sympy.Expr, ...] = ()
    clf: sympy.Expr | None = None
    clf_rate: float = 1.0
    clf_relaxed: bool = True


@dataclass(frozen=True)
class Problem:
    """A validated problem. Symbols are real sympy Symbols; parameters are substituted exactly.

    Shapes: ``f`` is n x 1, ``g`` is n x m (sympy immutable matrices).
    ``gamma``/``k`` are as given (at most one is set); their length is checked against the
    relative degree by the normal form, which knows r.
    ``kappa`` is over the symbols ``eta_symbols`` (eta1, eta2, ...) and ``gamma``.
    """

    name: str
    title: str
    states: tuple[sympy.Symbol, ...]
    inputs: tuple[sympy.Symbol, ...]
    parameters: Mapping[str, sympy.Expr]
    f: sympy.ImmutableMatrix
    g: sympy.ImmutableMatrix
    h: sympy.Expr
    gamma: tuple[sympy.Expr, ...] | None = None
    k: tuple[sympy.Expr, ...] | None = None
    internal: tuple[sympy.Expr, ...] | None = None
    internal_style: str = "h-only"
    bounds: Mapping[sympy.Symbol, tuple[sympy.Expr, sympy.Expr]] = field(default_factory=dict)
    constraints: tuple[sympy.Expr, ...] = ()
    input_bounds: InputBox = field(default_factory=dict)  # the box U per input; empty: U = R^m
    input_polytope: InputPolytope = ()  # rows a'u <= b of [inputs] polytope that U adds to the box
    kappa: sympy.Expr | None = None
    filter: FilterSpec = field(default_factory=FilterSpec)
    reference_u: tuple[sympy.Expr, ...] | None = None
    reference_lqr: LQRSpec | None = None
    x0: tuple[sympy.Expr, ...] | None = None
    t_final: float = 20.0
    dt: float = 1e-3
    source: str = "<python>"
    source_text: str = field(default="", compare=False, repr=False)
    data: Mapping[str, Any] = field(default_factory=dict, compare=False, repr=False)
    overrides: Mapping[str, float] = field(default_factory=dict, compare=False, repr=False)
    """[parameters] values given over the text's (``load_problem(path, parameters)``, sweeps)."""
    synthesis: SynthesisSettings = field(default_factory=SynthesisSettings, compare=False)

    @property
    def has_input_bounds(self) -> bool:
        """U is not R^m: a box side or a polytope row ([inputs] bounds / polytope)."""
        return bool(self.input_bounds) or bool(self.input_polytope)

    @property
    def n(self) -> int:
        return len(self.states)

    @property
    def m(self) -> int:
        return len(self.inputs)

    @property
    def xdot(self) -> sympy.ImmutableMatrix:
        """f(x) + g(x) u as an n x 1 matrix."""
        return sympy.ImmutableMatrix(self.f + self.g * sympy.Matrix(self.inputs))

    @property
    def eta_symbols(self) -> tuple[sympy.Symbol, ...]:
        """Symbols eta1..eta(n-1) that user expressions may use for internal coordinates."""
        return eta_symbols(self.n - 1)

    @property
    def is_linear(self) -> bool:
        """f affine in x, g constant and h affine: the exact LMI path applies."""
        return _is_affine(list(self.f) + [self.h], self.states) and all(
            not (entry.free_symbols & set(self.states)) for entry in self.g
        )

    @property
    def sha256(self) -> str:
        """Hash of the problem text (the file, or a canonical dump of the Python data)."""
        return hashlib.sha256(self.source_text.encode()).hexdigest()

    def with_parameters(self, **values: float) -> Problem:
        """The same problem with some parameters overridden (re-validated from the raw data)."""
        return problem_from_data(dict(self.data), source=self.source, source_text=self.source_text,
                                 overrides=values)


GAMMA = sympy.Symbol("gamma", positive=True)
"""The CBF rate symbol that a user kappa may use (gamma_min; follows the bisection)."""


def eta_symbols(count: int) -> tuple[sympy.Symbol, ...]:
    return tuple(sympy.Symbol(f"eta{i + 1}", real=True) for i in range(count))


def _is_affine(exprs: Sequence[sympy.Expr], symbols: Sequence[sympy.Symbol]) -> bool:
    for expr in exprs:
        for s in symbols:
            derivative = sympy.diff(expr, s)
            if derivative.free_symbols & set(symbols):
                return False
    return True


def load_problem(path: str | Path, parameters: Mapping[str, float] | None = None) -> Problem:
    """Read and validate a TOML problem file; ``parameters`` override [parameters] values."""
    path = Path(path)
    where = str(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise ProblemError("file not found", where=where) from None
    except IsADirectoryError:
        raise ProblemError("is a directory, expected a .toml problem file", where=where) from None
    except OSError as error:
        raise ProblemError(f"cannot read the file: {error.strerror}", where=where) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ProblemError("the file is not UTF-8 text", where=where) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ProblemError(f"TOML syntax error: {error}{toml_quote_hint(text, error)}", where=where) from None
    return problem_from_data(data, source=where, source_text=text, overrides=parameters)


def make_problem(
    *,
    name: str,
    states: Sequence[str],
    inputs: Sequence[str],
    h: str | sympy.Expr,
    xdot: Sequence[str | sympy.Expr] | None = None,
    f: Sequence[str | sympy.Expr] | None = None,
    g: Sequence[Sequence[str | sympy.Expr]] | None = None,
    gamma: Sequence[float] | None = None,
    k: Sequence[float] | None = None,
    parameters: Mapping[str, float | str] | None = None,
    title: str = "",
    input_bounds: Mapping[str, Sequence[float | str]] | None = None,
    input_polytope: Mapping[str, Sequence[Any]] | None = None,
    **sections: Mapping[str, Any],
) -> Problem:
    """Build a Problem from Python: strings are parsed safely, sympy expressions are checked.

    Extra sections (``internal=``, ``domain=``, ``feedback=``, ``filter=``, ``reference=``,
    ``simulation=``) take the same dicts as the TOML tables; ``input_bounds={"u": [-10, 10]}`` is the
    ``[inputs] bounds`` table (float("inf") for an open side), ``input_polytope={"A": [[1, 1]], "b": [2]}`` the
    ``[inputs] polytope`` table. Sympy expressions must use
    ``sympy.Symbol(name, real=True)`` for states and inputs, or plain Symbols of the same names.
    """
    data: dict[str, Any] = {
        "problem": {"name": name, "title": title},
        "system": {"states": list(states), "inputs": list(inputs)},
        "dynamics": {},
        "cbf": {"h": h},
    }
    if parameters:
        data["parameters"] = dict(parameters)
    for key, value in (("xdot", xdot), ("f", f), ("g", g)):
        if value is not None:
            data["dynamics"][key] = [list(row) for row in value] if key == "g" else list(value)
    if gamma is not None:
        data["cbf"]["gamma"] = list(gamma)
    if k is not None:
        data["cbf"]["k"] = list(k)
    data.update({key: dict(value) for key, value in sections.items()})
    if input_bounds is not None:
        data["inputs"] = {"bounds": {str(u): list(pair) if isinstance(pair, (list, tuple)) else pair
                                     for u, pair in input_bounds.items()}}
    if input_polytope is not None:
        data.setdefault("inputs", {})["polytope"] = {key: list(value) for key, value in input_polytope.items()}
    return problem_from_data(data, source="<python>", source_text=_json_text(data))


def _json_text(data: Mapping[str, Any]) -> str:
    """The Python data as JSON text (sympy expressions written as strings), re-readable by ``certify check``."""

    def plain(value: Any) -> Any:
        if isinstance(value, sympy.Basic):
            return sympy.sstr(value)
        if isinstance(value, Mapping):
            return {str(k): plain(v) for k, v in value.items()}
        if isinstance(value, (list, tuple)):
            return [plain(v) for v in value]
        return value

    return json.dumps(plain(data), sort_keys=True, default=lambda v: float(v) if hasattr(v, '__float__') else str(v))


def problem_from_text(text: str, *, source: str, overrides: Mapping[str, float] | None = None) -> Problem:
    """A Problem from the text a certificate stores: a TOML file's text, or the JSON text of ``make_problem``."""
    stripped = text.lstrip()
    if stripped.startswith("{"):
        try:
            data = json.loads(text)
        except json.JSONDecodeError as error:
            raise ProblemError(f"the problem text is not JSON: {error}", where=source) from None
    else:
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as error:
            raise ProblemError(f"TOML syntax error: {error}{toml_quote_hint(text, error)}", where=source) from None
    return problem_from_data(data, source=source, source_text=text, overrides=overrides)


class _Reader:
    """Typed access to the raw data with errors that name the key path."""

    def __init__(self, where: str):
        self.where = where

    def fail(self, key: str, message: str) -> ProblemError:
        return ProblemError(message, where=self.where, key=key)

    def table(self, data: Mapping[str, Any], key: str, required: bool = False) -> dict[str, Any]:
        value = data.get(key)
        if value is None:
            if required:
                raise self.fail(key, f"missing required table [{key}]")
            return {}
        if not isinstance(value, Mapping):
            raise self.fail(key, f"[{key}] must be a table")
        return dict(value)

    def required(self, table: Mapping[str, Any], section: str, key: str) -> Any:
        if key not in table:
            raise self.fail(f"{section}.{key}", f"missing required key '{key}' in [{section}]")
        return table[key]

    def string_list(self, value: Any, key: str, nonempty: bool = True) -> list[Any]:
        if not isinstance(value, list):
            raise self.fail(key, f"must be a list, got {type(value).__name__}")
        if nonempty and not value:
            raise self.fail(key, "must not be empty")
        return value

    def positive_number(self, value: Any, key: str) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0 or value == float("inf"):
            raise self.fail(key, f"must be a positive finite number, got {value!r}")
        return float(value)

    def check_keys(self, data: Mapping[str, Any]) -> None:
        for section, value in data.items():
            if section not in _SCHEMA:
                hint = difflib.get_close_matches(section, list(_SCHEMA), n=1)
                fix = f" (did you mean [{hint[0]}]?)" if hint else f" (known: {', '.join(_SCHEMA)})"
                raise self.fail(section, f"unknown table [{section}]{fix}")
            allowed = _SCHEMA[section]
            if allowed and isinstance(value, Mapping):
                for key in value:
                    if key not in allowed:
                        hint = difflib.get_close_matches(key, list(allowed), n=1)
                        fix = f" (did you mean '{hint[0]}'?)" if hint else f" (known: {', '.join(sorted(allowed))})"
                        raise self.fail(f"{section}.{key}", f"unknown key '{key}' in [{section}]{fix}")


def problem_from_data(
    data: Mapping[str, Any],
    *,
    source: str = "<python>",
    source_text: str = "",
    overrides: Mapping[str, float] | None = None,
) -> Problem:
    """Validate raw problem data (a parsed TOML document) into a Problem.

    Long because it validates the file's tables one after another in the order of problem-format.md, each with its own key path in the messages.
    """
    read = _Reader(source)
    read.check_keys(data)

    meta = read.table(data, "problem", required=True)
    name = read.required(meta, "problem", "name")
    if not isinstance(name, str) or not re.fullmatch(NAME_RE, name):
        raise read.fail("problem.name", f"must match [a-z0-9-]+ (lower-case letters, digits, '-'), got {name!r}")
    title = meta.get("title", "")
    if not isinstance(title, str):
        raise read.fail("problem.title", "must be a string")

    system = read.table(data, "system", required=True)
    state_names = read.string_list(read.required(system, "system", "states"), "system.states")
    input_names = read.string_list(read.required(system, "system", "inputs"), "system.inputs")
    declared: set[str] = set()
    for key, names in (("system.states", state_names), ("system.inputs", input_names)):
        for i, item in enumerate(names):
            validate_name(item, where=source, key=f"{key}[{i}]")
            if item in declared:
                raise read.fail(f"{key}[{i}]", f"name {item!r} is declared twice")
            declared.add(item)
    states = tuple(sympy.Symbol(s, real=True) for s in state_names)
    inputs = tuple(sympy.Symbol(u, real=True) for u in input_names)
    n = len(states)
    reserved_internal = {str(s) for s in eta_symbols(n)} | {"gamma", "mu", "t"}
    for key, names in (("system.states", state_names), ("system.inputs", input_names)):
        for i, item in enumerate(names):
            if item in reserved_internal or re.fullmatch(r"gamma_\d+|eta\d+|xi\d+|phi\d+", item):
                raise read.fail(f"{key}[{i}]", f"name {item!r} is reserved by certify (eta1.., xi1.., phi1.., gamma, mu, t): rename it")

    parameters = _parameters(read, data, declared, overrides)
    names: dict[str, sympy.Expr] = {str(s): s for s in states + inputs}
    names.update(parameters)
    state_set, input_set = set(states), set(inputs)

    def expr(value: Any, key: str, allowed: Mapping[str, sympy.Expr] = names) -> sympy.Expr:
        if isinstance(value, sympy.Basic):
            symbols = {v for v in allowed.values() if isinstance(v, sympy.Symbol)}
            checked = check_sympy_expression(value, symbols | _plain_aliases(value, allowed), where=source, key=key)
            return checked.subs(_alias_map(checked, allowed)).subs(
                {sympy.Symbol(p): v for p, v in parameters.items()})
        return parse_expression(value, allowed, where=source, key=key)

    f, g = _dynamics(read, data, expr, states, inputs)
    cbf = read.table(data, "cbf", required=True)
    h = expr(read.required(cbf, "cbf", "h"), "cbf.h", {k: v for k, v in names.items() if v not in input_set})
    if not (h.free_symbols & state_set):
        raise read.fail("cbf.h", "h does not depend on the state: a CBF must be a function of x")
    gamma, k = _rates(read, cbf, expr, parameters)

    internal_table = read.table(data, "internal")
    internal = None
    if "eta" in internal_table:
        items = read.string_list(internal_table["eta"], "internal.eta")
        state_only = {str(s): s for s in states} | parameters
        internal = tuple(expr(item, f"internal.eta[{i}]", state_only) for i, item in enumerate(items))
        for i, item in enumerate(internal):
            if not (item.free_symbols & state_set):
                raise read.fail(f"internal.eta[{i}]", "an internal coordinate must depend on the state")
    style = internal_table.get("style", "h-only")
    if style not in INTERNAL_STYLES:
        raise read.fail("internal.style", f"must be one of {', '.join(INTERNAL_STYLES)}, got {style!r}")

    bounds, constraints = _domain(read, data, expr, states, parameters, names)
    kappa = _kappa(read, data, expr, parameters, n)
    filt = _filter(read, data, expr, names, states, inputs, parameters)
    reference_u, lqr = _reference(read, data, expr, states, inputs, parameters, names)
    if lqr is not None and not _linear_system(f, g, states):
        raise read.fail("reference.lqr", "an LQR reference needs linear dynamics (f affine in x, g constant); "
                                         "give reference.u expressions instead")
    x0, t_final, dt = _simulation(read, data, expr, parameters, n)
    box, polytope = admissible_inputs(data, expr, inputs, parameters, source)

    return Problem(
        name=name, title=title, states=states, inputs=inputs, parameters=parameters,
        f=sympy.ImmutableMatrix(f), g=sympy.ImmutableMatrix(g), h=h, gamma=gamma, k=k,
        internal=internal, internal_style=style, bounds=bounds, constraints=constraints, kappa=kappa,
        filter=filt, reference_u=reference_u, reference_lqr=lqr, x0=x0, t_final=t_final, dt=dt,
        source=source, source_text=source_text, data=dict(data), input_bounds=box, input_polytope=polytope,
        overrides={key: float(value) for key, value in (overrides or {}).items()},
        synthesis=parse_synthesis(read.table(data, "synthesis"), read.fail),
    )


def _plain_aliases(expr: sympy.Basic, allowed: Mapping[str, sympy.Expr]) -> set[sympy.Symbol]:
    """Plain (assumption-free) Symbols whose names are declared, accepted from the Python API."""
    return {s for s in expr.free_symbols if isinstance(s, sympy.Symbol) and s.name in allowed}


def _alias_map(expr: sympy.Basic, allowed: Mapping[str, sympy.Expr]) -> dict[sympy.Symbol, sympy.Expr]:
    return {s: allowed[s.name] for s in expr.free_symbols if isinstance(s, sympy.Symbol) and s.name in allowed}


def _linear_system(f: sympy.Matrix, g: sympy.Matrix, states: Sequence[sympy.Symbol]) -> bool:
    return _is_affine(list(f), states) and all(not (entry.free_symbols & set(states)) for entry in g)


def _parameters(read: _Reader, data: Mapping[str, Any], declared: set[str],
                overrides: Mapping[str, float] | None) -> dict[str, sympy.Expr]:
    table = read.table(data, "parameters")
    overrides = dict(overrides or {})
    for key in overrides:
        if key not in table:
            raise read.fail(f"parameters.{key}", f"cannot override unknown parameter '{key}' "
                                                 f"(declared: {', '.join(table) or 'none'})")
    values: dict[str, sympy.Expr] = {}
    for key, value in table.items():
        path = f"parameters.{key}"
        validate_name(key, where=read.where, key=path)
        if key in declared:
            raise read.fail(path, f"parameter '{key}' has the name of a state or input")
        if key in overrides:
            value = overrides[key]
        if isinstance(value, sympy.Basic):
            parsed = check_sympy_expression(value, set(), where=read.where, key=path) if not value.free_symbols \
                else value.subs({sympy.Symbol(p): v for p, v in values.items()})
        else:
            later = {name: sympy.Symbol(name) for name in table if name not in values and name != key}
            parsed = parse_expression(value, values | later, where=read.where, key=path)
            uses_later = sorted(str(s) for s in parsed.free_symbols if str(s) in later)
            if uses_later:
                raise read.fail(path, f"uses {', '.join(uses_later)}, declared later: a parameter may only refer "
                                      "to parameters above it")
        if parsed.free_symbols:
            raise read.fail(path, f"a parameter must evaluate to a number (uses {parsed.free_symbols})")
        if parsed.is_real is False or not parsed.is_finite:
            raise read.fail(path, f"parameter '{key}' is not a finite real number: {parsed}")
        values[key] = parsed
    return values


def _dynamics(read: _Reader, data: Mapping[str, Any], expr, states, inputs) -> tuple[sympy.Matrix, sympy.Matrix]:
    table = read.table(data, "dynamics", required=True)
    n, m = len(states), len(inputs)
    if "xdot" in table and ("f" in table or "g" in table):
        raise read.fail("dynamics", "give either xdot or f and g, not both")
    if "xdot" in table:
        items = read.string_list(table["xdot"], "dynamics.xdot")
        if len(items) != n:
            raise read.fail("dynamics.xdot", f"has {len(items)} entries but there are {n} states")
        f = sympy.zeros(n, 1)
        g = sympy.zeros(n, m)
        zero_input = {u: 0 for u in inputs}
        for i, item in enumerate(items):
            key = f"dynamics.xdot[{i}]"
            rhs = expr(item, key)
            for j, u in enumerate(inputs):
                g[i, j] = sympy.diff(rhs, u).subs(zero_input)
            f[i] = rhs.subs(zero_input)
            remainder = rhs - f[i] - sum(g[i, j] * u for j, u in enumerate(inputs))
            if remainder != 0 and sympy.simplify(remainder) != 0:
                raise read.fail(key, f"xdot is not affine in the inputs ({', '.join(map(str, inputs))}): "
                                     "certify needs xdot = f(x) + g(x) u")
        return f, g
    if "f" not in table or "g" not in table:
        raise read.fail("dynamics", "missing required key: give xdot, or both f and g")
    f_items = read.string_list(table["f"], "dynamics.f")
    if len(f_items) != n:
        raise read.fail("dynamics.f", f"has {len(f_items)} entries but there are {n} states")
    g_rows = read.string_list(table["g"], "dynamics.g")
    if len(g_rows) != n or any(not isinstance(row, list) or len(row) != m for row in g_rows):
        raise read.fail("dynamics.g", f"must be an n x m list of lists ({n} rows of {m} entries, one column per input)")
    f = sympy.Matrix([expr(item, f"dynamics.f[{i}]") for i, item in enumerate(f_items)])
    g = sympy.Matrix([[expr(item, f"dynamics.g[{i}][{j}]") for j, item in enumerate(row)]
                      for i, row in enumerate(g_rows)])
    for (i, j), entry in zip(((i, j) for i in range(n) for j in range(m)), g):
        if entry.free_symbols & set(inputs):
            raise read.fail(f"dynamics.g[{i}][{j}]", "g must not depend on the inputs")
    for i, entry in enumerate(f):
        if entry.free_symbols & set(inputs):
            raise read.fail(f"dynamics.f[{i}]", "f must not depend on the inputs")
    return f, g


def _rates(read: _Reader, cbf: Mapping[str, Any], expr, parameters) -> tuple[tuple | None, tuple | None]:
    if "gamma" in cbf and "k" in cbf:
        raise read.fail("cbf", "give either gamma or k, not both")
    if "gamma" not in cbf and "k" not in cbf:
        raise read.fail("cbf", "missing required key: give gamma (the roots -gamma_i) or k (the coefficient vector)")
    key = "gamma" if "gamma" in cbf else "k"
    items = read.string_list(cbf[key], f"cbf.{key}")
    values = []
    for i, item in enumerate(items):
        value = expr(item, f"cbf.{key}[{i}]", parameters)
        if value.free_symbols or value.is_real is False:
            raise read.fail(f"cbf.{key}[{i}]", "must be a real number")
        if key == "gamma" and not value > 0:
            raise read.fail(f"cbf.gamma[{i}]", f"gamma must be positive, got {value}")
        values.append(value)
    return (tuple(values), None) if key == "gamma" else (None, tuple(values))


def _domain(read: _Reader, data, expr, states, parameters, names):
    table = read.table(data, "domain")
    bounds: dict[sympy.Symbol, tuple[sympy.Expr, sympy.Expr]] = {}
    raw_bounds = table.get("bounds", {})
    if not isinstance(raw_bounds, Mapping):
        raise read.fail("domain.bounds", "must be a table {state = [low, high], ...}")
    by_name = {str(s): s for s in states}
    for state, pair in raw_bounds.items():
        key = f"domain.bounds.{state}"
        if state not in by_name:
            raise read.fail(key, f"'{state}' is not a state (states: {', '.join(by_name)})")
        if not isinstance(pair, list) or len(pair) != 2:
            raise read.fail(key, "must be a pair [low, high]")
        low, high = (expr(v, f"{key}[{i}]", parameters) for i, v in enumerate(pair))
        if low.free_symbols or high.free_symbols or not (high > low):
            raise read.fail(key, f"needs numbers with low < high, got [{low}, {high}]")
        bounds[by_name[state]] = (low, high)
    raw_constraints = table.get("constraints", [])
    if not isinstance(raw_constraints, list):
        raise read.fail("domain.constraints", "must be a list of 'expr >= 0' strings")
    state_names = {str(s): s for s in states} | parameters
    constraints = tuple(expr(c, f"domain.constraints[{i}]", state_names) for i, c in enumerate(raw_constraints))
    return bounds, constraints


def _kappa(read: _Reader, data, expr, parameters, n: int):
    table = read.table(data, "feedback")
    if "kappa" not in table:
        return None
    allowed = dict(parameters) | {str(s): s for s in eta_symbols(n - 1)} | {"gamma": GAMMA}
    return expr(table["kappa"], "feedback.kappa", allowed)


def _filter(read: _Reader, data, expr, names, states, inputs, parameters) -> FilterSpec:
    table = read.table(data, "filter")
    raw = table.get("equalities", [])
    if not isinstance(raw, list):
        raise read.fail("filter.equalities", "must be a list of 'expr' strings meaning expr == 0")
    equalities = []
    for i, item in enumerate(raw):
        key = f"filter.equalities[{i}]"
        value = expr(item, key)
        if not (value.free_symbols & set(inputs)):
            raise read.fail(key, "an equality of the filter must involve the inputs")
        if not _is_affine([value], inputs):
            raise read.fail(key, "must be affine in the inputs (a QP equality constraint)")
        equalities.append(value)
    clf = None
    clf_text = table.get("clf", "")
    if clf_text not in ("", None):
        allowed = {str(s): s for s in states} | parameters | {str(s): s for s in eta_symbols(len(states) - 1)}
        clf = expr(clf_text, "filter.clf", allowed)
    rate = read.positive_number(table.get("clf_rate", 1.0), "filter.clf_rate")
    relaxed = table.get("clf_relaxed", True)
    if not isinstance(relaxed, bool):
        raise read.fail("filter.clf_relaxed", "must be true or false")
    return FilterSpec(tuple(equalities), clf, rate, relaxed)


def _reference(read: _Reader, data, expr, states, inputs, parameters, names):
    table = read.table(data, "reference")
    if "u" in table and "lqr" in table:
        raise read.fail("reference", "give either u or lqr, not both")
    n, m = len(states), len(inputs)
    allowed = {str(s): s for s in states} | parameters
    if "u" in table:
        items = read.string_list(table["u"], "reference.u")
        if len(items) != m:
            raise read.fail("reference.u", f"has {len(items)} entries but there {'is' if m == 1 else 'are'} {m} "
                                           f"input{'' if m == 1 else 's'}")
        return tuple(expr(item, f"reference.u[{i}]", allowed) for i, item in enumerate(items)), None
    if "lqr" in table:
        lqr = table["lqr"]
        if not isinstance(lqr, Mapping):
            raise read.fail("reference.lqr", "must be a table { Q = [...], R = [...], x_e = [...] }")
        unknown = set(lqr) - {"Q", "R", "x_e"}
        if unknown:
            raise read.fail(f"reference.lqr.{sorted(unknown)[0]}", "unknown key (known: Q, R, x_e)")
        Q = _weight(read, lqr.get("Q"), n, "reference.lqr.Q", expr, parameters)
        R = _weight(read, lqr.get("R"), m, "reference.lqr.R", expr, parameters)
        x_e_raw = lqr.get("x_e", [0] * n)
        items = read.string_list(x_e_raw, "reference.lqr.x_e")
        if len(items) != n:
            raise read.fail("reference.lqr.x_e", f"has {len(items)} entries but there are {n} states")
        x_e = tuple(expr(v, f"reference.lqr.x_e[{i}]", parameters) for i, v in enumerate(items))
        return None, LQRSpec(Q, R, x_e)
    return None, None


def _weight(read: _Reader, value, size: int, key: str, expr, parameters) -> sympy.ImmutableMatrix:
    if value is None:
        raise read.fail(key, "missing (a list of diagonal weights or a matrix)")
    items = read.string_list(value, key)
    if all(isinstance(row, list) for row in items):
        if len(items) != size or any(len(row) != size for row in items):
            raise read.fail(key, f"must be {size} x {size}")
        matrix = sympy.Matrix([[expr(v, f"{key}[{i}][{j}]", parameters) for j, v in enumerate(row)]
                               for i, row in enumerate(items)])
    else:
        if len(items) != size:
            raise read.fail(key, f"has {len(items)} diagonal entries, expected {size}")
        matrix = sympy.diag(*[expr(v, f"{key}[{i}]", parameters) for i, v in enumerate(items)])
    if matrix != matrix.T:
        raise read.fail(key, "must be symmetric")
    eigen = [complex(e) for e in matrix.evalf().eigenvals(multiple=True)]
    if key.endswith("R") and min(e.real for e in eigen) <= 0:
        raise read.fail(key, "R must be positive definite")
    if min(e.real for e in eigen) < 0:
        raise read.fail(key, "Q must be positive semidefinite")
    return sympy.ImmutableMatrix(matrix)


def _simulation(read: _Reader, data, expr, parameters, n: int):
    table = read.table(data, "simulation")
    x0 = None
    if "x0" in table:
        items = read.string_list(table["x0"], "simulation.x0")
        if len(items) != n:
            raise read.fail("simulation.x0", f"has {len(items)} entries but there are {n} states")
        x0 = tuple(expr(v, f"simulation.x0[{i}]", parameters) for i, v in enumerate(items))
    t_final = read.positive_number(table.get("t_final", 20.0), "simulation.t_final")
    dt = read.positive_number(table.get("dt", 1e-3), "simulation.dt")
    if dt > t_final:
        raise read.fail("simulation.dt", f"dt = {dt} is larger than t_final = {t_final}")
    return x0, t_final, dt
