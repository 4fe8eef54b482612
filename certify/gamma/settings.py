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


PRODUCT_GRID = (0.59, 0.55, 0.66, 0.78, 0.53, 1.0, 2.0, 15.5)


"""saturated kappa: the S-lemma multiplier c of the affine L >= 0 on {W <= 1} whose product with the saturated
half-space joins its S-procedure (``certify.gamma.composite._halfspace_product``; c W would be bilinear, so c is
swept times the tau2 grid). Measured on the tight suite (tests/gamma/test_gamma_tight.py): a single c = 0.5 loses
1-2 % of gamma_min on linear-complex-pair and r3-complex-pair-fast; on r2-complex-pair-spread every c halved or
doubled moves gamma_min by < 0.1 %."""


OUTER_GRID = (2.0, 1.25, 5.0)


"""polynomial kappa: outer ellipsoids B = {z'M z <= c} tried, M the linearisation's Lyapunov shape normalised to the
target (x0 on its unit level, or the zero-dynamics target inside its unit level)."""


KAPPA_SHAPE_FRACTIONS = (0.9, 0.5)


"""polynomial kappa >= 0 on a region only, x0 target: the kappa-shaped outer ellipsoids B tried, as fractions of the
largest scale on which kappa >= 0 holds (``certify.gamma.composite._kappa_outer_shapes``; a scale below 1 is
raised to 1, x0's level)."""


ZD_TARGET_FRACTION = 0.25


"""polynomial kappa, x0 not certifiable: the region must contain {w = 0, V(e) <= f rho_V} with this f."""


X0_DOUBLINGS = 4


FIXED_INPUT_FACTORS = (0.125, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0)


"""gammas (times the problem's gamma_min) at which a fixed-input composite certificate is checked."""


TIGHT_OPTIONS = {"max_iter": 400, "tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}


CERTIFIED, NOT_CERTIFIED, UNKNOWN = "certified", "not certified", "unknown"


POLYNOMIAL_KINDS = ("polynomial", "user", "saturated-polynomial")
"""kinds whose composite is the outer-ellipsoid SOS program (saturated-polynomial: kappa = max(0, p), two pieces)."""
