"""Safe expression parser: problem-file strings -> sympy expressions.

Problem files are data. Their strings are parsed with ``ast.parse(mode="eval")`` and the
syntax tree is walked with a whitelist of node types; sympy objects are built directly from
the nodes. Nothing here calls ``eval``, ``exec``, ``sympify`` or ``parse_expr`` on file text
(those run Python code and are not a security boundary).

Limits keep hostile or accidental input cheap: the text length, the nesting depth of the
tree, and the size of powers (``9**9**9`` is refused before anything is computed).
"""

from __future__ import annotations

import ast
import keyword
import math
import re
from collections.abc import Mapping
from typing import Callable

import sympy

from certify.errors import ProblemError

MAX_LENGTH = 10_000
"""Longest expression text accepted, in characters."""

MAX_DEPTH = 100
"""Deepest syntax tree accepted (each operator or call adds one level)."""

MAX_PAREN_DEPTH = 50
"""Deepest nesting of brackets accepted (checked on the text, before Python's parser runs)."""

MAX_EXPONENT = 64
"""Largest literal exponent accepted on a non-constant base (x**64 expands to 65 terms)."""

MAX_CONSTANT_BITS = 4096
"""Largest number, in bits, that a constant power may produce (2**4096 is fine, 9**9**9 not)."""

NAME_PATTERN = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")


def _min(*args: sympy.Expr) -> sympy.Expr:
    return sympy.Min(*args)


def _max(*args: sympy.Expr) -> sympy.Expr:
    return sympy.Max(*args)


FUNCTIONS: dict[str, tuple[Callable[..., sympy.Expr], tuple[int, int | None]]] = {
    # name: (builder, (min arity, max arity or None for unbounded))
    "sin": (sympy.sin, (1, 1)),
    "cos": (sympy.cos, (1, 1)),
    "tan": (sympy.tan, (1, 1)),
    "asin": (sympy.asin, (1, 1)),
    "acos": (sympy.acos, (1, 1)),
    "atan": (sympy.atan, (1, 1)),
    "atan2": (sympy.atan2, (2, 2)),
    "sinh": (sympy.sinh, (1, 1)),
    "cosh": (sympy.cosh, (1, 1)),
    "tanh": (sympy.tanh, (1, 1)),
    "exp": (sympy.exp, (1, 1)),
    "log": (sympy.log, (1, 1)),
    "sqrt": (sympy.sqrt, (1, 1)),
    "abs": (sympy.Abs, (1, 1)),
    "min": (_min, (2, None)),
    "max": (_max, (2, None)),
    "sign": (sympy.sign, (1, 1)),
}
"""The only functions an expression may call."""

CONSTANTS: dict[str, sympy.Expr] = {"pi": sympy.pi, "E": sympy.E}
"""The only constants an expression may name besides the declared names."""

RESERVED_NAMES = frozenset(FUNCTIONS) | frozenset(CONSTANTS)
"""Names that states, inputs and parameters may not take."""

_ALLOWED_FUNCTION_CLASSES = (
    sympy.sin, sympy.cos, sympy.tan, sympy.asin, sympy.acos, sympy.atan, sympy.atan2,
    sympy.sinh, sympy.cosh, sympy.tanh, sympy.exp, sympy.log, sympy.Abs, sympy.Min,
    sympy.Max, sympy.sign,
)


def validate_name(name: object, *, where: str | None, key: str) -> str:
    """Check that a declared name is a plain ASCII identifier that is safe for code generation."""
    if not isinstance(name, str):
        raise ProblemError(f"a name must be a string, got {type(name).__name__} {name!r}", where=where, key=key)
    if not NAME_PATTERN.match(name):
        raise ProblemError(
            f"invalid name {name!r}: use ASCII letters, digits and underscores, starting with a letter",
            where=where, key=key,
        )
    if keyword.iskeyword(name) or name in RESERVED_NAMES:
        raise ProblemError(f"name {name!r} is reserved (a Python keyword, function or constant): rename it",
                           where=where, key=key)
    if len(name) > 64:
        raise ProblemError(f"name {name[:20]!r}... is longer than 64 characters", where=where, key=key)
    return name


