"""The filter QP solved exactly by enumerating active sets (KKT), as one casadi graph.

The filters' QPs (paper eqs. linear-mimo-ex-internal and clf-cbf-qp) are tiny: the variables are
the m inputs (and the CLF slack delta), the constraints the barrier row mu0 + a u >= 0, the
equalities E u + e0 = 0, the CLF row and the input box. Their cost is a weighted distance,

    min  sum_i w_i (z_i - r_i)^2      (w = 1, r = u_ref for u; w = slack weight, r = 0 for delta)
    s.t. A_eq z = b_eq,  G z <= g,

strictly convex, so the minimiser is unique and is the KKT point of any active set S that
satisfies the KKT conditions. For S (rows of G held with equality, with the equalities):
M = [A_eq; G_S], d = [b_eq; g_S], H = 2 diag(w),

    (M H^-1 M') lambda = M r - d,     z = r - H^-1 M' lambda,

and S is the answer when lambda_S >= 0 (dual feasibility) and G z <= g, A_eq z = b_eq hold
(primal feasibility), each to KKT_TOL relative to the numbers involved. By Caratheodory's theorem
for cones some S with at most (variables - equalities) rows, and never both sides of one input's
box, satisfies them, so those are the candidates; they are tried by size (the inactive filter,
S empty, first) and the first that passes is taken. (At most MAX_CANDIDATES sets are enumerated: QPs
with more, e.g. four inputs with a box, go to Clarabel.)

The whole enumeration is one casadi expression of the QP data (``filter_qp_function``): evaluated
numerically at one state (``active_set_filter_qp``) or inlined into the compiled closed loop
(certify.validation.qp_loop). When no candidate passes (the QP is infeasible, or its rows are
degenerate beyond the enumeration), ``ok`` is 0 and the caller solves the QP with Clarabel, which
decides infeasibility exactly as before (certify.validation.filters._clarabel_filter_qp).
"""

from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass

import casadi
import numpy as np

KKT_TOL = 1e-9
"""Relative tolerance of the KKT check (the candidate's own residuals are round-off, ~1e-15)."""
MAX_CANDIDATES = 128
"""Largest enumeration built (three inputs with a two-sided box and a relaxed CLF: 100 sets, 2 s to build);
a QP with more candidate sets (four inputs with a box, ...) is left to Clarabel at every period."""


@dataclass(frozen=True)
class QPShape:
    """What the filter QP contains: m inputs, p equalities, a CLF row (with a slack when relaxed),
    and per input which sides of its box are finite ((has_low, has_high) pairs; () without a box)."""

    m: int
    p: int
    clf: bool
    slack: bool
    box: tuple[tuple[bool, bool], ...] = ()

    @property
    def size(self) -> int:
        """Number of entries of the stacked data vector (``stack_data``)."""
        clf = 2 + self.m if self.clf else 0
        return 2 * self.m + 1 + self.p * self.m + self.p + clf + 2 + sum(lo + hi for lo, hi in self.box)


def stack_data(u_ref, mu0, a, E, e0, V, LfV, LgV, rate, weight, box=None) -> list:
    """The data vector of ``filter_qp_function``: [u_ref, mu0, a, E (row-major), e0, (V, LfV, LgV), rate, weight,
    finite box sides (low_i, high_i in input order)]. Entries may be numbers or casadi expressions."""
    values = [*u_ref, mu0, *a, *np.ravel(E), *e0]
    if V is not None:
        values += [V, LfV, *LgV]
    values += [rate, weight]
    if box is not None:
        for low, high in zip(*box):
            values += [v for v in (low, high) if np.isfinite(v)]
    return values


def box_pattern(box) -> tuple[tuple[bool, bool], ...]:
    """The finite sides of a box (low, high) as QPShape.box (() for no box)."""
    if box is None:
        return ()
    return tuple((bool(np.isfinite(lo)), bool(np.isfinite(hi))) for lo, hi in zip(*box))


def _rows(shape: QPShape, v):
    """(w, r, A_eq, b_eq, G, g, box_input) of the QP from the stacked data ``v`` (casadi SX vector).

    Rows of G in the order of the Clarabel formulation: barrier, CLF, then per input its high and low side;
    ``box_input[k]`` is the input of row k when it is a box row, else -1."""
    m, p = shape.m, shape.p
    nz = m + (1 if shape.slack else 0)
    at = iter(range(v.numel()))

    def take(count: int) -> list:
        return [v[next(at)] for _ in range(count)]

    u_ref, (mu0,), a, E, e0 = take(m), take(1), take(m), take(p * m), take(p)
    clf = take(2 + m) if shape.clf else None
    rate, weight = take(2)
    pad = [0.0] * (nz - m)
    w = [1.0] * m + [weight] * (nz - m)
    r = u_ref + pad
    A_eq = [E[j * m:(j + 1) * m] + pad for j in range(p)]
    b_eq = [-value for value in e0]
    G, g, box_input = [[-entry for entry in a] + pad], [mu0], [-1]
    if clf is not None:
        V, LfV, LgV = clf[0], clf[1], clf[2:]
        G.append(LgV + ([-1.0] if shape.slack else []))
        g.append(-LfV - rate * V)
        box_input.append(-1)
    for i, (has_low, has_high) in enumerate(shape.box):
        low = take(1)[0] if has_low else None
        high = take(1)[0] if has_high else None
        unit = [1.0 if j == i else 0.0 for j in range(nz)]
        for sign, side in ((1.0, high), (-1.0, low)):
            if side is not None:  # sign u_i <= sign side
                G.append([sign * entry for entry in unit])
                g.append(sign * side)
                box_input.append(i)
    return w, r, A_eq, b_eq, G, g, box_input


