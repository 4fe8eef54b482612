"""Monomial bases for Gram matrices: full bases, Newton-polytope and sign-symmetry reduction.

A basis is an int64 array of shape (N, n): row i is the exponent of monomial m_i(x). A
polynomial p = m' Q m needs only monomials alpha with 2*alpha in the Newton polytope of p
(Reznick 1978), and, when p is invariant under sign flips of some variables, the Gram matrix
can be taken block diagonal over the parity classes of the basis (Löfberg 2009, Sec. 3).
"""

from __future__ import annotations

import functools
import itertools

import numpy as np

from certify.errors import CertifyError

from .polynomial import monomial_keys

__all__ = [
    "monomials",
    "newton_basis",
    "sign_symmetry_classes",
    "gram_pairs",
]


def monomials(nvars: int, max_degree: int, min_degree: int = 0) -> np.ndarray:
    """All exponents with min_degree <= |alpha| <= max_degree, shape (N, nvars), graded order.

    A fresh copy of a cached table (bases, Newton candidates and multipliers ask for the same few)."""
    return _monomials(int(nvars), int(max_degree), int(min_degree)).copy()


@functools.lru_cache(maxsize=256)
def _monomials(nvars: int, max_degree: int, min_degree: int) -> np.ndarray:
    if max_degree < 0 or max_degree < min_degree:
        return np.zeros((0, nvars), dtype=np.int64)
    rows: list[tuple[int, ...]] = []
    for d in range(max(min_degree, 0), max_degree + 1):
        for combo in itertools.combinations_with_replacement(range(nvars), d):
            e = [0] * nvars
            for i in combo:
                e[i] += 1
            rows.append(tuple(e))
    rows.sort(key=lambda e: (sum(e), tuple(-x for x in e)))
    return np.array(rows, dtype=np.int64).reshape(-1, nvars)