def _number(value: object, *, where: str | None, key: str, text: str) -> sympy.Expr:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ProblemError(f"unsupported literal {value!r} in {text!r}: only real numbers are allowed",
                           where=where, key=key)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ProblemError(f"number out of range in {text!r}", where=where, key=key)
        # repr gives the shortest decimal that round-trips: 0.1 becomes exactly 1/10.
        return sympy.Rational(repr(value))
    return sympy.Integer(value)


def number_value(value: object, *, where: str | None, key: str) -> sympy.Expr:
    """A TOML number (int or float) as an exact sympy number."""
    return _number(value, where=where, key=key, text=repr(value))


def _check_power(base: sympy.Expr, exponent: sympy.Expr, *, where: str | None, key: str, text: str) -> None:
    if not exponent.is_number:
        return
    if exponent.is_real is False:
        raise ProblemError(f"complex exponent in {text!r}", where=where, key=key)
    magnitude = abs(float(exponent))
    if base.is_number:
        try:
            base_value = abs(complex(base))
        except (OverflowError, ValueError, TypeError):  # a base beyond float range
            raise ProblemError(f"power too large in {text!r}: the constant would exceed 2**{MAX_CONSTANT_BITS}",
                               where=where, key=key) from None
        if base_value > 1.0 and magnitude * math.log2(base_value) > MAX_CONSTANT_BITS:
            raise ProblemError(f"power too large in {text!r}: the constant would exceed 2**{MAX_CONSTANT_BITS}",
                               where=where, key=key)
        if base_value != 0.0 and base_value < 1.0 and magnitude * -math.log2(base_value) > MAX_CONSTANT_BITS:
            raise ProblemError(f"power too large in {text!r}", where=where, key=key)
    elif magnitude > MAX_EXPONENT:
        raise ProblemError(f"exponent {exponent} in {text!r} exceeds the limit {MAX_EXPONENT}",
                           where=where, key=key)


_GROWING_FUNCTIONS = (sympy.exp, sympy.sinh, sympy.cosh)
"""Functions whose value at a large constant would exceed MAX_CONSTANT_BITS (checked before evaluating)."""

_CONSTANT_LIMIT = sympy.Integer(2) ** MAX_CONSTANT_BITS


def _check_constant(value: sympy.Expr, fail: Callable[[str], ProblemError]) -> None:
    """A constant sub-expression must be a finite real number of at most MAX_CONSTANT_BITS bits.

    Catches what the literal checks cannot see: poles (0**-1, log(0), tan(pi/2) -> zoo),
    undefined values (atan2(0, 0) -> nan) and complex constants (sqrt(-1), log(-1), acos(2),
    (-8)**(1/3)), which would otherwise enter the problem as I, zoo or nan.
    """
    if value.is_Rational:
        if abs(value) > _CONSTANT_LIMIT:
            raise fail(f"constant too large: it would exceed 2**{MAX_CONSTANT_BITS}")
        return
    if value.has(sympy.zoo, sympy.nan, sympy.oo, -sympy.oo) or value.is_finite is False:
        raise fail("the constant is not a finite number (a pole or an undefined value such as 0**-1, "
                   "log(0), atan2(0, 0))")
    if value.is_real is False:
        raise fail(f"the constant {sympy.sstr(value)[:40]} is not a real number")
    try:
        numeric = sympy.N(value, 15)
        real, imaginary = (abs(part) for part in numeric.as_real_imag())
    except (OverflowError, ValueError, TypeError, ZeroDivisionError):
        raise fail("cannot evaluate the constant") from None
    if not (real.is_finite and imaginary.is_finite) or real > _CONSTANT_LIMIT:
        raise fail(f"constant too large: it would exceed 2**{MAX_CONSTANT_BITS}")
    if imaginary > 1e-12 * max(1, real):
        raise fail(f"the constant {sympy.sstr(value)[:40]} is not a real number")


