"""sympy expressions lowered to casadi graphs by a tree walk (no strings, no eval).

Used wherever an expression the analysis derived must become a fast numeric function: the
compiled closed-loop simulation, ipopt falsification searches, sampled checks.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Callable

import casadi
import sympy

from certify.errors import ProblemError

_UNARY: dict[type, Callable[[Any], Any]] = {
    sympy.sin: casadi.sin, sympy.cos: casadi.cos, sympy.tan: casadi.tan,
    sympy.asin: casadi.asin, sympy.acos: casadi.acos, sympy.atan: casadi.atan,
    sympy.sinh: casadi.sinh, sympy.cosh: casadi.cosh, sympy.tanh: casadi.tanh,
    sympy.exp: casadi.exp, sympy.log: casadi.log, sympy.Abs: casadi.fabs, sympy.sign: casadi.sign,
}


def to_casadi(expr: sympy.Expr, symbols: Mapping[sympy.Symbol, Any]) -> Any:
    """Lower a sympy expression to casadi by walking its tree (no strings, no eval).

    ``symbols`` maps every free symbol to a casadi SX/MX scalar. Supported: numbers, pi, E,
    Add, Mul, Pow, the functions of the problem format, Min/Max (fmin/fmax) and Piecewise
    (if_else). Anything else raises ProblemError naming the node.
    """
    cache: dict[sympy.Basic, Any] = {}

    def walk(node: sympy.Basic) -> Any:
        if node in cache:
            return cache[node]
        value = _lower(node, walk, symbols)
        cache[node] = value
        return value

    if not isinstance(expr, sympy.Basic):  # plain numbers only: strings are never parsed here
        expr = sympy.Float(float(expr))
    return walk(expr)


def _lower(node: sympy.Basic, walk, symbols: Mapping[sympy.Symbol, Any]) -> Any:
    if node.is_Symbol:
        if node not in symbols:
            raise ProblemError(f"cannot compile '{node}': it is not a state, input or internal coordinate")
        return symbols[node]
    if node.is_Number or node in (sympy.pi, sympy.E):
        if node.is_real is False or not node.is_finite:
            raise ProblemError(f"cannot compile the non-finite or complex number {node}")
        return float(node)
    if node.is_NumberSymbol:
        return float(node)
    if isinstance(node, sympy.Add):
        terms = [walk(a) for a in node.args]
        total = terms[0]
        for term in terms[1:]:
            total = total + term
        return total
    if isinstance(node, sympy.Mul):
        factors = [walk(a) for a in node.args]
        product = factors[0]
        for factor in factors[1:]:
            product = product * factor
        return product
    if isinstance(node, sympy.Pow):
        base, exponent = node.args
        if exponent == sympy.Rational(1, 2):
            return casadi.sqrt(walk(base))
        if exponent == -1:
            return 1.0 / walk(base)
        if exponent.is_Integer and exponent > 0:
            return casadi.constpow(walk(base), int(exponent))
        return casadi.power(walk(base), walk(exponent))
    if type(node) in _UNARY:
        return _UNARY[type(node)](walk(node.args[0]))
    if isinstance(node, sympy.atan2):
        return casadi.atan2(walk(node.args[0]), walk(node.args[1]))
    if isinstance(node, (sympy.Min, sympy.Max)):
        combine = casadi.fmin if isinstance(node, sympy.Min) else casadi.fmax
        values = [walk(a) for a in node.args]
        result = values[0]
        for value in values[1:]:
            result = combine(result, value)
        return result
    if isinstance(node, sympy.Piecewise):
        result = None
        for expr, condition in reversed(node.args):
            branch = walk(expr)
            if condition is sympy.true:
                result = branch
            else:
                if result is None:
                    result = float("nan")
                result = casadi.if_else(_condition(condition, walk), branch, result)
        return result
    raise ProblemError(f"cannot compile {type(node).__name__} ('{node}') to casadi: "
                       "supported are + - * / **, sin cos tan asin acos atan atan2 sinh cosh tanh exp log "
                       "sqrt abs sign min max")


def _condition(condition: sympy.Basic, walk) -> Any:
    if isinstance(condition, sympy.And):
        parts = [_condition(c, walk) for c in condition.args]
        result = parts[0]
        for part in parts[1:]:
            result = casadi.logic_and(result, part)
        return result
    if isinstance(condition, sympy.Or):
        parts = [_condition(c, walk) for c in condition.args]
        result = parts[0]
        for part in parts[1:]:
            result = casadi.logic_or(result, part)
        return result
    left, right = walk(condition.args[0]), walk(condition.args[1])
    relations = {sympy.StrictLessThan: lambda a, b: a < b, sympy.LessThan: lambda a, b: a <= b,
                 sympy.StrictGreaterThan: lambda a, b: a > b, sympy.GreaterThan: lambda a, b: a >= b}
    for kind, compare in relations.items():
        if isinstance(condition, kind):
            return compare(left, right)
    raise ProblemError(f"cannot compile the condition '{condition}' to casadi")
