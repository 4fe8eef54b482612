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
An irrational numerical kernel (of any dimension) is replaced by its rational closure (``closure_vectors``,
integer relations by LLL): the face every rational Gram lies on. ``faces`` lists the guesses in order and
``project_on_face`` is the exact projection onto one (identities and Q v = 0 together).
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from .exact_rows import _block_matrix, _rows_of, _section, _solve_least_norm, _zero_rows
from .handles import KIND_NONNEG
from .rational import fraction_text, psd_by_ldl, round_rational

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
"""An integer relation c among the rows of an orthonormal kernel basis N whose largest eigenvalue is lam (relative
to the block's scale) is accepted when |c' N| <= max(this, sqrt lam) |c|: a PSD point at distance d from a face
has off-face entries of order d and near-kernel eigenvalues of order d^2 (a Schur complement), so its kernel
vectors are off by about sqrt lam (seen: entries 2e-3 beside eigenvalues 2e-4 on Clarabel's inaccurate
(x^3 - 2 x y^2 + y^3)^2 + 1)."""
CLOSURE_COEFFICIENT = 12
"""Largest relation coefficient: the true relations of a polynomial's zero vectors are small integers."""
CLOSURE_SCALES = (1e8, 1e6)
"""Weights S of the relation lattice [I | round(S N)], tried in order. Its LLL-reduced basis has the true
relations (|c' N| the kernel's error, 3e-5 seen) among its short vectors while S times that error stays
below the lattice's typical length det^(1/m) = S^(k/m) (m rows, k kernel dimensions); a light weight lets
spurious ones through (S = 1e3 on a 6 x 2 kernel: coefficients <= 12 at residual 6e-4)."""
CLOSURE_MAX_ROWS = 20
"""Largest block (rows kept) whose kernel closure is computed (sympy's LLL in integers: 0.05 s at 10 rows,
0.5 s at 20, 2.5 s at 30, 7.6 s at 40 rows with a 10-dimensional kernel)."""


def closure_vectors(q: np.ndarray, keep: list[int], tolerance: float = KERNEL_TOLERANCE,
                    scale: float = CLOSURE_SCALES[0]) -> list[dict[int, Fraction]]:
    """A basis of the smallest rational subspace containing the numerical kernel (any dimension), as kernel rows.

    A rational Gram's kernel is a rational subspace; when the solver's kernel is spanned by irrational vectors
    (real zeros' monomial vectors such as (1, a, 1, a + 3), a = (sqrt 13 - 3)/2, or two such zeros at once),
    every rational Gram on the face also annihilates their conjugates, i.e. the rational closure: the vectors
    u with c'u = 0 for every integer relation c'N = 0 among the rows of the kernel basis N. The relations are
    the short vectors of the lattice spanned by the rows of [I | round(S N)] (Lenstra-Lenstra-Lovasz, as in
    simultaneous integer-relation finding); with no relation the closure is everything and the block is 0 on
    ``keep``. The face is then smaller than the solver's, so the exact projection moves further (and may
    fail); a spurious relation can only make it fail. [] when the restricted matrix is numerically definite,
    too large (CLOSURE_MAX_ROWS), or the relations would not leave the numerical kernel inside the closure.
    """
    sub, size, null = _numerical_kernel(q, keep, tolerance)
    k, m = null.shape[1], len(keep)
    if not k or m > CLOSURE_MAX_ROWS:
        return []
    largest = float(np.linalg.norm(sub @ null, 2)) / size  # the kernel's largest |eigenvalue|, relative
    support = np.linalg.norm(null, axis=1) >= SUPPORT_TOLERANCE
    relations = [[Fraction(int(i == j)) for j in range(m)] for i in range(m) if not support[i]]
    active = np.flatnonzero(support).tolist()
    found = _integer_relations(null[active], scale, max(CLOSURE_TOLERANCE, float(np.sqrt(largest))))
    if found is None:
        return []
    for c in found:
        row = [Fraction(0)] * m
        for i, a in zip(active, c):
            row[i] = Fraction(a)
        relations.append(row)
    basis = _rational_nullspace(relations, m)
    if len(basis) < k:
        return []
    return [{keep[i]: x for i, x in enumerate(u) if x} for u in basis]


