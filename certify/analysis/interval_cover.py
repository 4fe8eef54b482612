"""A subdivision proof that f >= 0 on a set {g_1 >= 0, .., g_k >= 0} within a box, by interval enclosures.

The box is bisected recursively; a cell is a leaf when an enclosure proves it needs nothing more:
``O`` (outside: some g_i < 0 on the whole cell, upper end of its enclosure < 0) or ``F`` (f >= 0 on
the whole cell, lower end of its enclosure >= 0). ``S`` splits the cell in two halves. The proof is
the pre-order string of these letters: the leaves cover the box exactly by construction, so a
walker that re-derives every cell from the string and re-evaluates each leaf's enclosure re-proves
the claim (``walk``, used by the search and by certify check alike, needs only the expressions).

Cells are dyadic: coordinate j of a cell is lo_j + (hi_j - lo_j) [k / 2^d, (k + 1) / 2^d], enclosed from
the exact lo_j, hi_j (which may be pi/3). A cell is split along the coordinate with the fewest
bisections so far (the first on a tie), so every coordinate is halved in turn.
"""

from __future__ import annotations

from collections.abc import Sequence

import sympy
from mpmath import iv

from certify.analysis.interval_eval import enclosure, number

MAX_LEAVES = 40000
"""The search gives up (no proof) beyond this many leaves."""
MAX_DEPTH = 40
"""... or beyond this many bisections of one cell."""


class _Cells:
    """The root box and the two enclosures used at every cell."""

    def __init__(self, f: sympy.Expr, outside: Sequence[sympy.Expr], variables, box) -> None:
        self.f = enclosure(f, variables)
        self.g = [enclosure(g, variables) for g in outside]
        self.lo = [number(lo) for lo, _ in box]
        self.width = [number(hi) - number(lo) for lo, hi in box]

    def intervals(self, cell) -> list:
        """The cell ((k_j, d_j) per coordinate) as one enclosing interval per coordinate."""
        out = []
        for lo, width, (k, d) in zip(self.lo, self.width, cell):
            scale = iv.mpf(2) ** (-d)
            out.append(lo + width * (iv.mpf(k) * scale + iv.mpf([0, 1]) * scale))
        return out

    def proves(self, cell, letter: str) -> bool:
        """Whether the enclosures prove the leaf ``letter`` on the cell (an enclosure that fails: no)."""
        box = self.intervals(cell)
        try:
            if letter == "O":
                return any(g(*box).b < 0 for g in self.g)
            return letter == "F" and self.f(*box).a >= 0
        except ZeroDivisionError:
            return False

    def label(self, cell) -> str | None:
        """``O`` / ``F`` if the enclosures prove the cell a leaf, else None."""
        return next((letter for letter in "OF" if self.proves(cell, letter)), None)


def _halves(cell):
    """The two halves of a cell, split along the coordinate bisected least often."""
    j = min(range(len(cell)), key=lambda i: (cell[i][1], i))
    k, d = cell[j]
    left, right = list(cell), list(cell)
    left[j], right[j] = (2 * k, d + 1), (2 * k + 1, d + 1)
    return tuple(left), tuple(right)


def search(f, outside, variables, box) -> str | None:
    """The pre-order proof string that f >= 0 on {outside >= 0} within ``box``, or None (not found)."""
    cells = _Cells(f, outside, variables, box)
    out: list[str] = []
    leaves = 0
    stack = [tuple((0, 0) for _ in box)]
    while stack:
        cell = stack.pop()
        label = cells.label(cell)
        if label is not None:
            out.append(label)
            leaves += 1
            if leaves > MAX_LEAVES:
                return None
            continue
        if max(d for _, d in cell) >= MAX_DEPTH:
            return None
        out.append("S")
        left, right = _halves(cell)
        stack.extend([right, left])  # left first: pre-order
    return "".join(out)


def walk(proof: str, f, outside, variables, box) -> tuple[bool, int, str]:
    """Re-prove a proof string: (passed, leaves, what failed). Every leaf is re-evaluated."""
    cells = _Cells(f, outside, variables, box)
    stack = [tuple((0, 0) for _ in box)]
    leaves = 0
    for position, letter in enumerate(proof):
        if not stack:
            return False, leaves, f"letters after the last cell (position {position})"
        cell = stack.pop()
        if letter == "S":
            left, right = _halves(cell)
            stack.extend([right, left])
            continue
        if letter not in "OF":
            return False, leaves, f"unknown letter {letter!r} at {position}"
        leaves += 1
        if not cells.proves(cell, letter):
            box_text = ", ".join(f"[{float(v.a):.6g}, {float(v.b):.6g}]" for v in cells.intervals(cell))
            return False, leaves, f"leaf {leaves} ({letter}) is not proved on the cell {box_text}"
    if stack:
        return False, leaves, f"{len(stack)} cell(s) left without a leaf"
    return True, leaves, ""
