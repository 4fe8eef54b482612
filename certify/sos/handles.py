"""Handles of an SOS program's decision variables: the kinds of entries of z and the Gram blocks.

Shared by the program (which creates them) and the result (which reads solved values through them),
so neither imports the other.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .basis import triu
from .polynomial import Polynomial

# Kinds of decision variables (entries of the decision vector z).
KIND_SCALAR, KIND_NONNEG, KIND_FREE, KIND_GRAM_MULT, KIND_GRAM_ABS = range(5)


@dataclass(frozen=True, eq=False)
class GramBlock:
    """One Gram matrix Q (N x N, symmetric) over a basis (shape (N, n)).

    Its N(N+1)/2 upper-triangle entries (row-major, i <= j) are decision variables
    ``z[offset : offset + N(N+1)/2]``; the cone ("sos": Q - margin*I PSD, "sdsos": scaled
    diagonally dominant, "dsos": diagonally dominant) applies to Q - margin*I.
    ``role`` is "absorbing" for the Gram matrix of an ``add_sos``/``add_nonneg_on`` identity
    (verification absorbs that identity's residual into it) and "multiplier" otherwise.
    """

    index: int
    name: str
    basis: np.ndarray
    cone: str
    offset: int
    margin: float
    role: str

    @property
    def size(self) -> int:
        return int(self.basis.shape[0])

    @property
    def nentries(self) -> int:
        return self.size * (self.size + 1) // 2

    def matrix(self, z: np.ndarray) -> np.ndarray:
        """Symmetric Gram matrix (N, N) from the decision vector z (shape (D,))."""
        n = self.size
        q = np.zeros((n, n))
        i, j = triu(n)
        q[i, j] = z[self.offset : self.offset + self.nentries]
        q[j, i] = q[i, j]
        return q


@dataclass(frozen=True, eq=False)
class GramHandle:
    """Handle of a Gram-represented polynomial s = sum_b m_b' Q_b m_b (one block per parity class)."""

    name: str
    blocks: tuple[GramBlock, ...]
    poly: Polynomial
    dense_sizes: tuple[int, ...] = ()  # block sizes before term sparsity split them (empty: not split)

    def matrices(self, result) -> list[np.ndarray]:
        """Numeric Gram matrices (each (N_b, N_b)) in a solved result."""
        return result.gram(self)

    @property
    def bases(self) -> list[np.ndarray]:
        return [b.basis for b in self.blocks]


