"""Shared test helpers: loading bundled problems, variants of them, equality of expressions."""

from __future__ import annotations

import contextlib
import copy
import fcntl
import hashlib
import io
import json
import pickle
import tempfile
import tomllib
from fractions import Fraction
from pathlib import Path
from typing import Any, Callable, TypeVar

import numpy as np
import sympy

from certify.model.problem import Problem, load_problem, problem_from_data, problem_from_text

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent
PROBLEMS = ROOT / "problems"
BAD_PROBLEMS = TESTS / "bad_problems"

SCRATCH: Path | None = None
"""pytest's session folder (set by conftest.py), so that tests write nowhere but pytest's own temporary folders."""

SHARED: Path | None = None
"""The folder of this test session that every xdist worker sees (set by conftest.py): `session_once` results."""

T = TypeVar("T")
_ONCE: dict[str, Any] = {}
_COMPUTING: list[str] = []


def scratch_dir(prefix: str) -> Path:
    """A fresh folder under pytest's session folder (under the system temp folder only outside pytest)."""
    return Path(tempfile.mkdtemp(prefix=prefix, dir=SCRATCH))


def bundled(name: str, **parameters: float) -> Problem:
    return load_problem(PROBLEMS / f"{name}.toml", parameters or None)


def variant(name: str, **tables) -> Problem:
    """A bundled problem with some tables replaced (e.g. internal={'style': 'plain'})."""
    data = tomllib.loads((PROBLEMS / f"{name}.toml").read_text())
    for table, value in tables.items():
        if value is None:
            data.pop(table, None)
        else:
            data[table] = value
    return problem_from_data(data, source=f"{name} (variant)")


def spiral_one_shot() -> Problem:
    """problems/nonlinear-spiral.toml with [synthesis] kappa_alternations = 0: the designed square's certificate
    (the bundled file has no [synthesis] table; its default escalates to the V-kappa alternation)."""
    text = (PROBLEMS / "nonlinear-spiral.toml").read_text()
    assert "[synthesis]" not in text
    return problem_from_text(text + "\n[synthesis]\nkappa_alternations = 0\n",
                             source="nonlinear-spiral, kappa_alternations = 0")


def polynomial_values(poly: dict) -> Callable:
    """p(w) of a certificate's polynomial ({"exponents", "coefficients"}, columns in the order of its variables),
    evaluated here with powers by repeated multiplication: w of shape (N, n) -> (N,), a point (n,) -> float."""
    exponents = np.asarray(poly["exponents"], dtype=int)
    coefficients = np.asarray(poly["coefficients"], dtype=float)
    degree = int(exponents.max(initial=0))

    def value(w):
        w = np.asarray(w, dtype=float)
        points = np.atleast_2d(w)
        powers = [np.ones_like(points)]
        for _ in range(degree):
            powers.append(powers[-1] * points)
        table = np.stack(powers)  # (degree + 1, N, n)
        monomials = np.prod([table[exponents[:, i], :, i] for i in range(points.shape[1])], axis=0)
        out = coefficients @ monomials
        return float(out[0]) if w.ndim == 1 else out

    return value


def same(a: sympy.Expr, b: sympy.Expr) -> bool:
    return sympy.simplify(sympy.expand(a - b)) == 0


def symbols(problem: Problem) -> dict[str, sympy.Symbol]:
    return {str(s): s for s in problem.states + problem.inputs}


