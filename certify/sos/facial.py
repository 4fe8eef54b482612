"""Facial reduction of the simplest kind: Gram rows that the identities force to zero.

A coefficient identity that reads ``sum_k c_k Q_kk = 0`` over diagonal entries of PSD Gram
matrices only, every c_k of one sign and no constant (for every parameter value), forces each of
those Q_kk to 0; a PSD matrix with a zero diagonal entry has a zero row and column there. Such
programs have no strictly feasible point, which interior-point methods handle badly: a degree-4
multiplier whose quartic part is constrained to vanish made Clarabel take 5x longer and return a
Gram matrix whose post-processing failed (issue 17). Removing those rows and columns (each entry
fixed at 0 by leaving its column out of every row, the PSD cone shrunk to the remaining basis) gives an equivalent
program over a smaller cone whose relative interior the solver can reach. Repeated to a fixed
point: once a row is gone, an identity whose other terms lived on it may read ``c Q_jj = 0``.

The reduced program is the original one restricted to a face every feasible point lies on, so
its solutions are the original's, written with the fixed entries exactly 0; the certificate then
leaves those basis monomials out (``kept``), which ``verify`` re-checks like any certificate.
Nothing here knows a solver or what the polynomials mean.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from .basis import triu
from .conic import ConicForm, _svec_order, _upper_index

__all__ = ["Reduction", "reduce_form"]


@dataclass(frozen=True)
class Reduction:
    """What :func:`reduce_form` removed: per Gram block the kept basis rows, and the fixed z entries."""

    kept: dict[int, np.ndarray] = field(default_factory=dict)  # block index -> boolean mask (basis rows kept)
    fixed: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))  # z entries fixed at 0

    @property
    def removed(self) -> int:
        """Basis rows removed over all blocks."""
        return int(sum(np.count_nonzero(~k) for k in self.kept.values()))


def reduce_form(prog, form: ConicForm, *, face_margins: bool = False) -> tuple[ConicForm, Reduction]:
    """(form restricted to the face the identities force, what was removed); ``form`` itself when nothing is.

    A block with a Gram margin (Q - margin I in the cone) is left alone: its forced-zero rows make the program
    infeasible, as asked. With ``face_margins`` it is reduced too and its margin holds on the kept rows only
    (Q restricted to the face >= margin I): the portfolio's proof re-solve, whose margin is its own device to
    move a boundary solution inside the cone, not a condition of the program (portfolio._margin_solve).
    """
    blocks = _psd_blocks(prog, form, face_margins)
    if not blocks:
        return form, Reduction()
    dropped = _forced_zero(form, blocks)
    if not any(d.any() for d in dropped.values()):
        return form, Reduction()
    kept = {b.index: ~dropped[b.index] for b in blocks if dropped[b.index].any()}
    return _restrict(prog, form, kept)


def _psd_blocks(prog, form: ConicForm, face_margins: bool = False) -> list:
    """The program's Gram blocks that are one PSD cone each ("sos", size >= 3), with no margin on it unless
    ``face_margins``."""
    slices = [(size, sl) for kind, size, sl in form.cone_slices() if kind == "psd"]
    blocks = [b for b in prog._blocks if b.cone == "sos" and b.size >= 3]
    if len(blocks) != len(slices):  # not the layout of conic_form: leave the form alone
        return []
    b_any = np.abs(form.b_data).max(axis=0) if form.b_data.size else np.zeros(form.nrows)
    return [b for b, (size, sl) in zip(blocks, slices) if size == b.size and (face_margins or not b_any[sl].any())]


def _forced_zero(form: ConicForm, blocks) -> dict[int, np.ndarray]:
    """Per block index, the basis rows the identities force to zero (fixed point of the rule above)."""
    rows, cols, vals, nrows = _identity_terms_without_parameters(form)
    col_block = np.full(form.nz, -1, dtype=np.int64)  # column -> position in ``blocks`` (diagonal entries only)
    col_row = np.full(form.nz, -1, dtype=np.int64)  # column -> basis row of that diagonal entry
    for pos, b in enumerate(blocks):
        diag = b.offset + np.diagonal(_upper_index(b.size))
        col_block[diag] = pos
        col_row[diag] = np.arange(b.size)
    dropped = {b.index: np.zeros(b.size, dtype=bool) for b in blocks}
    zero_col = np.zeros(form.nz, dtype=bool)
    while rows.size:
        alive = ~zero_col[cols]
        bad = np.bincount(rows[alive & (col_block[cols] < 0)], minlength=nrows) > 0  # a term that is no Gram diagonal
        pos = np.bincount(rows[alive & (vals > 0)], minlength=nrows)
        neg = np.bincount(rows[alive & (vals < 0)], minlength=nrows)
        forcing = ~bad & ((pos == 0) != (neg == 0))  # terms of one sign only
        hit = alive & forcing[rows]
        if not hit.any():
            break
        hit_cols = cols[hit]
        hit_block = col_block[hit_cols]
        # per block: its forced rows, their whole rows and columns
        for at in np.flatnonzero(np.bincount(hit_block, minlength=len(blocks))).tolist():
            b = blocks[at]
            r = col_row[hit_cols[hit_block == at]]
            dropped[b.index][r] = True
            zero_col[b.offset + _upper_index(b.size)[r]] = True
    return dropped


def _identity_terms_without_parameters(form: ConicForm):
    """(rows, cols, values, row count) of E_0's nonzeros on identity rows no parameter touches, with no constant."""
    indptr, indices, data = form.e_pattern
    nrows = form.n_identity_rows
    ok = ~np.any(form.e_data != 0, axis=0)
    if data.shape[0] > 1:
        touched = np.any(data[1:] != 0, axis=0)
        ok[indices[touched]] = False
    cols = np.repeat(np.arange(form.nz), np.diff(indptr))
    sel = ok[indices] & (data[0] != 0)
    return indices[sel], cols[sel], data[0][sel], nrows


