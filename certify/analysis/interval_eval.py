"""Rigorous interval enclosures of sympy expressions over boxes (outward-rounded mpmath.iv).

``enclosure(expr, variables)`` compiles an expression tree once into nested closures; calling the
result with one interval per variable returns an interval that contains the expression's value at
every point of the box. Numbers are enclosed from their exact sympy form (rationals, pi, sqrt(3)...),
never through a float, so the enclosure is a proof: a lower end >= 0 proves the expression >= 0 on
the whole box. Supported: + * integer powers (a negative power needs an interval without 0),
sin, cos, sqrt, Abs, Max, Min. Anything else raises ValueError (the caller then claims nothing).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import sympy
from mpmath import iv

Interval = "iv.mpf"
Enclosure = Callable[..., "iv.mpf"]


def number(value: sympy.Expr) -> "iv.mpf":
    """An outward-rounded interval containing an exact sympy number."""
    value = sympy.sympify(value)
    if value.is_Rational:
        return iv.mpf(int(value.p)) / iv.mpf(int(value.q))
    if value is sympy.pi:
        return iv.pi
    if value.is_Number:  # a Float is the exact binary number it stores
        return iv.mpf(sympy.Rational(value).p) / iv.mpf(sympy.Rational(value).q)
    compiled = _compile(value, {})
    return compiled(())


def _max(a, b):
    return iv.mpf([max(a.a, b.a), max(a.b, b.b)])


def _min(a, b):
    return iv.mpf([min(a.a, b.a), min(a.b, b.b)])


def _abs(a):
    if a.a >= 0:
        return a
    if a.b <= 0:
        return -a
    return iv.mpf([0, max(-a.a, a.b)])


def _power(base, exponent: int):
    if exponent >= 0:
        if exponent % 2 == 0:  # an even power of an interval around 0 starts at 0
            m = _abs(base)
            return iv.mpf([m.a ** exponent, m.b ** exponent])
        return base ** exponent
    if base.a <= 0 <= base.b:
        raise ZeroDivisionError("a negative power of an interval that contains 0")
    return 1 / _power(base, -exponent)


_FUNCTIONS = {sympy.sin: iv.sin, sympy.cos: iv.cos, sympy.sqrt: iv.sqrt, sympy.Abs: _abs}


def _compile(expr: sympy.Expr, index: dict) -> Callable:
    """The closure tree of one expression; ``index`` maps each variable to its argument position."""
    if expr in index:
        i = index[expr]
        return lambda box: box[i]
    if expr.is_Number or expr is sympy.pi or (expr.is_number and not expr.free_symbols and expr.is_Atom):
        if expr is sympy.pi:
            return lambda box: iv.pi
        value = number(expr)
        return lambda box: value
    if expr.is_Add or expr.is_Mul:
        parts = [_compile(a, index) for a in expr.args]
        if expr.is_Add:
            def add(box):
                total = parts[0](box)
                for p in parts[1:]:
                    total = total + p(box)
                return total
            return add

        def mul(box):
            total = parts[0](box)
            for p in parts[1:]:
                total = total * p(box)
            return total
        return mul
    if expr.is_Pow:
        base = _compile(expr.base, index)
        if expr.exp.is_Integer:
            k = int(expr.exp)
            return lambda box: _power(base(box), k)
        if expr.exp == sympy.Rational(1, 2):
            return lambda box: iv.sqrt(base(box))
        if expr.exp == -sympy.Rational(1, 2):
            return lambda box: 1 / iv.sqrt(base(box))
        raise ValueError(f"no interval enclosure for the power {expr}")
    if isinstance(expr, (sympy.Max, sympy.Min)):
        parts = [_compile(a, index) for a in expr.args]
        join = _max if isinstance(expr, sympy.Max) else _min

        def extremum(box):
            total = parts[0](box)
            for p in parts[1:]:
                total = join(total, p(box))
            return total
        return extremum
    for function, enclose in _FUNCTIONS.items():
        if isinstance(expr, function):
            inner = _compile(expr.args[0], index)
            return lambda box: enclose(inner(box))
    raise ValueError(f"no interval enclosure for {type(expr).__name__} ({expr})")


def enclosure(expr: sympy.Expr, variables: Sequence[sympy.Symbol]) -> Enclosure:
    """A function box -> interval enclosing ``expr`` over the box (one iv.mpf per variable, in order)."""
    compiled = _compile(sympy.sympify(expr), {v: i for i, v in enumerate(variables)})
    return lambda *box: compiled(box)
