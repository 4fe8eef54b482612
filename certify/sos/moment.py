"""The dual (moment) form of a :class:`~certify.sos.conic.ConicForm`, and the map back to the Gram form.

The conic form (P) ``min q'x + c0  s.t.  A x + s = b, s in K`` has the dual (D)

    max  -b'y + c0   s.t.   A'y + q = 0,   y_Z free,   y_C in K        (Z: zero rows, C: cone rows).

In an SOS program almost every column of A is a Gram entry that appears in ONE cone row (its svec
row) and in the coefficient identities; that cone row holds only this column. Call such a column a
pivot j with row r(j) and entry a_j. D's equation for a pivot column gives the cone multiplier in
closed form, y_r = -(q_j + A_{Z,j}'y_Z) / a_j, so D only keeps u = (y_Z, y_C') (C': cone rows that
are not pivot rows) and becomes

    min  c_u'u   s.t.   G u + w = h,  w in K,     A_u u = b_u,

whose m = |Z| + |C'| unknowns are essentially the monomials of the identities (455 for a dense
84x84 Gram program, against 3570 Gram entries): an interior-point method on this form factors an
m x m Schur complement. The multipliers of this problem are P's solution: w = s_C (the Gram
matrices) and lambda = -x_F (the non-pivot columns), x_j = (b_r - w_r) / a_j on the pivots.
Nothing here knows a solver.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .conic import ConicForm

__all__ = ["MomentForm", "moment_form"]


@dataclass
class MomentForm:
    """D with the pivot multipliers eliminated, at one parameter value (see the module docstring).

    Cone rows keep the conic form's order and svec convention, so ``G`` and ``h`` have the conic
    form's cone-row count and the cone list ``cones`` (without the zero cone).
    """

    G: sp.csc_matrix  # (n_cone_rows, m)
    h: np.ndarray  # (n_cone_rows,)
    c: np.ndarray  # (m,)
    offset: float  # D's value is -(c'u + offset) + c0
    A: sp.csc_matrix  # (|F|, m)
    b: np.ndarray  # (|F|,)
    cones: list[tuple[str, int]]
    m0: int  # zero rows of P
    pivot_cols: np.ndarray  # (|P|,) column of each pivot
    pivot_rows: np.ndarray  # (|P|,) cone row (0-based among cone rows) of each pivot
    pivot_vals: np.ndarray  # a_j
    free_cols: np.ndarray  # F: columns of P that are not pivots, in the order of A's rows
    b_cone: np.ndarray  # P's b on the cone rows
    nx: int

    @property
    def m(self) -> int:
        return self.G.shape[1]

    def primal(self, w: np.ndarray, lam: np.ndarray) -> np.ndarray:
        """P's x (nx,) from this problem's cone multiplier w (cone rows) and equality multiplier lambda."""
        x = np.zeros(self.nx)
        x[self.free_cols] = -lam
        x[self.pivot_cols] = (self.b_cone[self.pivot_rows] - w[self.pivot_rows]) / self.pivot_vals
        return x


def moment_form(form: ConicForm, theta: np.ndarray) -> MomentForm:
    """Eliminate the pivot multipliers of D at parameters theta (a few sparse products)."""
    a = form.matrix(theta).tocsc()
    a.eliminate_zeros()
    b = form.rhs(theta)
    q, _ = form.cost(theta)
    m0 = dict(form.cones).get("zero", 0) if form.cones and form.cones[0][0] == "zero" else 0
    cone_list = [c for c in form.cones if c[0] != "zero"]
    nrows, nx = a.shape
    ac = sp.csc_matrix(a[m0:])  # cone rows
    az = sp.csc_matrix(a[:m0])  # zero rows
    ncr = nrows - m0
    # Pivots: a column with exactly one cone-row entry, in a cone row that holds only that column.
    col_count = np.diff(ac.indptr)
    row_count = np.bincount(ac.indices, minlength=ncr)
    single = np.flatnonzero(col_count == 1)
    rows_of = ac.indices[ac.indptr[single]]
    vals_of = ac.data[ac.indptr[single]]
    ok = (row_count[rows_of] == 1) & (vals_of != 0)
    pcols, prows, pvals = single[ok], rows_of[ok], vals_of[ok]
    is_pivot = np.zeros(nx, dtype=bool)
    is_pivot[pcols] = True
    # A column in no row with no cost (an entry facial reduction fixed at 0, certify/sos/facial.py) states 0 = 0
    # in D: left out (its x stays 0), else the equalities would be rank deficient.
    fcols = np.flatnonzero(~is_pivot & ((np.diff(a.indptr) > 0) | (q != 0)))
    pivot_row = np.zeros(ncr, dtype=bool)
    pivot_row[prows] = True
    crows = np.flatnonzero(~pivot_row)  # C': cone rows kept as unknowns
    m = m0 + crows.size
    # y_C = T u + t: pivot rows from y_Z, C' rows are u's tail.
    azp = sp.csc_matrix(az[:, pcols])  # (m0, |P|)
    t_piv = sp.csr_matrix(sp.diags(1.0 / pvals) @ (-(azp.T)))
    t_rows = sp.coo_matrix(t_piv)
    r_idx = np.concatenate([prows[t_rows.row], crows])
    c_idx = np.concatenate([t_rows.col, m0 + np.arange(crows.size)])
    v = np.concatenate([t_rows.data, np.ones(crows.size)])
    T = sp.csc_matrix((v, (r_idx, c_idx)), shape=(ncr, m))
    t = np.zeros(ncr)
    t[prows] = -q[pcols] / pvals
    # D: min b'y = b_Z'y_Z + b_C'(T u + t)
    b_cone = b[m0:]
    c_u = np.concatenate([b[:m0], np.zeros(crows.size)]) + T.T @ b_cone
    offset = float(b_cone @ t)
    # Non-pivot columns: A_{Z,F}'y_Z + A_{C,F}'y_C = -q_F, and A_{C,F} touches only C' rows.
    af = sp.csc_matrix(a[:, fcols])
    a_u = sp.hstack([sp.csc_matrix(af[:m0].T), sp.csc_matrix(af[m0:][crows].T)]).tocsc()
    return MomentForm(sp.csc_matrix(-T), t, c_u, offset, a_u, -q[fcols], cone_list, m0, pcols, prows, pvals, fcols,
                      b_cone, nx)