def _in_hull(points: np.ndarray, candidates: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Boolean mask (shape (C,)) of candidates (C, n) inside conv(points (M, n))."""
    pts = points.astype(float)
    cand = candidates.astype(float)
    if pts.shape[0] == 0:
        return np.zeros(cand.shape[0], dtype=bool)
    origin = pts[0]
    d = pts - origin
    _, s, vt = np.linalg.svd(d, full_matrices=False)
    rank = int(np.sum(s > 1e-9 * max(1.0, s.max(initial=0.0))))
    c = cand - origin
    if rank == 0:
        return np.all(np.abs(c) < tol, axis=1)
    basis = vt[:rank]
    coords_c = c @ basis.T
    on_span = np.linalg.norm(c - coords_c @ basis, axis=1) <= 1e-7
    coords_p = d @ basis.T
    if rank == 1:
        lo, hi = coords_p.min(), coords_p.max()
        return on_span & (coords_c[:, 0] >= lo - 1e-7) & (coords_c[:, 0] <= hi + 1e-7)
    if rank <= 8 and coords_p.shape[0] <= 20000:
        from scipy.spatial import ConvexHull, QhullError

        try:
            hull = ConvexHull(coords_p)
            eq = hull.equations  # (F, rank+1): normal . x + offset <= 0 inside
            inside = np.all(coords_c @ eq[:, :-1].T + eq[:, -1] <= 1e-7, axis=1)
            return on_span & inside
        except QhullError:
            pass
    return on_span & _in_hull_lp(coords_p, coords_c)


def _in_hull_lp(points: np.ndarray, candidates: np.ndarray) -> np.ndarray:
    """Hull membership by one small LP per candidate (fallback for high dimension)."""
    from scipy.optimize import linprog

    m = points.shape[0]
    a_eq = np.vstack([points.T, np.ones((1, m))])
    out = np.zeros(candidates.shape[0], dtype=bool)
    for k, c in enumerate(candidates):
        res = linprog(np.zeros(m), A_eq=a_eq, b_eq=np.concatenate([c, [1.0]]), bounds=(0, None), method="highs")
        out[k] = res.status == 0
    return out


def newton_basis(support: np.ndarray, *, diagonal_pruning: bool = True) -> np.ndarray:
    """Monomials alpha with 2*alpha in the Newton polytope of ``support`` (shape (M, n)).

    ``support`` are the exponents of the (structurally) nonzero coefficients of p; a superset of
    the true support gives a valid (larger) basis. With ``diagonal_pruning`` the basis is further
    reduced by removing alpha whose square 2*alpha is not in the support and is not a cross
    product m_i + m_j (i != j) of other basis elements: such a Gram diagonal entry must be 0, so
    its row and column vanish (Löfberg 2009, "diagonal inconsistency").
    """
    support = np.asarray(support, dtype=np.int64)
    if support.ndim != 2:
        raise CertifyError("support must have shape (M, n)")
    n = support.shape[1]
    if support.shape[0] == 0:
        return np.zeros((0, n), dtype=np.int64)
    deg = support.sum(axis=1)
    lo_deg, hi_deg = int(np.ceil(deg.min() / 2)), int(deg.max() // 2)
    lo_var = np.ceil(support.min(axis=0) / 2).astype(np.int64)
    hi_var = (support.max(axis=0) // 2).astype(np.int64)
    cand = monomials(n, hi_deg, lo_deg)
    if cand.shape[0] == 0:
        return cand
    box = np.all((cand >= lo_var) & (cand <= hi_var), axis=1)
    cand = cand[box]
    if cand.shape[0] == 0:
        return cand
    # 2*alpha equal to a support point is trivially in the hull: only the rest needs the hull test
    # (one LP each in high dimension: 219 LPs, 6 s, for a 9-variable Lyapunov condition)
    inside = _rows_in(2 * cand, support)
    if not np.all(inside):
        rest = np.flatnonzero(~inside)
        inside[rest] = _in_hull(support, 2 * cand[rest])
    cand = cand[inside]
    if diagonal_pruning and cand.shape[0]:
        cand = _prune_diagonal(cand, support)
    return cand


def _rows_in(rows: np.ndarray, table: np.ndarray) -> np.ndarray:
    """Boolean mask (shape (R,)): which exponent rows (R, n) are rows of ``table`` (M, n)."""
    base = int(max(rows.max(initial=0), table.max(initial=0))) + 1
    keys, table_keys = monomial_keys(rows, base), monomial_keys(table, base)
    if keys is None or table_keys is None:  # keys would overflow: compare rows as tuples
        known = {tuple(r) for r in table.tolist()}
        return np.fromiter((tuple(r) in known for r in rows.tolist()), dtype=bool, count=rows.shape[0])
    return _isin(keys, table_keys)


SET_LOOKUP = 2000
"""Below this many keys in all, membership is tested with a Python set (np.isin costs ~10 us a call)."""


def _isin(keys: np.ndarray, table: np.ndarray) -> np.ndarray:
    """np.isin(keys, table) for int64 key arrays."""
    if keys.size + table.size > SET_LOOKUP:
        return np.isin(keys, table)
    known = set(table.tolist())
    return np.fromiter((k in known for k in keys.tolist()), dtype=bool, count=keys.size)


def _prune_diagonal(basis: np.ndarray, support: np.ndarray) -> np.ndarray:
    """Drop basis rows whose square is neither in the support nor a cross product (to a fixed point).

    Vectorised over monomial keys (one int64 per exponent row): the cross products of an N-row
    basis are N(N-1)/2 keys, tested against the squares with one ``np.isin``.
    """
    base = int(max(support.max(initial=0), 2 * basis.max(initial=0))) + 1
    sup_keys = monomial_keys(support, base)
    if sup_keys is None:
        return basis
    while True:
        keys = monomial_keys(basis, base)
        sq = 2 * keys
        i, j = triu(basis.shape[0], 1)
        drop = ~_isin(sq, sup_keys) & ~_isin(sq, keys[i] + keys[j])
        if not np.any(drop):
            return basis
        basis = basis[~drop]


def sign_symmetry_classes(support: np.ndarray, basis: np.ndarray) -> list[np.ndarray]:
    """Partition basis rows into parity classes of the sign symmetries of ``support``.

    A sign symmetry is a 0/1 vector s with s . alpha even for every alpha in the support
    (p(x) unchanged when the variables with s_i = 1 flip sign). The symmetries form the GF(2)
    null space of the support matrix; basis monomials with different parities s . m_i (mod 2)
    never combine into a support monomial, and averaging a Gram matrix over the group shows a
    block-diagonal Gram exists whenever any does. Returns index arrays, one per class.
    """
    support = np.asarray(support, dtype=np.int64) % 2
    n = basis.shape[1]
    sym = _gf2_nullspace(support, n)
    if sym.shape[0] == 0 or basis.shape[0] == 0:
        return [np.arange(basis.shape[0])]
    parity = (basis % 2) @ sym.T % 2  # (N, k)
    keys = parity @ (1 << np.arange(parity.shape[1], dtype=np.int64))
    return [np.flatnonzero(keys == k) for k in np.unique(keys)]


def _gf2_nullspace(a: np.ndarray, n: int) -> np.ndarray:
    """Basis (shape (k, n)) of {s in GF(2)^n : a s = 0}, a of shape (M, n) with 0/1 entries.

    Gauss-Jordan elimination on the rows as Python int bit masks (bit c: column c): the reduced row
    echelon form is unique, so the basis (one vector per free column f: e_f plus the pivot columns
    whose reduced rows hold f) does not depend on the rows' order. Why ints: the elimination of
    numpy rows element by element cost 40-90 us on a two-variable program.
    """
    bits = [1 << c for c in range(n)]
    if n <= 62 and a.size:  # bit masks as one int64 product, else row by row
        rows = set(((a % 2) @ (np.int64(1) << np.arange(n, dtype=np.int64))).tolist()) - {0}
    else:
        rows = {sum(b for b, x in zip(bits, row) if x % 2) for row in a.tolist()} - {0}
    pending, reduced, pivots = list(rows), [], []
    for c, bit in enumerate(bits):
        piv = next((r for r in pending if r & bit), None)
        if piv is None:
            continue
        pending.remove(piv)
        pending = [r ^ piv if r & bit else r for r in pending]
        reduced = [r ^ piv if r & bit else r for r in reduced]
        reduced.append(piv)
        pivots.append(c)
        if not pending:
            break
    out = np.zeros((n - len(pivots), n), dtype=np.int64)
    for k, f in enumerate(c for c in range(n) if c not in pivots):
        out[k, f] = 1
        for row, pc in zip(reduced, pivots):
            if row & bits[f]:
                out[k, pc] = 1
    return out


@functools.lru_cache(maxsize=512)
def triu(n: int, k: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``np.triu_indices(n, k)``, cached and read-only (Gram code asks for the same few sizes)."""
    i, j = np.triu_indices(n, k)
    i.setflags(write=False)
    j.setflags(write=False)
    return i, j


_PAIRS: dict[tuple, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}


def gram_pairs(basis: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Upper-triangle pairs (i, j), i <= j, of an (N, n) basis and their product exponents.

    Returns (i, j, exps) with shapes (N(N+1)/2,), (N(N+1)/2,), (N(N+1)/2, n), in the row-major
    upper-triangle order used for Gram decision variables. Results are cached by the basis's
    bytes (read-only arrays), since post-processing and verification ask for the same bases at
    every re-solve.
    """
    basis = np.ascontiguousarray(basis, dtype=np.int64)
    key = (basis.shape, basis.tobytes())
    hit = _PAIRS.get(key)
    if hit is not None:
        return hit
    i, j = triu(basis.shape[0])
    exps = basis[i] + basis[j]
    exps.setflags(write=False)
    if len(_PAIRS) >= 1024:
        _PAIRS.clear()
    _PAIRS[key] = (i, j, exps)
    return i, j, exps
