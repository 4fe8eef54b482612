"""The zero-dynamics search under the problem's ``[synthesis]`` settings: degrees tried, cone, time budget.

``Search`` carries the validated settings (certify.model.synthesis_settings) with the clock of one
problem's search: each SOS solve gets at most the time left (and at most ``SOLVE_LIMIT``), the degree
escalation stops once the budget is spent, and ``tried`` records what was attempted for the reason.
"""

from __future__ import annotations

import time

from certify.model.synthesis_settings import AUTO_KAPPA_ALTERNATIONS, SynthesisSettings

SOLVE_LIMIT = 60.0
MIN_SOLVE = 1.0


class Search:
    """One problem's search budget and settings (module docstring)."""

    def __init__(self, settings: SynthesisSettings | None = None) -> None:
        self.settings = settings or SynthesisSettings()
        self.started = time.monotonic()
        self.tried: list[str] = []

    @property
    def v_degrees(self) -> tuple[int, ...]:
        return self.settings.v_degrees

    @property
    def cone(self) -> str:
        return self.settings.cone

    @property
    def alternations(self) -> int:
        return self.settings.alternations

    @property
    def kappa_rounds(self) -> int:
        """The V <-> kappa rounds to run when the alternation runs (automatic: ``AUTO_KAPPA_ALTERNATIONS``)."""
        rounds = self.settings.kappa_alternations
        return AUTO_KAPPA_ALTERNATIONS if rounds is None else rounds

    @property
    def kappa_automatic(self) -> bool:
        """Whether ``kappa_alternations`` was left unset: the alternation runs only when the first region misses
        eta(x0) (certify.synthesis.kappa_alternation.escalated_feedback)."""
        return self.settings.kappa_alternations is None

    @property
    def multiplier_degree(self) -> int | None:
        return self.settings.multiplier_degree

    def left(self) -> float:
        return self.settings.time_budget - (time.monotonic() - self.started)

    def spent(self) -> bool:
        return self.left() <= 0

    def time_limit(self) -> float:
        """The time limit of the next SOS solve."""
        return max(MIN_SOLVE, min(SOLVE_LIMIT, self.left()))

    def degrees(self, what: str):
        """The V degrees to try for ``what``, in order, until the budget is spent (recorded in ``tried``)."""
        for degree in self.v_degrees:
            if self.spent():
                self.tried.append(f"{what}: stopped before degree {degree}, time budget "
                                  f"{self.settings.time_budget:g} s spent")
                return
            self.tried.append(f"{what}: V of degree {degree}")
            yield degree

    def summary(self) -> str:
        return f"settings: {self.settings.describe()}; tried: " + (", ".join(self.tried) if self.tried else "nothing")