def _check_combined_powers(value: sympy.Expr, fail: Callable[[str], ProblemError]) -> None:
    """sympy merges (x**60)**60 into x**3600 and x**64*x**64 into x**128: check the merged exponent."""
    for factor in value.args if value.is_Mul else (value,):
        if factor.is_Pow and not factor.base.is_number and factor.exp.is_number and factor.exp.is_real:
            if abs(factor.exp) > MAX_EXPONENT:
                raise fail(f"exponent {factor.exp} exceeds the limit {MAX_EXPONENT}")


_SUMS = (ast.Add, ast.Sub)
_PRODUCTS = (ast.Mult, ast.Div)


def _chain_link(parent: ast.AST, child: ast.AST) -> bool:
    """True when ``child`` continues ``parent``'s left-nested chain a + b - c + ... (or a * b / c ...)."""
    if not (isinstance(parent, ast.BinOp) and isinstance(child, ast.BinOp) and child is parent.left):
        return False
    return any(isinstance(parent.op, family) and isinstance(child.op, family) for family in (_SUMS, _PRODUCTS))


def _tree_depth(tree: ast.AST) -> int:
    """Depth of the syntax tree, computed without recursion.

    A flat chain such as x1 + x2 + ... + x200 counts as one level: the builder walks chains
    iteratively, so a long written-out polynomial is not "deep".
    """
    deepest = 0
    stack = [(tree, 1)]
    while stack:
        node, depth = stack.pop()
        deepest = max(deepest, depth)
        stack.extend((child, depth if _chain_link(node, child) else depth + 1)
                     for child in ast.iter_child_nodes(node))
    return deepest


def _paren_depth(text: str) -> int:
    depth = deepest = 0
    for char in text:
        if char in "([{":
            depth += 1
            deepest = max(deepest, depth)
        elif char in ")]}":
            depth -= 1
    return deepest


def parse_expression(
    text: object,
    names: Mapping[str, sympy.Expr],
    *,
    where: str | None = None,
    key: str = "expression",
) -> sympy.Expr:
    """Parse one expression string into a sympy expression over ``names``.

    ``names`` maps each allowed identifier to the sympy object it stands for (a Symbol for a
    state, input or internal coordinate; a number or expression for a parameter). Numbers are
    also accepted as such (TOML ints and floats). Raises ProblemError naming ``where`` and
    ``key`` on anything outside the grammar of problem-format.md.
    """
    if isinstance(text, (int, float)) and not isinstance(text, bool):
        return number_value(text, where=where, key=key)
    if not isinstance(text, str):
        raise ProblemError(f"expected an expression string or a number, got {type(text).__name__}",
                           where=where, key=key)
    shown = text if len(text) <= 60 else text[:57] + "..."
    if len(text) > MAX_LENGTH:
        raise ProblemError(f"expression is {len(text)} characters long; the limit is {MAX_LENGTH}",
                           where=where, key=key)
    if not text.strip():
        raise ProblemError("empty expression", where=where, key=key)
    if not text.isascii():
        raise ProblemError(f"non-ASCII character in {shown!r}: expressions use ASCII only", where=where, key=key)
    if _paren_depth(text) > MAX_PAREN_DEPTH:
        raise ProblemError(f"brackets nested deeper than {MAX_PAREN_DEPTH} in {shown!r}", where=where, key=key)
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as error:
        raise ProblemError(f"syntax error in {shown!r}: {error.msg}", where=where, key=key) from None
    except (ValueError, MemoryError, RecursionError):
        raise ProblemError(f"cannot parse {shown!r}", where=where, key=key) from None
    if _tree_depth(tree) > MAX_DEPTH:
        raise ProblemError(f"expression nested deeper than {MAX_DEPTH} levels: {shown!r}", where=where, key=key)
    return _Builder(names, where, key, shown).build(tree.body)


