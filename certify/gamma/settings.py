"""Tunables of the gamma stage: time limits, Gram margin, S-procedure grids, the gammas checked, step outcomes."""

from __future__ import annotations

from collections.abc import Callable

Progress = Callable[[str], None]


TIME_LIMIT = 30.0


REFINEMENT_STEPS = 8
"""Bisection steps that refine a gamma_min bracket once it is found (a count, not a time, so that a rerun gives the
same gamma_min on any machine and under any load; 8 geometric halvings take a factor-2 bracket below 0.3 %)."""


GRAM_MARGIN = 1e-7


TAU2_GRID = (0.3, 0.5, 1.0, 0.2, 0.1, 2.0, 5.0, 0.03, 10.0, 0.01)


SATURATED_DECAY_FRACTION = 0.01


"""saturated kappa: lambda = this fraction of min(zero-dynamics decay, gamma) (other kinds: 0.05). Any lambda > 0
gives exponential convergence on the region; a small one leaves the S-procedure room (issue 15 item 6: 0.05 -> 0.01
moved r2-complex-pair-spread's certified gamma_min 8.26 -> 8.0)."""


BAND_GRID = (0.18, 0.1, 0.32, 0.56, 0.056, 1.0, 3.0, 30.0)


"""saturated kappa: the band {h <= H} around the region, H = f |h(0)| for f in this grid (h the saturated
half-space's function, h(0) < 0 at the unsaturated equilibrium); see ``certify.gamma.composite._band``."""


OUTER_GRID = (2.0, 1.25, 5.0)


"""polynomial kappa: outer ellipsoids B = {z'M z <= c} tried, M the linearisation's Lyapunov shape normalised to the
target (x0 on its unit level, or the zero-dynamics target inside its unit level)."""


ZD_TARGET_FRACTION = 0.25


"""polynomial kappa, x0 not certifiable: the region must contain {w = 0, V(e) <= f rho_V} with this f."""


X0_DOUBLINGS = 4


FIXED_INPUT_FACTORS = (0.125, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0)


"""gammas (times the problem's gamma_min) at which a fixed-input composite certificate is checked."""


TIGHT_OPTIONS = {"max_iter": 400, "tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}


CERTIFIED, NOT_CERTIFIED, UNKNOWN = "certified", "not certified", "unknown"


POLYNOMIAL_KINDS = ("polynomial", "user", "saturated-polynomial")
"""kinds whose composite is the outer-ellipsoid SOS program (saturated-polynomial: kappa = max(0, p), two pieces)."""
