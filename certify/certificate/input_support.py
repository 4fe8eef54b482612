"""The support value sigma_U(c) = max over U of c'u for ``certify check``, with its proof re-checked.

certify/model/polytope.py computes sigma_U by enumeration; a check never trusts that enumeration alone:
a finite value must come with a point u* of U (every row a'u* <= b, exactly) with c'u* = sigma (so sigma is
reached) and multipliers z >= 0 of U's rows with A'z = c and b'z = sigma (c'u = z'A u <= z'b on U, so nothing
does better). sigma = oo is the enumeration's finding that no such z exists (U recedes along c).
"""

from __future__ import annotations

import sympy

from certify.model import polytope as poly


def proved_support(rows: list[poly.Row], c) -> tuple[sympy.Expr, str | None]:
    """(sigma_U(c), None) with its proof re-checked (module docstring), or (value, what failed)."""
    try:
        found = poly.support(rows, c)
    except ValueError as error:
        return sympy.oo, str(error)
    if found.value == sympy.oo:
        return found.value, None
    z, u = found.multipliers, found.point
    residual = [sum((z_k * a[i] for z_k, (a, _) in zip(z, rows)), sympy.Integer(0)) - c_i for i, c_i in enumerate(c)]
    dual = (all(sympy.sympify(z_k).is_nonnegative for z_k in z) and all(sympy.simplify(e) == 0 for e in residual)
            and sympy.simplify(sum((z_k * b for z_k, (_, b) in zip(z, rows)), sympy.Integer(0)) - found.value) == 0)
    primal = poly.contains(rows, u) and sympy.simplify(
        sum((c_i * u_i for c_i, u_i in zip(c, u)), sympy.Integer(0)) - found.value) == 0
    return found.value, None if dual and primal else f"the support value {found.value} of U failed its proof"