class _Builder:
    """Turns a whitelisted syntax tree into sympy, node by node."""

    _BINARY = {
        ast.Add: lambda a, b: a + b,
        ast.Sub: lambda a, b: a - b,
        ast.Mult: lambda a, b: a * b,
        ast.Div: lambda a, b: a / b,
    }

    def __init__(self, names: Mapping[str, sympy.Expr], where: str | None, key: str, text: str):
        self.names = names
        self.where = where
        self.key = key
        self.text = text

    def fail(self, message: str) -> ProblemError:
        return ProblemError(f"{message} in {self.text!r}", where=self.where, key=self.key)

    def build(self, node: ast.AST) -> sympy.Expr:
        value = self._build(node)
        if isinstance(node, (ast.BinOp, ast.UnaryOp, ast.Call)):
            if value.is_number:
                _check_constant(value, self.fail)
            elif isinstance(node, ast.BinOp) and isinstance(node.op, (ast.Pow, ast.Mult)):
                _check_combined_powers(value, self.fail)
        return value

    def _build(self, node: ast.AST) -> sympy.Expr:
        if isinstance(node, ast.Constant):
            return _number(node.value, where=self.where, key=self.key, text=self.text)
        if isinstance(node, ast.Name):
            return self.name(node.id)
        if isinstance(node, ast.BinOp) and isinstance(node.op, _SUMS + _PRODUCTS):
            return self._chain(node)
        if isinstance(node, ast.BinOp):
            left, right = self.build(node.left), self.build(node.right)
            if isinstance(node.op, ast.Pow):
                _check_power(left, right, where=self.where, key=self.key, text=self.text)
                return left**right
            operation = self._BINARY.get(type(node.op))
            if operation is None:
                raise self.fail(f"operator {type(node.op).__name__} is not allowed (use + - * / **)")
            if isinstance(node.op, ast.Div) and right == 0:
                raise self.fail("division by zero")
            return operation(left, right)
        if isinstance(node, ast.UnaryOp):
            operand = self.build(node.operand)
            if isinstance(node.op, ast.USub):
                return -operand
            if isinstance(node.op, ast.UAdd):
                return operand
            raise self.fail(f"operator {type(node.op).__name__} is not allowed")
        if isinstance(node, ast.Call):
            return self.call(node)
        raise self.fail(self._describe(node) + " is not allowed")

    def _chain(self, node: ast.BinOp) -> sympy.Expr:
        """a + b - c ... or a * b / c ..., walked iteratively (a long sum is long, not deep)."""
        spine = [node]
        while _chain_link(spine[-1], spine[-1].left):
            spine.append(spine[-1].left)
        first = self.build(spine[-1].left)
        if isinstance(node.op, _SUMS):
            terms = [first]
            for link in reversed(spine):
                term = self.build(link.right)
                terms.append(term if isinstance(link.op, ast.Add) else -term)
            return sympy.Add(*terms)
        value = first
        for link in reversed(spine):
            right = self.build(link.right)
            if isinstance(link.op, ast.Div):
                if right == 0:
                    raise self.fail("division by zero")
                value = value / right
            else:
                value = value * right
            if value.is_number:
                _check_constant(value, self.fail)
            else:
                _check_combined_powers(value, self.fail)
        return value

    def name(self, identifier: str) -> sympy.Expr:
        """A declared state, input or parameter, or a constant; a misspelt name gets a "did you mean"."""
        if identifier in self.names:
            return self.names[identifier]
        if identifier in CONSTANTS:
            return CONSTANTS[identifier]
        if identifier in FUNCTIONS:
            raise self.fail(f"function {identifier!r} used without calling it")
        allowed = ", ".join(sorted(self.names)) or "none"
        guess = did_you_mean(identifier, list(self.names) + list(CONSTANTS) + list(FUNCTIONS))
        raise self.fail(f"unknown name {identifier!r}{guess} (declared names: {allowed})")

    def call(self, node: ast.Call) -> sympy.Expr:
        if not isinstance(node.func, ast.Name):
            raise self.fail(f"calling the result of {self._describe(node.func)} is not allowed "
                            "(only the listed functions may be called)")
        function = node.func.id
        if function not in FUNCTIONS:
            raise self.fail(f"call of {function!r} is not allowed{did_you_mean(function, list(FUNCTIONS))} "
                            f"(allowed: {', '.join(FUNCTIONS)})")
        if node.keywords:
            raise self.fail("keyword arguments are not allowed")
        if any(isinstance(arg, ast.Starred) for arg in node.args):
            raise self.fail("starred arguments are not allowed")
        builder, (least, most) = FUNCTIONS[function]
        count = len(node.args)
        if count < least or (most is not None and count > most):
            wanted = f"{least}" if least == most else f"at least {least}"
            raise self.fail(f"{function}() takes {wanted} argument(s), got {count}")
        args = [self.build(arg) for arg in node.args]
        if builder in _GROWING_FUNCTIONS and args[0].is_number:
            # exp(exp(exp(10))) parses instantly but takes minutes to evaluate: bound the argument first.
            if abs(sympy.N(args[0], 15)) > MAX_CONSTANT_BITS * math.log(2):
                raise self.fail(f"{function}() of a constant this large would exceed 2**{MAX_CONSTANT_BITS}")
        return builder(*args)

    @staticmethod
    def _describe(node: ast.AST) -> str:
        descriptions = {
            ast.Attribute: "attribute access", ast.Subscript: "subscripting", ast.Lambda: "lambda",
            ast.ListComp: "a comprehension", ast.SetComp: "a comprehension", ast.DictComp: "a comprehension",
            ast.GeneratorExp: "a generator", ast.JoinedStr: "an f-string", ast.NamedExpr: "assignment (:=)",
            ast.Compare: "comparison", ast.BoolOp: "boolean operators", ast.IfExp: "a conditional expression",
            ast.Tuple: "a tuple", ast.List: "a list", ast.Dict: "a dict", ast.Set: "a set",
            ast.Await: "await", ast.Yield: "yield", ast.Starred: "starred expressions",
        }
        return descriptions.get(type(node), type(node).__name__)


