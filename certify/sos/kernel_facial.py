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
    if not keep:
        return []
    sub = q[np.ix_(keep, keep)]
    scale = max(1.0, float(np.abs(np.diag(sub)).max()))
    values, vectors = np.linalg.eigh(sub)
    null = vectors[:, values <= tolerance * scale]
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
