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
MAX_DENOMINATOR = 1000
"""Denominators of the rational kernel basis (kernel directions of a polynomial's Gram are simple)."""


def kernel_vectors(q: np.ndarray, keep: list[int]) -> list[dict[int, Fraction]]:
    """A rational basis of the numerical kernel of q restricted to the rows and columns ``keep``.

    Each vector is {row index of q: rational entry}; [] when the restricted matrix is numerically
    positive definite, or when the rounded vectors are not in its numerical kernel.
    """
    if not keep:
        return []
    sub = q[np.ix_(keep, keep)]
    scale = max(1.0, float(np.abs(np.diag(sub)).max()))
    values, vectors = np.linalg.eigh(sub)
    null = vectors[:, values <= KERNEL_TOLERANCE * scale]
    if not null.shape[1]:
        return []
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
        if abs(A[pivot, col]) < 1e-4 * max(1e-300, float(np.abs(A[r:]).max())):
            continue
        A[[r, pivot]] = A[[pivot, r]]
        A[r] /= A[r, col]
        for i in range(k):
            if i != r:
                A[i] -= A[i, col] * A[r]
        r += 1
    return A[:r]