def _restrict(prog, form: ConicForm, kept: dict[int, np.ndarray]) -> tuple[ConicForm, Reduction]:
    """The form without the dropped Gram rows: their entries' columns emptied (fixed at 0: they appear in
    no row and cost nothing), their PSD rows removed, and identity rows left with no term and no constant
    removed. Column numbering and the identity system (E z + e, for post-processing) stay as they were.

    A reduced PSD cone keeps the rows of its kept entries in order: removing indices from the
    column-major upper triangle keeps the relative order, which is the smaller block's svec order.
    """
    keep_row = np.ones(form.nrows, dtype=bool)
    fixed = []
    cones: list[tuple[str, int]] = []
    psd = iter([b for b in prog._blocks if b.cone == "sos" and b.size >= 3])
    for kind, size, sl in form.cone_slices():
        block = next(psd) if kind == "psd" else None
        mask = None if block is None else kept.get(block.index)
        if mask is None:
            cones.append((kind, size))
            continue
        i, j = _svec_order(size)
        keep_row[sl] = mask[i] & mask[j]
        ti, tj = triu(size)
        fixed.append(block.offset + np.flatnonzero(~(mask[ti] & mask[tj])))
        cones.append((kind, int(mask.sum())))
    fixed_cols = np.sort(np.concatenate(fixed))
    cols = np.repeat(np.arange(form.nx), np.diff(form.indptr))
    fixed_mask = np.zeros(form.nx, dtype=bool)
    fixed_mask[fixed_cols] = True
    live = ~fixed_mask[cols]
    zero = cones[0][1] if cones and cones[0][0] == "zero" else 0
    has_term = np.bincount(form.indices[live], minlength=form.nrows) > 0
    empty = ~has_term & ~np.any(form.b_data != 0, axis=0)
    keep_row[:zero] &= ~empty[:zero]  # 0 = 0: nothing left to state (a nonzero constant stays: infeasible)
    live &= keep_row[form.indices]
    new_of = np.cumsum(keep_row) - 1
    nrows = int(keep_row.sum())
    # Deleting entries and renumbering rows monotonically keeps the CSC pattern sorted and duplicate-free.
    indices = new_of[form.indices[live]]
    indptr = np.concatenate([[0], np.cumsum(np.bincount(cols[live], minlength=form.nx))]).astype(np.int64)
    a_data = form.a_data[:, live]
    if zero:
        cones[0] = ("zero", zero - int(np.count_nonzero(empty[:zero])))
        if cones[0][1] == 0:
            cones.pop(0)
    reduced = ConicForm(form.nz, form.nx, nrows, cones, indptr, indices, a_data, form.b_data[:, keep_row], form.q_data,
                        form.c_data, form.n_identity_rows, form.e_pattern, form.e_data, form.assemble_time)
    return reduced, Reduction(kept=kept, fixed=fixed_cols)
