"""Reading a sympy polynomial expression into its monomial -> coefficient map, without sympy's expand.

:meth:`certify.sos.polynomial.Polynomial.from_sympy` tries, in order: :func:`_expanded_terms` (an
already expanded sum, read term by term), :func:`product_terms` (sums, products and nonnegative
integer powers of such pieces, multiplied out here), and only then sympy's ``dict_from_expr``,
which expands first and raises for what is not a polynomial. Why: expanding costs sympy 0.1 ms on
``x + (x**2 - 1)*y`` (a third of a small region-of-attraction program's model build) and 0.2 s on
an expanded 455-term sum. Coefficients stay sympy numbers (exact for Integer and Rational, sympy's
own Float arithmetic otherwise) until the caller converts them.
"""

from __future__ import annotations

__all__ = ["product_terms", "number_to_float"]

MAX_PRODUCT_TERMS = 4096
"""Largest term count :func:`product_terms` multiplies out; above it sympy's expansion takes over."""


def _expanded_terms(expr, syms) -> dict | None:
    """The monomial -> coefficient map of an already expanded sympy polynomial, or None (not expanded).

    A sum of terms ``number * x_i**k * ...`` (numbers and nonnegative integer powers of ``syms`` only)
    is read term by term in one pass; anything else (a product of sums, a power of a sum, another
    symbol, a function) returns None and :func:`sympy.polys.polyutils.dict_from_expr` handles it.
    Why: ``dict_from_expr`` expands its input first, and expanding an already expanded 455-term sum
    costs sympy 0.2 s on first sight (the dense 84x84 benchmark's whole build was that call).
    """
    import sympy

    index = {s: k for k, s in enumerate(syms)}
    number, power_type, integer = sympy.Number, sympy.Pow, sympy.Integer
    out: dict = {}
    for term in sympy.Add.make_args(expr):
        coef, exps = sympy.S.One, [0] * len(syms)
        for factor in (term.args if term.is_Mul else (term,)):
            if isinstance(factor, number):
                coef = factor if coef is sympy.S.One else coef * factor
                continue
            base, power = factor.args if isinstance(factor, power_type) else (factor, None)
            k = index.get(base)
            if k is None:
                return None
            if power is None:
                exps[k] += 1
            elif isinstance(power, integer) and int(power) >= 0:
                exps[k] += int(power)
            else:
                return None
        key = tuple(exps)
        out[key] = out[key] + coef if key in out else coef
    return out


def product_terms(expr, syms) -> dict | None:
    """The monomial -> coefficient map of ``expr`` built from numbers, ``syms``, ``+``, ``*`` and powers with
    nonnegative integer exponents, multiplied out term by term; None for anything else (another symbol, a
    function, a negative or symbolic power) or above :data:`MAX_PRODUCT_TERMS` terms. Terms whose
    coefficients cancel to 0 are kept (the caller's canonicalisation drops them)."""
    import sympy

    index = {s: k for k, s in enumerate(syms)}
    zero = (0,) * len(syms)

    def product(a: dict, b: dict) -> dict | None:
        if len(a) * len(b) > MAX_PRODUCT_TERMS:
            return None
        out: dict = {}
        for ea, ca in a.items():
            for eb, cb in b.items():
                key = tuple(i + j for i, j in zip(ea, eb))
                c = ca * cb
                out[key] = out[key] + c if key in out else c
        return out

    def read(e) -> dict | None:
        if isinstance(e, sympy.Number):
            return {zero: e}
        k = index.get(e)
        if k is not None:
            return {tuple(1 if i == k else 0 for i in range(len(syms))): sympy.S.One}
        if e.is_Add or e.is_Mul:
            parts = [read(arg) for arg in e.args]
            if any(p is None for p in parts):
                return None
            out = parts[0]
            for p in parts[1:]:
                if e.is_Add:
                    out = dict(out)
                    for key, c in p.items():
                        out[key] = out[key] + c if key in out else c
                else:
                    out = product(out, p)
                    if out is None:
                        return None
            return out
        if e.is_Pow and isinstance(e.exp, sympy.Integer) and int(e.exp) >= 0:
            base = read(e.base)
            out: dict | None = {zero: sympy.S.One}
            for _ in range(int(e.exp)):
                out = None if base is None or out is None else product(out, base)
            return out
        return None

    return read(expr)


def number_to_float(c) -> float:
    """float(c) for a sympy number (or anything float() takes). An Integer or Rational p/q as Python's
    int division p / q, which rounds correctly as sympy's conversion does, without its detour through
    mpmath (5 us per coefficient)."""
    if getattr(c, "is_Rational", False):
        try:
            return c.p / c.q
        except OverflowError:
            pass
    return float(c)
