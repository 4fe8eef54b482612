"""Canonical form of a polynomial's coefficient entries, with numpy: monomial keys, sorting, merging.

A :class:`~certify.sos.polynomial.Polynomial` stores unique monomial rows in increasing mixed-radix
key order (:func:`monomial_keys`) and, per monomial, its (param, var) entries sorted, duplicates
summed and zeros dropped. :func:`canonicalize` brings any list of entries to that form: entry
lists of at most :data:`~certify.sos.small_canon.SMALL_ENTRIES` in plain Python
(:mod:`certify.sos.small_canon`, where numpy's per-call overhead dominates), larger ones with one
int64 key per entry and one sort, or ``np.unique`` on the rows when the keys would overflow.
"""

from __future__ import annotations

import functools

import numpy as np

from .small_canon import SMALL_ENTRIES, canonicalize_small

__all__ = ["canonicalize", "monomial_keys", "unique_rows"]


def monomial_keys(exps: np.ndarray, base: int | None = None) -> np.ndarray | None:
    """Integer keys (shape (M,)) encoding exponent rows (shape (M, n)) in mixed radix ``base``.

    Returns ``None`` when the keys would overflow int64 (callers fall back to ``np.unique``).
    """
    exps = np.asarray(exps, dtype=np.int64)
    m, n = exps.shape
    if n == 0:
        return np.zeros(m, dtype=np.int64)
    if base is None:
        base = int(exps.max()) + 1 if m else 1
    if max(base, 2) ** n >= 2**62:  # exact (Python ints)
        return None
    return exps @ _radix_weights(base, n)


@functools.lru_cache(maxsize=1024)
def _radix_weights(base: int, n: int) -> np.ndarray:
    """(base^0, ..., base^(n-1)) as int64, cached read-only (every polynomial operation asks for a few)."""
    weights = base ** np.arange(n, dtype=np.int64)
    weights.setflags(write=False)
    return weights


def unique_rows(exps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unique rows of ``exps`` (shape (E, n)) and the inverse map (shape (E,))."""
    exps = np.asarray(exps, dtype=np.int64)
    if exps.shape[0] == 0:
        return exps.reshape(0, exps.shape[1]), np.zeros(0, dtype=np.int64)
    keys = monomial_keys(exps)
    if keys is None:
        uniq, inv = np.unique(exps, axis=0, return_inverse=True)
        return uniq, inv.reshape(-1)
    _, first, inv = np.unique(keys, return_index=True, return_inverse=True)
    return exps[first], inv.reshape(-1)


def canonicalize(entry_exps, params, dvars, values):
    """Merge duplicate (monomial, param, var) entries, drop zeros, drop empty monomials."""
    entry_exps = np.asarray(entry_exps, dtype=np.int64)
    n = entry_exps.shape[1] if entry_exps.ndim == 2 else 0
    params = np.asarray(params, dtype=np.int64).reshape(-1)
    dvars = np.asarray(dvars, dtype=np.int64).reshape(-1)
    values = np.asarray(values, dtype=float).reshape(-1)
    if 0 < values.size <= SMALL_ENTRIES and n:  # numpy's per-call overhead dominates at this size
        return canonicalize_small(entry_exps, params, dvars, values)  # (it drops zero entries itself)
    keep = values != 0.0
    if not keep.all():
        entry_exps, params, dvars, values = entry_exps[keep], params[keep], dvars[keep], values[keep]
    if values.size == 0:
        z = np.zeros(0, dtype=np.int64)
        return np.zeros((0, n), dtype=np.int64), z, z, z, np.zeros(0)
    fast = _canonicalize_by_key(entry_exps, params, dvars, values)
    if fast is not None:
        return fast
    uniq, rows = unique_rows(entry_exps)
    order = np.lexsort((dvars, params, rows))
    rows, params, dvars, values = rows[order], params[order], dvars[order], values[order]
    new = np.ones(rows.size, dtype=bool)
    new[1:] = (rows[1:] != rows[:-1]) | (params[1:] != params[:-1]) | (dvars[1:] != dvars[:-1])
    starts = np.flatnonzero(new)
    vals = np.add.reduceat(values, starts)
    rows, params, dvars = rows[starts], params[starts], dvars[starts]
    nz = vals != 0.0
    rows, params, dvars, vals = rows[nz], params[nz], dvars[nz], vals[nz]
    used = np.unique(rows)
    if used.size != uniq.shape[0]:
        remap = np.full(uniq.shape[0], -1, dtype=np.int64)
        remap[used] = np.arange(used.size)
        uniq, rows = uniq[used], remap[rows]
    return uniq, rows, params, dvars, vals


def _canonicalize_by_key(entry_exps, params, dvars, values):
    """:func:`_canonicalize` with one int64 key per (monomial, param, var) and one sort (None on overflow).

    Same result as the general path: monomials in increasing key order, entries sorted by
    (row, param, var), duplicates summed, zeros dropped.
    """
    mk = monomial_keys(entry_exps)
    if mk is None:
        return None
    np_, nv = int(params.max()) + 1, int(dvars.max()) + 1
    top = int(mk.max()) + 1
    if top * np_ * nv >= 2**62:  # exact (Python ints)
        return None
    key = mk if np_ == nv == 1 else (mk * np_ + params) * nv + dvars  # numeric polynomials: the monomial key
    order = np.argsort(key, kind="stable")
    key = key[order]
    new = np.empty(key.size, dtype=bool)
    new[0] = True
    np.not_equal(key[1:], key[:-1], out=new[1:])
    starts = np.flatnonzero(new)
    vals = np.add.reduceat(values[order], starts)
    nz = vals != 0.0
    starts, vals = starts[nz], vals[nz]
    if vals.size == 0:
        z = np.zeros(0, dtype=np.int64)
        return np.zeros((0, entry_exps.shape[1]), dtype=np.int64), z, z, z, np.zeros(0)
    src = order[starts]
    ks = key[starts]
    mono = ks // (np_ * nv)
    first = np.empty(mono.size, dtype=bool)
    first[0] = True
    np.not_equal(mono[1:], mono[:-1], out=first[1:])
    rows = np.cumsum(first) - 1
    return entry_exps[src[first]], rows, params[src], dvars[src], vals
