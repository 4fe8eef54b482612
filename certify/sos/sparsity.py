"""Term sparsity: split one Gram block into the maximal cliques of a chordal extension (TSSOS, first step).

For p = m' Q m over a basis m_1..m_N, the term sparsity graph has an edge i - j when the monomial
m_i m_j can occur in p: it is in p's (structural) support, or it is a square m_k^2 (Wang, Magron,
Lasserre 2021, "TSSOS", Sec. 3). A chordal extension of that graph has maximal cliques C_1..C_r,
and p = sum_k m_{C_k}' Q_k m_{C_k} with every Q_k PSD is a restriction of the dense program: any
solution is an SOS certificate (verified like any other: the cliques are ordinary Gram blocks), but
a program feasible dense may become infeasible sparse. Opt-in (``add_sos(..., sparsity="term")``);
the default stays dense.

Correlative sparsity (``sparsity="correlative"``; Waki, Kim, Kojima, Muramatsu 2006): the
variables graph joins x_i and x_j when some monomial of p's support contains both; a chordal
extension has maximal cliques I_1..I_r of variables, and the basis monomials supported in I_k form
block k (a monomial in several cliques, e.g. 1, belongs to each). A basis monomial m no clique
holds (its variables never occur together in the support; the Newton basis has such m, e.g. x_1 x_5
for a chain) is dropped: m^2 is then outside p's support and no clique block's product can make it,
so coefficient matching forces Q_mm = 0 and a PSD Gram has a zero row there (with a Gram margin
> 0 a block of its own would make the program infeasible). Also a restriction of the dense
program. It helps when p couples few variables at a time (a chain, a banded system); a p with a
monomial in every pair of variables (e.g. a Lyapunov derivative through |x|^2) has one clique.

The extension is greedy minimum-degree elimination (exact for chordal graphs, a heuristic
otherwise); cliques are returned as index arrays into the basis.
"""

from __future__ import annotations

import numpy as np

from .polynomial import monomial_keys

__all__ = ["term_sparsity_cliques", "correlative_sparsity_cliques", "variable_cliques", "chordal_cliques"]


def term_sparsity_cliques(support: np.ndarray, basis: np.ndarray) -> list[np.ndarray]:
    """Maximal cliques (index arrays into ``basis``) of the chordal extension of the term sparsity graph."""
    n = basis.shape[0]
    if n <= 2:
        return [np.arange(n)]
    support = np.asarray(support, dtype=np.int64).reshape(-1, basis.shape[1])
    i, j = np.triu_indices(n, 1)
    prod = basis[i] + basis[j]
    base = int(max(prod.max(initial=0), support.max(initial=0), 2 * basis.max(initial=0))) + 1
    keys = [monomial_keys(a, base) for a in (support, 2 * basis, prod)]
    if any(k is None for k in keys):  # keys would overflow: compare rows as tuples
        keys = [[tuple(r) for r in a.tolist()] for a in (support, 2 * basis, prod)]
    else:
        keys = [k.tolist() for k in keys]
    allowed = set(keys[0]) | set(keys[1])
    hit = np.fromiter((k in allowed for k in keys[2]), dtype=bool, count=prod.shape[0])
    return chordal_cliques(n, i[hit], j[hit])


def variable_cliques(support: np.ndarray) -> list[np.ndarray]:
    """Maximal cliques (variable indices) of the chordal extension of the variables graph of ``support``."""
    support = np.asarray(support, dtype=np.int64)
    nvars = support.shape[1]
    rows, cols = [], []
    for present in {tuple(np.flatnonzero(e).tolist()) for e in support}:
        for a in range(len(present)):
            for b in range(a + 1, len(present)):
                rows.append(present[a])
                cols.append(present[b])
    return chordal_cliques(nvars, np.array(rows, dtype=np.int64), np.array(cols, dtype=np.int64))


def correlative_sparsity_cliques(support: np.ndarray, basis: np.ndarray) -> list[np.ndarray]:
    """Per variable clique, the basis monomials supported in it (index arrays into ``basis``; empty
    ones dropped). A monomial no clique holds (its variables never occur together in the support)
    is in no piece: its Gram row is forced to zero (module docstring)."""
    if basis.shape[0] <= 2:
        return [np.arange(basis.shape[0])]
    pieces = []
    for clique in variable_cliques(support):
        outside = np.setdiff1d(np.arange(basis.shape[1]), clique)
        inside = np.flatnonzero(~np.any(basis[:, outside] != 0, axis=1))
        if inside.size:
            pieces.append(inside)
    return pieces


def chordal_cliques(n: int, rows: np.ndarray, cols: np.ndarray) -> list[np.ndarray]:
    """Maximal cliques of a chordal extension (minimum-degree elimination) of the graph on 0..n-1."""
    adj = [set() for _ in range(n)]
    for a, b in zip(rows.tolist(), cols.tolist()):
        if a != b:
            adj[a].add(b)
            adj[b].add(a)
    alive = set(range(n))
    cliques: list[frozenset] = []
    while alive:
        v = min(alive, key=lambda u: (len(adj[u]), u))
        nbrs = adj[v]
        cliques.append(frozenset(nbrs | {v}))
        for a in nbrs:  # fill-in: the neighbours become a clique
            adj[a] |= nbrs - {a}
            adj[a].discard(v)
        alive.discard(v)
        adj[v] = set()
    # elimination cliques; keep the maximal ones
    cliques.sort(key=len, reverse=True)
    maximal: list[frozenset] = []
    for c in cliques:
        if not any(c <= m for m in maximal):
            maximal.append(c)
    return [np.array(sorted(c), dtype=np.int64) for c in maximal]