def check_sympy_expression(expr: object, allowed: set[sympy.Symbol], *, where: str | None, key: str) -> sympy.Expr:
    """Validate a sympy expression given through the Python API: known symbols, listed functions only."""
    if isinstance(expr, (int, float)) and not isinstance(expr, bool):
        return number_value(expr, where=where, key=key)
    if not isinstance(expr, sympy.Basic):
        raise ProblemError(f"expected a string or sympy expression, got {type(expr).__name__}", where=where, key=key)
    unknown = sorted(str(s) for s in expr.free_symbols if s not in allowed)
    if unknown:
        raise ProblemError(f"unknown symbol(s) {', '.join(unknown)}", where=where, key=key)
    for sub in sympy.preorder_traversal(expr):
        if isinstance(sub, sympy.Function) and not isinstance(sub, _ALLOWED_FUNCTION_CLASSES):
            raise ProblemError(f"function {sub.func} is not allowed", where=where, key=key)
        if isinstance(sub, (sympy.Integral, sympy.Derivative, sympy.Piecewise)) or (
            sub.is_number and sub.is_real is False
        ):
            raise ProblemError(f"unsupported construct {sub}", where=where, key=key)
    return expr


def did_you_mean(name: str, known: list[str]) -> str:
    """" (did you mean 'p1'?)" for the declared name closest to ``name`` (case first, then difflib), else ""."""
    import difflib

    same_case = [k for k in known if k.lower() == name.lower()]
    close = same_case or difflib.get_close_matches(name, known, n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""