def _integer_relations(null: np.ndarray, scale: float, residual: float) -> list[list[int]] | None:
    """Integer vectors c (|c| <= CLOSURE_COEFFICIENT) with |c' null| <= residual |c|: the accepted rows
    of an LLL-reduced basis of the lattice [I | round(scale null)] (sympy, exact integers). None when that
    lattice's expected shortest length (Gaussian heuristic, sqrt(m / (2 pi e)) scale^(k/m) for m rows and k
    columns of null) is below CLOSURE_COEFFICIENT: small spurious relations then exist at any residual (seen:
    40 accepted on a random 40 x 2 kernel), and their absence would not mean that there are none."""
    from sympy import ZZ
    from sympy.polys.matrices import DomainMatrix

    m, k = null.shape
    if m < 2:
        return []
    if np.sqrt(m / (2 * np.pi * np.e)) * scale ** (k / m) < CLOSURE_COEFFICIENT:
        return None
    rows = [[ZZ(int(i == j)) for j in range(m)] + [ZZ(int(round(scale * null[i, c]))) for c in range(k)]
            for i in range(m)]
    reduced = DomainMatrix(rows, (m, m + k), ZZ).lll().to_Matrix()
    found = []
    for r in range(m):
        c = np.array([int(reduced[r, j]) for j in range(m)])
        size = float(np.linalg.norm(c))
        if size and np.abs(c).max() <= CLOSURE_COEFFICIENT and np.linalg.norm(c @ null) <= residual * size:
            found.append(c.tolist())
    return found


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


# ----------------------------------------------------------------------------------------
# the exact projection onto a face (identities and Q v = 0 together)

KERNEL_ROWS = 400
"""Largest exact system (identity monomials plus kernel rows) the kernel projection solves."""
KERNEL_CORRECTION = 1e-3
"""Largest float least-norm correction for which the exact kernel projection is attempted."""
CLOSURE_CORRECTION = 1.0
"""The same bound for a rational closure: its face is smaller than the solver's (seen: a 2 x 2 block with
eigenvalue 0.79 that the closure makes 0), so the move is an eigenvalue, not a rounding; the LDL' decides."""


@dataclass(frozen=True)
class Face:
    """A guess of the face an exact Gram must lie on: zeroed decision indices and, per block, kernel vectors."""

    fixed: frozenset[int]
    vectors: tuple[tuple[dict[int, Fraction], ...], ...]  # per program block
    correction: float  # KERNEL_CORRECTION or CLOSURE_CORRECTION
    how: str
    notes: tuple[str, ...] = ()

    def key(self) -> tuple:
        return tuple(tuple(tuple(sorted(v.items())) for v in block) for block in self.vectors)


def faces(prog, z_float: np.ndarray):
    """The faces tried in order, each once: rational kernels (KERNEL_TOLERANCES), then rational closures
    (KERNEL_TOLERANCES x CLOSURE_SCALES). Rows with a diagonal <= 1e-7 are zeroed first."""
    fixed, notes = _zero_rows(prog, z_float, 1e-7)
    keeps = []
    for block in prog._blocks:
        index = _upper_indices(block)
        keeps.append([i for i in range(block.size) if index[(i, i)] not in fixed])
    attempts = [(lambda q, keep, t=t: kernel_vectors(q, keep, t), KERNEL_CORRECTION,
                 f"the numerical kernel (eigenvalues <= {t:g})") for t in KERNEL_TOLERANCES]
    closures: dict[tuple, list] = {}  # (block, kernel dimension, weight) -> closure: one LLL per kernel and weight

    def closure(q, keep, t, s):
        key = (id(q), _numerical_kernel(q, keep, t)[2].shape[1], s)
        if key not in closures:
            closures[key] = closure_vectors(q, keep, t, s)
        return closures[key]

    attempts += [(lambda q, keep, t=t, s=s: closure(q, keep, t, s), CLOSURE_CORRECTION,
                  f"the rational closure of the numerical kernel (eigenvalues <= {t:g}, LLL weight {s:g})")
                 for t in KERNEL_TOLERANCES for s in CLOSURE_SCALES]
    if sum(ident.expr.exponents.shape[0] for ident in prog._identities) > KERNEL_ROWS:
        return  # project_on_face would refuse every face: spare the eigen-solves and the LLL
    matrices = [block.matrix(z_float) for block in prog._blocks]
    seen = set()
    for find, correction, how in attempts:
        vectors = tuple(tuple(find(q, keep)) for q, keep in zip(matrices, keeps))
        face = Face(frozenset(fixed), vectors, correction, how, tuple(notes))
        if not any(vectors) or face.key() in seen:
            continue
        seen.add(face.key())
        yield face


