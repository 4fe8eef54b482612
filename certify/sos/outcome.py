"""The raw outcome of one solver call, shared by the lowering and the back ends."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class SolverOutcome:
    """Raw outcome of one solver call: cvxpy-style status, solver status text, timings, z (shape (D,))."""

    cvx_status: str
    solver_status: str
    z: np.ndarray | None
    objective: float | None
    solver_time: float
    compile_time: float
    assemble_time: float
    wall_time: float
    time_limit: float
    iterations: int | None
    error: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)


PROVED_SOLVERS = ("scs", "cvxopt", "sdpa")
"""Solvers whose float solution the portfolio turns into a proof when the float sound test fails: the
exact rounding of :mod:`certify.sos.exact`, then the margin re-solve (portfolio.PROOF_MARGINS)."""
