"""The conic standard form of an SOSProgram, assembled once per program structure.

    minimise   q(theta)' x + c(theta)
    subject to A(theta) x + s = b(theta),   s in K = Zero(m0) x Nonneg(m1) x SOC(3)^k x PSD(n_1) x ...

with every parameter-dependent datum affine in theta: A(theta) = A_0 + sum_k theta_k A_k, and so on.
x = (z, DSOS auxiliaries t, SDSOS auxiliaries u), z the program's decision vector. Rows of s, in order:

* zero cone: every coefficient identity (``expr == 0``), then the SDSOS diagonal equations
  ``Q_ii - margin = sum of the 2x2 pair contributions on i``;
* nonnegative cone: nonnegative scalars, ``add_nonneg`` expressions, 1x1 Gram blocks ``Q - margin``,
  DSOS rows ``t_ij -+ Q_ij >= 0`` and ``Q_ii - margin - sum_j t_ij >= 0``;
* second-order cones of dimension 3, ``(a + c - 2 margin, 2 b, a - c)`` for every 2x2 SOS Gram block
  ``[[a, b], [b, c]]`` and every SDSOS pair;
* one PSD cone per SOS Gram block of size >= 3: ``svec(Q - margin I)``, the upper triangle in
  column-major order with off-diagonal entries scaled by sqrt(2) (Clarabel's PSDTriangleCone).

All parameter matrices share ONE sparsity pattern (the union), so a re-solve only forms
``data = [1, theta] @ a_data`` and never re-assembles. Nothing here knows about a solver; the
Clarabel and cvxpy back ends (:mod:`certify.sos.lowering`) read this form.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .basis import triu

__all__ = ["ConicForm", "conic_form"]

SQRT2 = float(np.sqrt(2.0))


@dataclass
class ConicForm:
    """Solver-independent data of one program structure (see the module docstring)."""

    nz: int  # decision entries of the program (a prefix of x)
    nx: int  # all columns of A: z plus DSOS / SDSOS auxiliaries
    nrows: int
    cones: list[tuple[str, int]]  # ("zero", m0), ("nonneg", m1), ("soc", 3) x k, ("psd", n) per block
    indptr: np.ndarray  # CSC pattern of A (union over the parameters)
    indices: np.ndarray
    a_data: np.ndarray  # (K+1, nnz): A_k's values on the pattern
    b_data: np.ndarray  # (K+1, nrows)
    q_data: np.ndarray  # (K+1, nx)
    c_data: np.ndarray  # (K+1,)
    n_identity_rows: int  # the first rows of the zero cone: the coefficient identities
    e_pattern: tuple[np.ndarray, np.ndarray, np.ndarray]  # identities as expr = E z + e: E's (indptr, indices, data)
    e_data: np.ndarray  # (K+1, n_identity_rows): e's values
    assemble_time: float

    @property
    def nparams(self) -> int:
        return self.a_data.shape[0] - 1

    def _weights(self, theta: np.ndarray) -> np.ndarray:
        return np.concatenate([[1.0], np.asarray(theta, dtype=float)])

    def matrix_data(self, theta: np.ndarray) -> np.ndarray:
        """A(theta)'s values on the shared pattern (``indices``, ``indptr``)."""
        return self._weights(theta) @ self.a_data

    def matrix(self, theta: np.ndarray) -> sp.csc_matrix:
        """A(theta) (nrows, nx), CSC with the shared pattern."""
        return sp.csc_matrix((self.matrix_data(theta), self.indices, self.indptr), shape=(self.nrows, self.nx))

    def rhs(self, theta: np.ndarray) -> np.ndarray:
        return self._weights(theta) @ self.b_data

    def cost(self, theta: np.ndarray) -> tuple[np.ndarray, float]:
        w = self._weights(theta)
        return w @ self.q_data, float(w @ self.c_data)

    def identity_system(self, theta: np.ndarray) -> tuple[sp.csc_matrix, np.ndarray]:
        """(E, e) with the identities reading E z + e = 0 at parameters theta; E is (rows, nz) CSC."""
        w = self._weights(theta)
        indptr, indices, data = self.e_pattern
        return sp.csc_matrix((w @ data, indices, indptr), shape=(self.n_identity_rows, self.nz)), w @ self.e_data

    @property
    def eq_mats(self) -> list[tuple[sp.csr_matrix, np.ndarray]]:
        """Per parameter k (0: constant part): the identities' (E_k, e_k)."""
        indptr, indices, data = self.e_pattern
        out = []
        for k in range(self.nparams + 1):
            e = sp.csr_matrix(sp.csc_matrix((data[k], indices, indptr), shape=(self.n_identity_rows, self.nz)))
            e.eliminate_zeros()
            out.append((e, self.e_data[k].copy()))
        return out

    def parameter_term(self, k: int) -> tuple[sp.csc_matrix, np.ndarray, np.ndarray, float]:
        """(A_k, b_k, q_k, c_k) of parameter k (k = 0: the constant part)."""
        a = sp.csc_matrix((self.a_data[k], self.indices, self.indptr), shape=(self.nrows, self.nx))
        a.eliminate_zeros()
        return a, self.b_data[k], self.q_data[k], float(self.c_data[k])

    def cone_slices(self) -> list[tuple[str, int, slice]]:
        """(kind, size, row slice) per cone, in row order."""
        out, row = [], 0
        for kind, size in self.cones:
            count = size if kind in ("zero", "nonneg") else (3 if kind == "soc" else size * (size + 1) // 2)
            out.append((kind, size, slice(row, row + count)))
            row += count
        return out


class _Rows:
    """Rows of s as affine expressions of x: linear part (row, param, col, value), constant (row, param, value)."""

    def __init__(self) -> None:
        self.lin: list[tuple[np.ndarray, ...]] = []
        self.const: list[tuple[np.ndarray, ...]] = []
        self.count = 0

    def start(self) -> int:
        return self.count

    def linear(self, rows, cols, vals, params=None) -> None:
        rows = np.asarray(rows, dtype=np.int64)
        params = np.zeros(rows.size, dtype=np.int64) if params is None else np.asarray(params, dtype=np.int64)
        self.lin.append((rows, params, np.asarray(cols, dtype=np.int64), np.asarray(vals, dtype=float)))

    def constant(self, rows, vals, params=None) -> None:
        rows = np.asarray(rows, dtype=np.int64)
        params = np.zeros(rows.size, dtype=np.int64) if params is None else np.asarray(params, dtype=np.int64)
        self.const.append((rows, params, np.asarray(vals, dtype=float)))

    def poly(self, p) -> None:
        """One row per coefficient of polynomial p (affine in z), appended at the end."""
        r, k, v, c = p.entries()
        r = r + self.count
        lin = v > 0
        self.linear(r[lin], v[lin] - 1, c[lin], k[lin])
        self.constant(r[~lin], c[~lin], k[~lin])
        self.count += p.nterms

    def polys(self, polys) -> None:
        """:meth:`poly` of each polynomial in turn, split into linear and constant parts once for all."""
        if len(polys) < 2:
            for p in polys:
                self.poly(p)
            return
        starts = np.cumsum([self.count] + [p.nterms for p in polys[:-1]])
        r, k, v, c = (np.concatenate(parts) for parts in zip(*(
            (p._r + start, p._p, p._v, p._c) for p, start in zip(polys, starts.tolist()))))
        lin = v > 0
        self.linear(r[lin], v[lin] - 1, c[lin], k[lin])
        const = ~lin
        self.constant(r[const], c[const], k[const])
        self.count += sum(p.nterms for p in polys)

    def grow(self, count: int) -> None:
        self.count += count

    def arrays(self):
        def cat(parts, n):
            if not parts:
                return [np.zeros(0, dtype=np.int64)] * (n - 1) + [np.zeros(0)]
            return [np.concatenate([part[i] for part in parts]) for i in range(n)]
        return cat(self.lin, 4), cat(self.const, 3)


@functools.lru_cache(maxsize=256)
def _upper_index(n: int) -> np.ndarray:
    """(n, n) int array: position of Q_ij's variable in the row-major upper triangle (i <= j).
    Cached and read-only (every compile asks for the same few sizes)."""
    out = np.zeros((n, n), dtype=np.int64)
    i, j = triu(n)
    out[i, j] = np.arange(i.size)
    out[j, i] = out[i, j]
    out.setflags(write=False)
    return out


@functools.lru_cache(maxsize=256)
def _svec_order(n: int) -> tuple[np.ndarray, np.ndarray]:
    """(i, j) of the upper triangle in column-major order: (0,0), (0,1), (1,1), (0,2), ...
    Cached and read-only."""
    j, i = np.tril_indices(n)  # row-major lower triangle (j >= i) == column-major upper triangle
    i.setflags(write=False)
    j.setflags(write=False)
    return i, j


def conic_form(prog) -> ConicForm:
    """Assemble the conic standard form of ``prog`` (its current structure).

    Long because it fills the rows of one sparse matrix cone by cone (identities, scalar and DSOS
    rows, SOC pairs, PSD blocks) with shared column and row counters; split, each part would take
    and return the same counters and triplet lists.
    """
    t0 = time.perf_counter()
    nz = max(prog.num_decision_variables, 1)
    nparam = len(prog._param_names)
    kinds = prog.kinds
    blocks = prog._blocks

    # Auxiliary columns: DSOS t_ij and SDSOS (a_ij, c_ij), allocated block by block after z.
    aux = nz
    dsos_cols, sdsos_cols = {}, {}
    for block in blocks:
        npair = block.size * (block.size - 1) // 2
        if block.cone == "dsos" and block.size > 1:
            dsos_cols[block.index] = aux + np.arange(npair)
            aux += npair
    for block in blocks:
        npair = block.size * (block.size - 1) // 2
        if block.cone == "sdsos" and block.size > 1:
            sdsos_cols[block.index] = (aux + np.arange(npair), aux + npair + np.arange(npair))
            aux += 2 * npair
    nx = aux

    rows = _Rows()
    cones: list[tuple[str, int]] = []

    # ---- zero cone
    rows.polys([ident.expr for ident in prog._identities])
    n_ident = rows.count
    for block in blocks:
        if block.index not in sdsos_cols:
            continue
        n, m = block.size, block.margin
        idx = _upper_index(n) + block.offset
        a_ids, c_ids = sdsos_cols[block.index]
        i, j = triu(n, 1)
        r0 = rows.start()
        diag = np.arange(n)
        rows.linear(r0 + diag, idx[diag, diag], np.ones(n))
        rows.linear(r0 + np.concatenate([i, j]), np.concatenate([a_ids, c_ids]), -np.ones(2 * i.size))
        if m:
            rows.constant(r0 + diag, -m * np.ones(n))
        rows.grow(n)
    if rows.count:
        cones.append(("zero", rows.count))

    # ---- nonnegative cone
    start = rows.count
    nonneg = np.flatnonzero(kinds == 1)
    if nonneg.size:
        rows.linear(rows.start() + np.arange(nonneg.size), nonneg, np.ones(nonneg.size))
        rows.grow(nonneg.size)
    for _, expr in prog._ineqs:
        rows.poly(expr)
    for block in blocks:
        if block.size == 1:
            rows.linear([rows.start()], [block.offset], [1.0])
            if block.margin:
                rows.constant([rows.start()], [-block.margin])
            rows.grow(1)
    for block in blocks:
        if block.index not in dsos_cols:
            continue
        n, m = block.size, block.margin
        idx = _upper_index(n) + block.offset
        t = dsos_cols[block.index]
        i, j = triu(n, 1)
        k = i.size
        r0 = rows.start()
        r1, r2, r3 = r0 + np.arange(k), r0 + k + np.arange(k), r0 + 2 * k + np.arange(n)
        diag = np.arange(n)
        rows.linear(np.concatenate([r1, r2, r3]), np.concatenate([idx[i, j], idx[i, j], idx[diag, diag]]),
                    np.concatenate([-np.ones(k), np.ones(k), np.ones(n)]))
        rows.linear(np.concatenate([r1, r2, r3[i], r3[j]]), np.concatenate([t, t, t, t]),
                    np.concatenate([np.ones(2 * k), -np.ones(2 * k)]))
        if m:
            rows.constant(r3, -m * np.ones(n))
        rows.grow(2 * k + n)
    if rows.count > start:
        cones.append(("nonneg", rows.count - start))

    # ---- second-order cones (t, 2b, a - c)
    for block in blocks:
        n, m = block.size, block.margin
        if block.cone == "sos" and n == 2:
            a, b, c = block.offset, block.offset + 1, block.offset + 2
            r0 = rows.start()
            rows.linear([r0, r0, r0 + 1, r0 + 2, r0 + 2], [a, c, b, a, c], [1.0, 1.0, 2.0, 1.0, -1.0])
            if m:
                rows.constant([r0], [-2.0 * m])
            rows.grow(3)
            cones.append(("soc", 3))
        elif block.index in sdsos_cols:
            idx = _upper_index(n) + block.offset
            a_ids, c_ids = sdsos_cols[block.index]
            i, j = triu(n, 1)
            for p in range(i.size):
                r0 = rows.start()
                rows.linear([r0, r0, r0 + 1, r0 + 2, r0 + 2], [a_ids[p], c_ids[p], idx[i[p], j[p]], a_ids[p], c_ids[p]],
                            [1.0, 1.0, 2.0, 1.0, -1.0])
                rows.grow(3)
                cones.append(("soc", 3))

    # ---- PSD cones
    for block in blocks:
        n, m = block.size, block.margin
        if block.cone != "sos" or n < 3:
            continue
        idx = _upper_index(n) + block.offset
        i, j = _svec_order(n)
        scale = np.where(i == j, 1.0, SQRT2)
        r = rows.start() + np.arange(i.size)
        rows.linear(r, idx[i, j], scale)
        if m:
            on_diag = i == j
            rows.constant(r[on_diag], -m * np.ones(n))
        rows.grow(i.size)
        cones.append(("psd", n))

    (lr, lp, lc, lv), (cr, cp_, cv) = rows.arrays()
    m_rows = rows.count
    # A = -(linear part of s), b = constant part of s.
    indptr, indices, a_data = _pattern(lr, lp, lc, -lv, m_rows, nx, nparam)
    b_data = _summed(cp_, cr, cv, nparam + 1, m_rows)
    # The identities alone, as expr = E z + e (post-processing projects onto them).
    ident = lr < n_ident
    e_pattern = _pattern(lr[ident], lp[ident], lc[ident], lv[ident], n_ident, nz, nparam)

    q_data = np.zeros((nparam + 1, nx))
    c_data = np.zeros(nparam + 1)
    if prog._objective is not None:
        r, k, v, c = (prog._objective * prog._sense).entries()
        lin = v > 0
        np.add.at(q_data, (k[lin], v[lin] - 1), c[lin])
        np.add.at(c_data, k[~lin], c[~lin])

    form = ConicForm(nz, nx, m_rows, cones, indptr, indices, a_data, b_data, q_data, c_data, n_ident, e_pattern,
                     b_data[:, :n_ident].copy(), 0.0)
    form.assemble_time = time.perf_counter() - t0
    return form


def _pattern(rows, params, cols, vals, nrows: int, ncols: int, nparam: int):
    """CSC pattern (indptr, indices) shared by all parameters and the values (K+1, nnz) on it."""
    key = cols * max(nrows, 1) + rows
    uniq, inv = np.unique(key, return_inverse=True)
    data = _summed(params, inv, vals, nparam + 1, uniq.size)
    indices = (uniq % max(nrows, 1)).astype(np.int64)
    indptr = np.concatenate([[0], np.cumsum(np.bincount(uniq // max(nrows, 1), minlength=ncols))]).astype(np.int64)
    return indptr, indices, data


def _summed(k: np.ndarray, i: np.ndarray, vals: np.ndarray, nk: int, ni: int) -> np.ndarray:
    """(nk, ni) array with out[k, i] = sum of vals over the entries (k, i), added in entry order.

    ``np.add.at(out, (k, i), vals)`` by another road: ``np.bincount`` with weights adds in entry order too, so
    the sums are the same to the last bit, and it costs a few microseconds where ``np.add.at`` cost tens (a
    small program's conic form made three such calls). The cast is for no entries: bincount then returns int64."""
    if nk == 1:
        return np.bincount(i, weights=vals, minlength=ni).reshape(1, ni).astype(float, copy=False)
    return np.bincount(k * ni + i, weights=vals, minlength=nk * ni).reshape(nk, ni).astype(float, copy=False)
