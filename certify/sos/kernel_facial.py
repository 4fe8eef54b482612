"""Facial reduction beyond coordinate directions: exact rational kernel vectors of a Gram matrix.

A polynomial on the boundary of the SOS cone has only singular Gram matrices. When the common kernel
is a coordinate direction (a basis monomial whose diagonal entry must be 0) the rounding zeroes that
row (certify.sos.exact); (x^2 - y^2)^2 + 1 has instead the kernel direction x^2 + y^2 in the basis
(1, x^2, y^2), and no rounding of the entries one by one lands on a PSD matrix. Following Peyrl and
Parrilo (and Permenter and Parrilo's facial reduction), the numerical kernel of the solver's Gram
matrix is read as a rational subspace (a reduced row-echelon basis with small denominators), and the
exact projection then makes Q v = 0 hold exactly for every such v, together with the identities. The
result is checked like every other exact certificate (exact LDL', which accepts a zero pivot with a
zero row), so a wrong guess of the kernel can only make the rounding fail, never pass a false claim.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np

KERNEL_TOLERANCE = 1e-7
"""Eigenvalues below this (relative to the largest diagonal entry) span the numerical kernel."""
KERNEL_TOLERANCES = (KERNEL_TOLERANCE, 1e-3)
"""Thresholds tried in order: a solver's interior point can stay ~1e-4 off a face it must lie on (a block
of (x^2 + x y - y^2)^2 + 1 that must be 0 came back as 1.7e-4 I); a wrong guess only fails the rounding."""
MAX_DENOMINATOR = 1000
"""Denominators of the rational kernel basis (kernel directions of a polynomial's Gram are simple)."""
SUPPORT_TOLERANCE = 1e-3
"""A coordinate whose weight in the numerical kernel (the norm of its row of an orthonormal kernel basis)
is below this is not in the kernel's support: its entries are solver noise, not a direction."""


def _numerical_kernel(q: np.ndarray, keep: list[int], tolerance: float) -> tuple[np.ndarray, float, np.ndarray]:
    """(q restricted to ``keep``, its scale max(1, largest diagonal entry), an orthonormal basis of the eigenvectors
    whose eigenvalues are <= tolerance * scale, as columns: no columns when ``keep`` is empty or q is definite)."""
    if not keep:
        return np.zeros((0, 0)), 1.0, np.zeros((0, 0))
    sub = q[np.ix_(keep, keep)]
    scale = max(1.0, float(np.abs(np.diag(sub)).max()))
    values, vectors = np.linalg.eigh(sub)
    return sub, scale, vectors[:, values <= tolerance * scale]


def kernel_vectors(q: np.ndarray, keep: list[int], tolerance: float = KERNEL_TOLERANCE) -> list[dict[int, Fraction]]:
    """A rational basis of the numerical kernel of q restricted to the rows and columns ``keep``.

    Each vector is {row index of q: rational entry}; [] when the restricted matrix is numerically
    positive definite, or when the rounded vectors are not in its numerical kernel. The basis is the
    reduced row echelon form of the kernel (unique for a subspace, so rational when the subspace is,
    whatever irrational vectors the eigen-solver returns), after removing the coordinates outside the
    kernel's support: a noise entry of 1e-4 there would otherwise be chosen as a pivot and blow the
    other entries up (the miss of (x^2 + x y - y^2)^2 + 1, whose kernel {a + b - c = 0} in
    (x^2, x y, y^2) is rational although its real zeros (1, r, r^2), r = (1 +- sqrt 5)/2, are not).
    """
    sub, scale, null = _numerical_kernel(q, keep, tolerance)
    if not null.shape[1]:
        return []
    null[np.linalg.norm(null, axis=1) < SUPPORT_TOLERANCE] = 0.0  # coordinates outside the kernel's support
    rows = null.T.copy()
    rows[np.abs(rows) < 1e-4 * np.abs(rows).max(axis=1, keepdims=True)] = 0.0  # solver noise off the face
    basis = _row_echelon(rows)
    out = []
    for row in basis:
        v = [Fraction(float(x)).limit_denominator(MAX_DENOMINATOR) for x in row]
        as_float = np.array([float(x) for x in v])
        if np.linalg.norm(sub @ as_float) > 1e-3 * scale * max(1.0, np.linalg.norm(as_float)):
            return []
        out.append({keep[i]: x for i, x in enumerate(v) if x})
    return out


def _row_echelon(rows: np.ndarray) -> np.ndarray:
    """The reduced row-echelon form of a full-rank k x n matrix (partial pivoting, floats)."""
    A = np.array(rows, dtype=float)
    k, n = A.shape
    r = 0
    for col in range(n):
        if r == k:
            break
        pivot = r + int(np.argmax(np.abs(A[r:, col])))
        if abs(A[pivot, col]) < SUPPORT_TOLERANCE * max(1e-300, float(np.abs(A[r:]).max())):
            continue
        A[[r, pivot]] = A[[pivot, r]]
        A[r] /= A[r, col]
        for i in range(k):
            if i != r:
                A[i] -= A[i, col] * A[r]
        r += 1
    return A[:r]


CLOSURE_TOLERANCE = 1e-3
"""Integer relations among a kernel vector's entries are accepted to this residual (the solver's ~1e-4)."""
CLOSURE_COEFFICIENT = 12
"""Largest relation coefficient: the true relations of a polynomial's zero vectors are small integers, while
spurious ones at CLOSURE_TOLERANCE need coefficients of ~(1/tolerance)^(1/(n-1))."""


def closure_vectors(q: np.ndarray, keep: list[int], tolerance: float = KERNEL_TOLERANCE) -> list[dict[int, Fraction]]:
    """The smallest rational subspace containing a one-dimensional irrational numerical kernel, as kernel rows.

    A rational Gram's kernel is a rational subspace; when the solver's kernel vector v (a real zero's monomial
    vector such as (1, a, 1, a + 3), a = (sqrt 13 - 3)/2) is irrational, every rational Gram on the face also
    annihilates v's conjugates, i.e. the rational span of v: the vectors u with c'u = 0 for every integer
    relation c'v = 0 among v's entries (found by PSLQ, one coordinate eliminated per relation). The face is
    then smaller than the solver's, so the exact projection moves further (and may fail); a spurious relation
    can only make it fail. [] unless the numerical kernel is one-dimensional and not rational.
    """
    import mpmath

    _, _, null = _numerical_kernel(q, keep, tolerance)
    if null.shape[1] != 1:
        return []
    v = null[:, 0] / np.abs(null[:, 0]).max()
    v[np.abs(v) < SUPPORT_TOLERANCE] = 0.0
    relations = [[Fraction(int(i == j)) for j in range(len(v))] for i in range(len(v)) if v[i] == 0.0]
    active = [i for i in range(len(v)) if v[i] != 0.0]
    while len(active) >= 2:
        with mpmath.workdps(20):
            found = mpmath.pslq([mpmath.mpf(float(v[i])) for i in active], tol=CLOSURE_TOLERANCE,
                                maxcoeff=CLOSURE_COEFFICIENT, maxsteps=2000)
        if found is None:
            break
        row = [Fraction(0)] * len(v)
        for i, c in zip(active, found):
            row[i] = Fraction(int(c))
        relations.append(row)
        active.remove(max(i for i, c in zip(active, found) if c))
    return [{keep[i]: x for i, x in enumerate(u) if x} for u in _rational_nullspace(relations, len(v))]


def _rational_nullspace(rows: list[list[Fraction]], n: int) -> list[list[Fraction]]:
    """A basis of {u : r'u = 0 for every row r} in exact arithmetic (all of Q^n when there are no rows)."""
    A = [row[:] for row in rows]
    pivots, r = [], 0
    for col in range(n):
        pivot = next((i for i in range(r, len(A)) if A[i][col] != 0), None)
        if pivot is None:
            continue
        A[r], A[pivot] = A[pivot], A[r]
        A[r] = [a / A[r][col] for a in A[r]]
        for i in range(len(A)):
            if i != r and A[i][col] != 0:
                A[i] = [a - A[i][col] * b for a, b in zip(A[i], A[r])]
        pivots.append(col)
        r += 1
    basis = []
    for free in (c for c in range(n) if c not in pivots):
        u = [Fraction(0)] * n
        u[free] = Fraction(1)
        for i, col in enumerate(pivots):
            u[col] = -A[i][free]
        basis.append(u)
    return basis
