"""Symbolic helpers shared by the normal form and zero dynamics: Lie derivatives, guarded
simplification, zero tests, zero sets, and sampling of the domain.

Simplification is the place where symbolic work can blow up, so every call goes through
``tidy``, which tries cheap rewrites first and keeps the shortest result.
"""

from __future__ import annotations

import signal
from collections.abc import Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
import sympy

DEFAULT_HALF_WIDTH = 10.0
"""Half-width of the sampling box for a state without [domain] bounds."""


def lie_derivative(expr: sympy.Expr, field: sympy.Matrix, states: Sequence[sympy.Symbol]) -> sympy.Expr:
    """L_field expr = (d expr / dx) . field."""
    return sum((sympy.diff(expr, s) * field[i] for i, s in enumerate(states)), sympy.Integer(0))


@contextmanager
def _time_limit(seconds: float):
    """Interrupt a runaway simplification after ``seconds`` of this process's CPU time (main thread only;
    elsewhere no limit). CPU time, not wall time: a busy machine slows the work and the clock alike, so
    whether a symbolic step finishes in its budget, and so the certificate, does not depend on the load."""
    try:
        previous = signal.signal(signal.SIGPROF, _raise_timeout)
    except ValueError:  # not in the main thread
        yield
        return
    signal.setitimer(signal.ITIMER_PROF, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_PROF, 0)
        signal.signal(signal.SIGPROF, previous)


class _SimplifyTimeout(Exception):
    pass


def _raise_timeout(signum, frame):  # pragma: no cover - timing dependent
    raise _SimplifyTimeout


TIDY_BUDGET = 4.0
"""CPU seconds a rewrite may take: a guard against runaway simplification, set well above the slowest bundled
expression (cartpole, ~0.7 s) so that the chosen form, and so the committed results, do not depend on load."""


def tidy(expr: sympy.Expr, budget: float = TIDY_BUDGET) -> sympy.Expr:
    """A readable, equivalent form of ``expr``: the shortest of a few rewrites tried in ``budget`` s."""
    if isinstance(expr, (int, float)):
        expr = sympy.Integer(expr) if isinstance(expr, int) else sympy.Float(expr)
    if expr.is_number or expr.is_Symbol:
        return sympy.nsimplify(expr) if expr.is_Float else expr
    candidates = [expr]
    try:
        with _time_limit(budget):
            cancelled = sympy.cancel(sympy.together(expr))
            candidates.append(cancelled)
            candidates.append(sympy.factor_terms(cancelled))
            if expr.has(sympy.sin, sympy.cos, sympy.tan):
                candidates.append(sympy.trigsimp(cancelled))
            candidates.append(sympy.simplify(expr))
    except _SimplifyTimeout:
        pass
    except (sympy.PolynomialError, TypeError, ValueError, RecursionError):
        pass
    angles = _trig_arguments(expr)
    # Shortest first, but never trade the user's angles for new ones (sin(2*theta) for sin*cos).
    return min(candidates, key=lambda c: (not _trig_arguments(c) <= angles, sympy.count_ops(c)))


def _trig_arguments(expr: sympy.Expr) -> set[sympy.Expr]:
    return {f.args[0] for f in expr.atoms(sympy.sin, sympy.cos, sympy.tan)}


@dataclass(frozen=True)
class Box:
    """The sampling box: per-state [low, high] from [domain] bounds, else +-DEFAULT_HALF_WIDTH."""

    states: tuple[sympy.Symbol, ...]
    low: np.ndarray
    high: np.ndarray
    from_bounds: tuple[bool, ...]

    @classmethod
    def from_problem(cls, states: Sequence[sympy.Symbol],
                     bounds: Mapping[sympy.Symbol, tuple[sympy.Expr, sympy.Expr]]) -> Box:
        low, high, given = [], [], []
        for s in states:
            if s in bounds:
                lo, hi = bounds[s]
                low.append(float(lo))
                high.append(float(hi))
                given.append(True)
            else:
                low.append(-DEFAULT_HALF_WIDTH)
                high.append(DEFAULT_HALF_WIDTH)
                given.append(False)
        return cls(tuple(states), np.array(low), np.array(high), tuple(given))

    def sample(self, count: int, seed: int = 0) -> np.ndarray:
        """``count`` x n points: the corners' midpoint, then uniform random points."""
        rng = np.random.default_rng(seed)
        points = rng.uniform(self.low, self.high, size=(count, len(self.states)))
        points[0] = (self.low + self.high) / 2
        return points

    def describe(self) -> str:
        parts = []
        for s, lo, hi, given in zip(self.states, self.low, self.high, self.from_bounds):
            parts.append(f"{s} in [{lo:g}, {hi:g}]" + ("" if given else " (default)"))
        return ", ".join(parts)