def candidate_sets(rows: int, box_input: list[int], most: int) -> list[tuple[int, ...]]:
    """Active sets to try: at most ``most`` rows, never both sides of one input's box, smallest first."""
    sets = []
    for size in range(0, min(rows, most) + 1):
        for chosen in itertools.combinations(range(rows), size):
            inputs = [box_input[k] for k in chosen if box_input[k] >= 0]
            if len(inputs) == len(set(inputs)):
                sets.append(chosen)
    return sets


def _kkt_candidate(w, r, A_eq, b_eq, G, g, active: tuple[int, ...]):
    """(z, valid) for one active set: the KKT system solved, and the KKT conditions checked (module docstring)."""
    nz = len(r)
    W_inv = casadi.diag(casadi.vertcat(*[1.0 / (2.0 * wi) for wi in w]))
    r_vec = casadi.vertcat(*r)
    rows = A_eq + [G[k] for k in active]
    rhs = b_eq + [g[k] for k in active]
    if rows:
        M = casadi.vertcat(*[casadi.horzcat(*row) for row in rows])
        d = casadi.vertcat(*rhs)
        lam = casadi.solve(casadi.mtimes([M, W_inv, M.T]), casadi.mtimes(M, r_vec) - d)
        z = r_vec - casadi.mtimes([W_inv, M.T, lam])
    else:
        lam, z = casadi.SX(0, 1), r_vec
    valid = casadi.SX(1)
    scale_lam = 1.0 + (casadi.mmax(casadi.fabs(lam)) if lam.numel() else 0.0)
    for j in range(len(A_eq), lam.numel()):  # multipliers of the active inequalities
        valid = casadi.logic_and(valid, lam[j] >= -KKT_TOL * scale_lam)
    for row, side, equality in [(row, side, True) for row, side in zip(A_eq, b_eq)] + \
                               [(row, side, False) for row, side in zip(G, g)]:
        value = sum(row[i] * z[i] for i in range(nz))
        scale = 1.0 + casadi.fabs(side) + sum(casadi.fabs(row[i] * z[i]) for i in range(nz))
        excess = casadi.fabs(value - side) if equality else value - side
        valid = casadi.logic_and(valid, excess <= KKT_TOL * scale)
    total = casadi.sum1(casadi.fabs(z)) + (casadi.sum1(casadi.fabs(lam)) if lam.numel() else 0.0)
    finite = total - total == 0  # false for inf and nan (a singular M H^-1 M')
    return z, casadi.logic_and(valid, finite)


@functools.lru_cache(maxsize=64)
def filter_qp_function(shape: QPShape) -> casadi.Function | None:
    """casadi Function data -> (z, ok): the filter QP of ``shape`` by active sets (z = [u; delta]);
    None when the enumeration would exceed MAX_CANDIDATES sets."""
    v = casadi.SX.sym("qp", shape.size)
    w, r, A_eq, b_eq, G, g, box_input = _rows(shape, v)
    nz = len(r)
    sets = candidate_sets(len(G), box_input, nz - shape.p)
    if len(sets) > MAX_CANDIDATES:
        return None
    z_out = casadi.SX(np.full(nz, np.nan))
    ok = casadi.SX(0)
    for active in reversed(sets):  # the first passing set wins
        z, valid = _kkt_candidate(w, r, A_eq, b_eq, G, g, active)
        z_out = casadi.if_else(valid, z, z_out)
        ok = casadi.logic_or(valid, ok)
    return casadi.Function("filter_qp_active_set", [v], [z_out, ok])


def active_set_filter_qp(data, rate: float, relaxed: bool, weight: float, box=None) -> tuple[np.ndarray, bool]:
    """(z, ok) for a filters.QPData at one state: z = [u; delta] (delta only for a relaxed CLF)."""
    clf = data.V is not None
    shape = QPShape(len(data.u_ref), len(data.e0), clf, clf and relaxed, box_pattern(box))
    values = stack_data(data.u_ref, data.mu0, data.a, data.E, data.e0, data.V, data.LfV, data.LgV, rate, weight,
                        box)
    function = filter_qp_function(shape)
    if function is None:
        return np.full(shape.m + shape.slack, np.nan), False
    z, ok = function(np.asarray(values, dtype=float))
    return np.asarray(z, dtype=float).ravel(), bool(float(ok))