def _upper_indices(block) -> dict[tuple[int, int], int]:
    """(i, j) -> decision index of the block's entry (both orders)."""
    index, k = {}, block.offset
    for i in range(block.size):
        for j in range(i, block.size):
            index[(i, j)] = index[(j, i)] = k
            k += 1
    return index


def project_on_face(prog, z_float, theta, bits, face: Face):
    """Round z, then one exact least-norm correction of every non-zeroed decision value so that the
    identities and Q v = 0 for each kernel vector v of ``face`` hold exactly; (section, "") or (None, why).
    For small programs only (KERNEL_ROWS): the correction moves all Gram entries at once."""
    z = [round_rational(v, bits) for v in z_float[: prog.kinds.size]]
    th = [Fraction(1)] + [Fraction(float(t)) for t in theta]
    fixed = face.fixed
    for k in fixed:
        z[k] = Fraction(0)
    notes = list(face.notes)
    rows = []  # ({moving var: coefficient}, constant, {var: coefficient}); constant and lin empty for a kernel row
    for ident in prog._identities:
        constant, linear = _rows_of(ident.expr, z, th)
        rows += [({k: a for k, a in lin.items() if k not in fixed}, c, lin) for c, lin in zip(constant, linear)]
    for block, vectors in zip(prog._blocks, face.vectors):
        index = _upper_indices(block)
        keep = [i for i in range(block.size) if index[(i, i)] not in fixed]
        for v in vectors:
            rows += [({index[(i, j)]: a for j, a in v.items()}, Fraction(0), {}) for i in keep]
        if vectors:
            notes.append(f"{block.name}: Q v = 0 on {len(vectors)} kernel direction(s) "
                         f"{[[str(v.get(i, 0)) for i in range(block.size)] for v in vectors]}")
    if len(rows) > KERNEL_ROWS:
        return None, f"{len(rows)} rows: too large for the exact kernel projection"

    def residual(moving, constant, lin):
        return constant + sum((a * z[k] for k, a in (lin or moving).items()), Fraction(0))

    system, rhs = [], []
    for moving, c, lin in rows:
        r = residual(moving, c, lin)
        if not moving:
            if r != 0:
                return None, "a monomial with a nonzero residual has no decision value left to absorb it"
            continue
        system.append(moving)
        rhs.append(-r)
    if any(rhs) and not _small_float_correction(system, rhs, face.correction):
        return None, "the least-norm correction (in floating point) is not small: the numerical kernel is not the face"
    dz = _solve_least_norm(system, rhs) if any(rhs) else {}
    if dz is None:
        return None, "the identities and the kernel constraints are inconsistent in exact arithmetic"
    for k, d in dz.items():
        z[k] += d
    if any(residual(*row) != 0 for row in rows):
        return None, "an identity or a kernel constraint does not hold after projection"
    for k in np.flatnonzero(prog.kinds == KIND_NONNEG).tolist():
        if z[k] < 0:
            return None, f"the nonnegative scalar z{k} is {float(z[k]):.3g} < 0 after projection"
    grams = []
    for block in prog._blocks:
        q = _block_matrix(block, z)
        ok, why = psd_by_ldl(q)
        if not ok:
            return None, f"Gram {block.name}: not PSD in exact arithmetic ({why})"
        grams.append({"name": block.name, "basis": block.basis.tolist(),
                      "gram": [[fraction_text(v) for v in row] for row in q]})
    return _section(prog, z, th, grams, notes, bits) | {"_z": [float(v) for v in z]}, ""


def _small_float_correction(system: list[dict[int, Fraction]], rhs: list[Fraction], limit: float) -> bool:
    """The least-norm correction, solved first in floating point, moves no value by more than ``limit``:
    a true face of a near-feasible solution needs only a rounding-sized move, while a numerical kernel that
    is not the face needs large ones (seen: successes move values by ~1e-4, failures by 2e-3 to 1e4) that
    the exact solve would find only after seconds of Fraction arithmetic, to be refused at the PSD or sign
    test anyway. A skip only forgoes an exact proof, never makes one."""
    columns = sorted({k for row in system for k in row})
    where = {k: j for j, k in enumerate(columns)}
    A = np.zeros((len(system), len(columns)))
    for i, row in enumerate(system):
        for k, a in row.items():
            A[i, where[k]] = float(a)
    dz = np.linalg.lstsq(A, np.array([float(r) for r in rhs]), rcond=None)[0]
    return bool(np.all(np.isfinite(dz))) and float(np.max(np.abs(dz), initial=0.0)) <= limit
