"""Canonical form of a polynomial's few coefficient entries, in plain Python.

:func:`certify.sos.canonical.canonicalize` sorts and merges entries with numpy; each of its
dozen array operations costs a microsecond or two of call overhead whatever the size, which is
most of a small program's model build (a Van der Pol region-of-attraction program canonicalises
a few dozen polynomials, most with fewer than ten entries). Below :data:`SMALL_ENTRIES` entries a
dict and one sort are faster (measured: 8 us against 22 us at 5 entries, equal near 20).
"""

from __future__ import annotations

import numpy as np

SMALL_ENTRIES = 16
"""Largest entry count canonicalised here (measured crossover with the numpy path: ~20)."""


def canonicalize_small(entry_exps: np.ndarray, params: np.ndarray, dvars: np.ndarray, values: np.ndarray):
    """Same result as the numpy path: (exponents, rows, params, dvars, values), canonical.

    Monomials in increasing mixed-radix key order (lexicographic on the reversed exponent row, as
    :func:`certify.sos.canonical.monomial_keys` orders them), entries sorted by (row, param, var),
    duplicates summed in their input order, zero sums dropped. Inputs: int64 (E, n), (E,), (E,) and
    float (E,) arrays; zero values are dropped first.
    """
    n = entry_exps.shape[1]
    groups: dict = {}
    # keys: (reversed exponent row, param, var), so that sorting them sorts monomials by key, then entries
    for key, c in zip(zip(map(tuple, entry_exps[:, ::-1].tolist()), params.tolist(), dvars.tolist()), values.tolist()):
        if c == 0.0:  # dropped before summing, as the numpy path does (a zero would shift numpy's pairwise sum)
            continue
        cs = groups.get(key)
        if cs is None:
            groups[key] = [c]
        else:
            cs.append(c)
    items = sorted((key, cs[0] if len(cs) == 1 else cs[0] + _numpy_sum(cs[1:])) for key, cs in groups.items())
    monos: list = []
    rows, ps, vs, cs = [], [], [], []
    last = None
    for (mono, p, v), c in items:
        if c == 0.0:
            continue
        if mono != last:
            monos.append(mono)
            last = mono
        rows.append(len(monos) - 1)
        ps.append(p)
        vs.append(v)
        cs.append(c)
    exps = np.array(monos, dtype=np.int64).reshape(-1, n)[:, ::-1].copy()  # back to the exponents' own order
    return (exps, np.array(rows, dtype=np.int64), np.array(ps, dtype=np.int64), np.array(vs, dtype=np.int64),
            np.array(cs, dtype=float))


def _numpy_sum(xs: list[float]) -> float:
    """The sum numpy's ``add.reduceat`` forms of ``xs`` (at most 128 terms), to the last bit.

    numpy adds a segment's tail with its pairwise kernel: sequentially from 0.0 below 8 terms, else
    in 8 interleaved partial sums combined as a tree, then the remainder. Matching it keeps every
    coefficient, and so every solver input and result, bit-identical to the numpy path's.
    """
    n = len(xs)
    if n < 8:
        res = 0.0
        for x in xs:
            res += x
        return res
    r = xs[:8]
    full = n - n % 8
    for i in range(8, full, 8):
        for j in range(8):
            r[j] += xs[i + j]
    res = (r[0] + r[1]) + (r[2] + r[3]) + ((r[4] + r[5]) + (r[6] + r[7]))
    for x in xs[full:]:
        res += x
    return res