def session_once(key: str, compute: Callable[[], T]) -> T:
    """compute() once per test session, shared by the xdist workers; each caller gets its own deep copy.

    The first worker to ask computes under an exclusive lock on SHARED/<digest>.lock and pickles the value
    there; the others wait on the lock and unpickle it. A compute() that raises is not stored (the next
    caller computes again and sees the same error). compute() must not call session_once itself (two
    workers holding each other's locks would wait forever), so nesting raises.
    """
    if _COMPUTING:
        raise RuntimeError(f"session_once({key!r}) inside the computation of {_COMPUTING[-1]!r}")
    if key not in _ONCE:
        folder = SHARED if SHARED is not None else Path(tempfile.mkdtemp(prefix="certify-once-"))
        digest = hashlib.sha256(key.encode()).hexdigest()[:32]
        stored = folder / f"{digest}.pickle"
        with open(folder / f"{digest}.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            try:
                if stored.exists():
                    _ONCE[key] = pickle.loads(stored.read_bytes())
                else:
                    _COMPUTING.append(key)
                    try:
                        value = compute()
                    finally:
                        _COMPUTING.pop()
                    partial = stored.with_suffix(".partial")
                    partial.write_bytes(pickle.dumps(value))
                    partial.replace(stored)
                    _ONCE[key] = value
            finally:
                fcntl.flock(lock, fcntl.LOCK_UN)
    return copy.deepcopy(_ONCE[key])


def _problem_key(problem: Problem) -> str:
    """What a Problem is built from (its data and parameter overrides) and what its certificate's meta records
    (source, source text). A problem edited after it was built (dataclasses.replace) is refused: its key would
    not say what it is."""
    rebuilt = problem_from_data(copy.deepcopy(dict(problem.data)), source=problem.source,
                                source_text=problem.source_text, overrides=problem.overrides)
    if rebuilt != problem or rebuilt.synthesis != problem.synthesis:
        raise ValueError(f"{problem.source}: not the problem its data build; certify it directly")
    data = json.dumps(problem.data, sort_keys=True, default=repr)
    overrides = json.dumps(dict(problem.overrides), sort_keys=True)
    return f"{problem.source}\n{problem.source_text}\n{data}\n{overrides}"


def shared_certificate(problem: Problem):
    """`certify_problem(problem)` (synthesis and re-verification), computed once per session for this problem."""
    from certify.synthesis.verdict import certify_problem

    return session_once("certify_problem\n" + _problem_key(problem), lambda: certify_problem(problem))


class SharedCertificates(dict):
    """name -> `shared_certificate(load_problem(folder / "<name>.toml"))` as its certificate file's JSON, each
    computed when a test first asks for it (a module fixture of these certifies no file its tests do not use)."""

    def __init__(self, folder: Path) -> None:
        super().__init__()
        self.folder = folder

    def __missing__(self, name: str) -> dict:
        self[name] = json.loads(shared_certificate(load_problem(self.folder / f"{name}.toml")).dumps())
        return self[name]


def bundled_run() -> tuple[Path, tuple[dict, ...], tuple[str, ...]]:
    """`certify run FILE --no-validation --json` for each bundled problem, once per session (`session_once`).

    Returns the output folder, the run objects, and one message per problem whose run failed (so one
    crashing problem does not hide the others).
    """
    return session_once("bundled_run", _bundled_run)


def cli_main(argv: list[str]) -> tuple[int, str, str]:
    """`certify ARGV` through the CLI's main in this process: (exit code, stdout, stderr). An exception escaping
    main (it catches every error itself) is exit code 1 with "certify crashed: ..." on stderr."""
    from certify.cli.main import main

    stdout, stderr = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
            code = main(argv)
    except Exception as error:  # noqa: BLE001 - reported to the caller as a failed run
        return 1, stdout.getvalue(), f"certify crashed: {type(error).__name__}: {error}"
    return code, stdout.getvalue(), stderr.getvalue()


def _bundled_run() -> tuple[Path, tuple[dict, ...], tuple[str, ...]]:
    out = Path(tempfile.mkdtemp(prefix="certify-results-", dir=SHARED if SHARED is not None else SCRATCH))
    records, failures = [], []
    for path in sorted(PROBLEMS.glob("*.toml")):
        code, stdout, stderr = cli_main(["run", str(path), "--out", str(out), "--no-validation", "--json"])
        if code != 0:
            failures.append(f"{path.name}: certify run exited with {code}: {stderr.strip()[-300:]}")
            continue
        records.append(json.loads(stdout))
    return out, tuple(records), tuple(failures)


INTERNAL_STATE_PROBLEM = """
[problem]
name = "{name}"
[system]
states = ["x1", {states}]
inputs = ["u"]
[dynamics]
f = ["0", {f}]
g = [["1"], {g}]
[cbf]
h = "x1"
gamma = [1]
[domain]
bounds = {{ x1 = [0, 2], {bounds} }}
[reference]
u = ["-x1"]
[simulation]
x0 = [0.5, {x0}]
t_final = 5.0
dt = 0.01
"""
"""A relative-degree-1 problem (h = x1, x1' = u) whose internal states, dynamics f, input columns g, bounds and
x0 are filled in by str.format: states, f, g, bounds, x0 (and name). Its zero dynamics are the internal rows at
x1 = 0, with mu entering through g."""


def edited_composite(certificate: dict, where: str) -> dict:
    """A copy of a certificate with one composite number edited: ``where`` = "gram" moves one exact rational of
    piece0's Gram matrix by 1e-12 (symmetrically), "lambda" sets the decay rate to 1 (the composite at
    gamma = 1/8)."""
    bad = copy.deepcopy(certificate)
    composite = bad["gamma"]["composite"]
    if where == "gram":
        gram = next(g for g in composite["sos"]["exact"]["grams"] if g["name"] == "piece0")["gram"]
        gram[0][1] = gram[1][0] = str(Fraction(gram[0][1]) + Fraction(1, 10**12))
    else:
        assert float(composite["gamma"]) == 0.125
        composite["lambda"] = 1.0
    return bad
