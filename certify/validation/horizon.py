"""A run still moving at the end of its horizon is re-run longer before it is called unbounded.

The drift test (certify.validation.simulate._boundedness, montecarlo._judge) compares max |x_i|
over the last two quarters of a finite run. A state converging slowly to a non-zero equilibrium
(|x_i| rising towards it) passes that test as "still drifting" just as a state drifting away
does: the horizon cannot tell them apart. So a run whose only fault is drift is re-run from the
same initial state over EXTENSIONS times the horizon (at most MAX_EXTENDED_STEPS control periods)
and judged again; a drift that persists over the longest horizon is reported with that horizon,
and it is the only outcome the callers treat as undecided rather than divergent (blow-up, leaving
the domain and a growing envelope are definite).
"""
from __future__ import annotations

DRIFT = "still drifting"
EXTENSIONS = (4, 16)
"""Horizons tried after t_final, as multiples of it."""
MAX_EXTENDED_STEPS = 200_000


def is_drift(reason: str | None) -> bool:
    """Whether a judgement's only fault is drift at the end of the horizon (undecided, not divergence)."""
    return bool(reason) and DRIFT in str(reason)


def extended_horizons(horizon: float, period: float) -> list[float]:
    """The longer horizons a drifting run is re-run over (within MAX_EXTENDED_STEPS periods)."""
    return [horizon * f for f in EXTENSIONS if horizon * f / period <= MAX_EXTENDED_STEPS]


def extended_note(horizon: float, final: float) -> str:
    return (f"still moving at t_final = {horizon:.4g}, so re-run over t = {final:.4g} before judging "
            "(certify.validation.horizon)")