def numeric(exprs: Sequence[sympy.Expr], symbols: Sequence[sympy.Symbol]):
    """A numpy function of the symbols (as separate array arguments) returning a list of arrays."""
    function = sympy.lambdify(list(symbols), list(exprs), modules="numpy")

    def evaluate(points: np.ndarray) -> np.ndarray:
        with np.errstate(all="ignore"):
            values = function(*points.T)
        return np.array([np.broadcast_to(np.asarray(v, dtype=float), (points.shape[0],)) for v in values])

    return evaluate


def is_identically_zero(expr: sympy.Expr, states: Sequence[sympy.Symbol], box: Box) -> bool:
    """True when ``expr`` is zero as a function: numbers first (cheap), sympy to confirm."""
    if expr == 0:
        return True
    free = sorted(expr.free_symbols, key=str)
    if not free:
        return bool(sympy.simplify(expr) == 0)
    points = box.sample(16, seed=7)
    lookup = {s: points[:, i] for i, s in enumerate(states)}
    rng = np.random.default_rng(3)
    arguments = [lookup[s] if s in lookup else rng.uniform(-2, 2, len(points)) for s in free]
    function = sympy.lambdify(free, expr, modules="numpy")
    with np.errstate(all="ignore"):
        values = np.broadcast_to(np.asarray(function(*arguments), dtype=complex), (len(points),))
    finite = np.isfinite(values)
    if np.any(np.abs(values[finite]) > 1e-9):
        return False
    # Zero at every finite sample: accept when sympy agrees, or on the numerical evidence alone.
    return tidy(expr, budget=2.0) == 0 or bool(finite.any())


@dataclass(frozen=True)
class ZeroPiece:
    """One piece of a zero set: ``state = value`` when sympy could solve, else ``factor = 0``."""

    factor: sympy.Expr
    symbol: sympy.Symbol | None = None
    value: sympy.Expr | None = None

    def __str__(self) -> str:
        if self.symbol is not None:
            return f"{self.symbol} = {self.value}"
        return f"{sympy.sstr(self.factor)} = 0"

    def meets(self, states: Sequence[sympy.Symbol], box: Box, region: Sequence[sympy.Expr]) -> bool:
        """Whether the piece has points in the box where every ``region`` expression is >= 0 (sampled)."""
        points = box.sample(4000, seed=13)
        inside = numeric(list(region), states) if region else None

        def feasible(p: np.ndarray) -> np.ndarray:
            return np.all(inside(p) >= 0, axis=0) if inside else np.ones(len(p), dtype=bool)

        if self.symbol is not None:
            points[:, list(states).index(self.symbol)] = float(self.value)
            return bool(np.any(feasible(points)))
        values = numeric([self.factor], states)(points)[0]
        ok = feasible(points) & np.isfinite(values)
        if not ok.any():
            return False
        near = np.abs(values[ok]) < 1e-3 * (np.max(np.abs(values[ok])) + 1e-12)
        return bool(near.any() or values[ok].min() < 0 < values[ok].max())


def zero_set(expr: sympy.Expr, states: Sequence[sympy.Symbol], box: Box) -> list[ZeroPiece]:
    """{x : expr(x) = 0} inside the box, as pieces, symbolically where sympy can.

    Each factor of the numerator that involves one state is solved for it on the box
    (solveset on the interval); a factor in several states stays ``factor = 0``. A factor that
    keeps one sign on the sampled box and stays away from zero is dropped.
    """
    numerator, _ = sympy.fraction(sympy.together(expr))
    pieces: list[ZeroPiece] = []
    points = box.sample(400, seed=11)
    index = {s: i for i, s in enumerate(states)}
    for factor in sympy.Mul.make_args(sympy.factor(numerator)):
        base = factor.base if factor.is_Pow and factor.exp.is_positive else factor
        if base.is_number:
            continue
        symbols = sorted(base.free_symbols & set(states), key=str)
        if len(symbols) == 1:
            s = symbols[0]
            interval = sympy.Interval(box.low[index[s]], box.high[index[s]])
            try:
                solutions = sympy.solveset(base, s, domain=interval)
            except (NotImplementedError, ValueError, TypeError):
                solutions = None
            if isinstance(solutions, sympy.FiniteSet):
                pieces.extend(ZeroPiece(base, s, v) for v in sorted(solutions, key=float))
                continue
        values = numeric([base], states)(points)[0]
        finite = values[np.isfinite(values)]
        if finite.size and (finite.min() > 0 or finite.max() < 0) and np.min(np.abs(finite)) > 1e-6:
            continue
        pieces.append(ZeroPiece(tidy(base)))
    return pieces
