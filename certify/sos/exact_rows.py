"""The exact linear algebra the rounding of an SOS program shares (certify.sos.exact, certify.sos.kernel_facial).

A program's identities are decision polynomials, affine in the decision values z with data affine in the
parameters theta; here they are read row by row (one row per monomial) in ``Fraction`` arithmetic, corrected
by an exact least-norm solve, and written out as the ``"exact"`` section of a certificate (rationals as
strings "p/q"). No solver and no meaning of the polynomials is known here.
"""

from __future__ import annotations

from fractions import Fraction
from typing import Any

import numpy as np

from .handles import KIND_NONNEG
from .rational import RationalPolynomial, fraction_text

EXACT_FORMAT = "certify.sos.exact/1"


def _rows_of(poly, z: list[Fraction], theta: list[Fraction]):
    """Per monomial row of a decision polynomial: (constant part, {var index: coefficient}) exactly."""
    constant = [Fraction(0)] * poly.exponents.shape[0]
    linear: list[dict[int, Fraction]] = [dict() for _ in range(poly.exponents.shape[0])]
    for r, p, v, c in zip(poly._r.tolist(), poly._p.tolist(), poly._v.tolist(), poly._c.tolist()):
        value = Fraction(c) * theta[p]
        if v == 0:
            constant[r] += value
        else:
            linear[r][v - 1] = linear[r].get(v - 1, Fraction(0)) + value
    return constant, linear


def _value(poly, z: list[Fraction], theta: list[Fraction]) -> RationalPolynomial:
    """The exact numeric polynomial of a decision polynomial at rational z and theta."""
    constant, linear = _rows_of(poly, z, theta)
    terms = {}
    for row, (c, lin) in enumerate(zip(constant, linear)):
        total = c + sum((a * z[k] for k, a in lin.items()), Fraction(0))
        if total:
            terms[tuple(int(e) for e in poly.exponents[row])] = total
    return RationalPolynomial(poly.exponents.shape[1], terms)


def _solve_least_norm(rows: list[dict[int, Fraction]], rhs: list[Fraction]) -> dict[int, Fraction] | None:
    """The least-norm dz with rows . dz = rhs, exactly (normal equations, elimination); None if inconsistent."""
    m = len(rows)
    gram = [[sum((a * rows[j].get(k, 0) for k, a in rows[i].items()), Fraction(0)) for j in range(m)] for i in range(m)]
    augmented = [gram[i] + [rhs[i]] for i in range(m)]
    pivots, r = [], 0
    for col in range(m):
        pivot = next((i for i in range(r, m) if augmented[i][col] != 0), None)
        if pivot is None:
            continue
        augmented[r], augmented[pivot] = augmented[pivot], augmented[r]
        lead = augmented[r][col]
        augmented[r] = [x / lead for x in augmented[r]]
        for i in range(m):
            if i != r and augmented[i][col] != 0:
                f = augmented[i][col]
                augmented[i] = [x - f * y for x, y in zip(augmented[i], augmented[r])]
        pivots.append(col)
        r += 1
    if any(augmented[i][m] != 0 for i in range(r, m)):
        return None
    y = [Fraction(0)] * m
    for i, col in enumerate(pivots):
        y[col] = augmented[i][m]
    dz: dict[int, Fraction] = {}
    for i, row in enumerate(rows):
        if y[i]:
            for k, a in row.items():
                dz[k] = dz.get(k, Fraction(0)) + a * y[i]
    return dz


def _zero_rows(prog, z_float: np.ndarray, tolerance: float | None) -> tuple[set[int], list[str]]:
    """Decision indices fixed to 0 by facial reduction (rows of numerically-zero Gram diagonals)."""
    fixed: set[int] = set()
    notes = []
    if tolerance is None:
        return fixed, notes
    for block in prog._blocks:
        q = block.matrix(z_float)
        diag = np.diag(q)
        if not diag.size:
            continue
        scale = max(1.0, float(np.abs(diag).max()))
        dropped = np.flatnonzero(diag <= tolerance * scale)
        if not dropped.size:
            continue
        n = block.size
        index = {}
        k = block.offset
        for i in range(n):
            for j in range(i, n):
                index[(i, j)] = k
                k += 1
        for i in dropped.tolist():
            for j in range(n):
                fixed.add(index[(min(i, j), max(i, j))])
        notes.append(f"{block.name}: {dropped.size} basis monomial(s) with zero diagonal removed")
    return fixed, notes


def _block_matrix(block, z: list[Fraction]) -> list[list[Fraction]]:
    n = block.size
    q = [[Fraction(0)] * n for _ in range(n)]
    k = block.offset
    for i in range(n):
        for j in range(i, n):
            q[i][j] = q[j][i] = z[k]
            k += 1
    return q


def _section(prog, z, th, grams, notes, bits) -> dict[str, Any]:
    identities = []
    for ident in prog._identities:
        if ident.kind == "equal":
            identities.append({"name": ident.name, "kind": "equal", "lhs": _value(ident.lhs, z, th).to_dict(),
                               "rhs": _value(ident.rhs, z, th).to_dict()})
        else:
            identities.append({"name": ident.name, "kind": "sos", "p": _value(ident.p, z, th).to_dict(),
                               "l": [_value(lj, z, th).to_dict() for _, lj in ident.eq_terms]})
    inequalities = [{"name": prog._scalar_names.get(int(i), f"z{i}"), "value": fraction_text(z[i])}
                    for i in np.flatnonzero(prog.kinds == KIND_NONNEG)]
    for name, expr in prog._ineqs:
        value = _value(expr, z, th)
        inequalities.append({"name": name, "value": fraction_text(value.terms.get((0,) * value.nvars, Fraction(0)))})
    return {"format": EXACT_FORMAT, "grams": grams, "identities": identities, "inequalities": inequalities,
            "scalars": {name: fraction_text(z[i]) for i, name in prog._scalar_names.items()},
            "parameters": {n: fraction_text(t) for n, t in zip(prog._param_names, th[1:])},
            "facial_reduction": notes, "grid_bits": bits}
