"""A program family: one SOS program structure solved for a sequence of parameter values.

A bisection over a level or a rate, or an alternation step, solves the same program with new data
many times. ``SOSProgram`` already assembles its conic form once per structure and a re-solve only
applies the parameters (``[1, theta] @ a_data``); a :class:`ProgramFamily` adds what a solver can
reuse across the sequence:

* **SCS**: every solve after the first starts from the family's last SCS solution (x, y, s: a warm
  start), and when no parameter enters the constraint matrix (only b and c change) SCS's factorisation
  of A is kept (``update(b, c)``, :func:`certify.sos.backends._scs_solver`);
* **Clarabel, CVXOPT, SDPA**: no warm start (an interior-point method needs a strictly interior start,
  which the last optimum on the boundary of the cone is not); the gain is the structure built once.

Every solve is an ordinary ``SOSProgram.solve`` (same portfolio, same verification: a warm start only
changes where SCS starts, never what is accepted). ``timings()`` reports first solve and re-solve wall
and solver times. Nothing here knows what the parameters mean.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

__all__ = ["ProgramFamily", "FamilySolve"]


@dataclass(frozen=True)
class FamilySolve:
    """One solve of the family: the parameter values, the outcome and what it cost."""

    values: dict
    status: str
    solver: str
    objective: float | None
    wall: float  # seconds, set_parameters + solve (post-processing and verification included)
    solver_time: float
    warm: bool  # SCS started from the previous solution


@dataclass
class ProgramFamily:
    """``prog`` solved for many parameter values (see the module docstring).

    >>> fam = ProgramFamily(prog, solver="auto", time_limit=60)
    >>> r = fam.solve(gamma=0.5)          # the first solve assembles
    >>> r = fam.solve(gamma=0.7)          # re-solve: parameters applied, SCS warm-started
    >>> fam.timings()["resolve_over_first"]
    """

    prog: object
    solver: str = "auto"
    time_limit: float = 60.0
    warm_start: bool = True
    options: dict = field(default_factory=dict)
    history: list[FamilySolve] = field(default_factory=list)

    @classmethod
    def attach(cls, prog, **settings) -> ProgramFamily:
        """A family that every later ``prog.solve(...)`` belongs to, whoever makes the call.

        For code that already re-solves one parameterised program through ``prog.solve`` (a bisection
        that passes its own time limit and solver options per call): each such solve is recorded in
        ``history`` and starts SCS warm, exactly as :meth:`solve` would. ``settings`` are the dataclass
        fields (``warm_start``; ``solver``, ``time_limit``, ``options`` only matter for :meth:`solve`).
        """
        family = cls(prog, **settings)
        prog.family = family
        return family

    @classmethod
    def of(cls, prog, **settings) -> ProgramFamily:
        """The family ``prog`` is attached to, attaching a new one (:meth:`attach`) the first time."""
        family = getattr(prog, "family", None)
        return family if family is not None else cls.attach(prog, **settings)

    def solve(self, **values):
        """Set the parameters ``values`` (names of ``prog.parameter``) and solve; returns the SOSResult."""
        t0 = time.perf_counter()
        if values:
            self.prog.set_parameters(**values)
        attached = getattr(self.prog, "family", None) is self
        warm = False if attached else self.before_solve(self.prog._compiled)
        result = self.prog.solve(time_limit=self.time_limit, solver=self.solver, **self.options)
        if not attached:  # an attached program records its solves itself (SOSProgram.solve)
            self.record(result, t0, warm)
        return result

    def before_solve(self, comp) -> bool:
        """Mark the compiled program ``comp`` (or None) warm-startable; True when SCS will start warm."""
        if comp is None or comp.version != self.prog._version:
            return False
        comp.warm_start = self.warm_start
        return bool(self.warm_start and "scs_last" in comp.cache)

    def record(self, result, t0: float, warm: bool) -> None:
        """Append one solve (started at ``t0``, perf_counter seconds) to ``history``."""
        comp = self.prog._compiled
        if comp is not None:
            comp.warm_start = self.warm_start  # the first solve compiled it: later ones start warm
        choice = result.solver_choice
        used = choice.solver if choice is not None else self.solver
        values = {k: v for k, v in self.prog.parameter_values.items()}
        self.history.append(FamilySolve(values, result.status, used, result.objective,
                                        time.perf_counter() - t0, result.solve_time, warm and used == "scs"))

    def timings(self) -> dict:
        """First solve and re-solves: wall and solver seconds, and re-solve wall / first wall."""
        if not self.history:
            return {}
        first, rest = self.history[0], self.history[1:]
        out = {"first_wall": first.wall, "first_solver": first.solver_time, "solves": len(self.history)}
        if rest:
            out["resolve_wall"] = sum(h.wall for h in rest) / len(rest)
            out["resolve_solver"] = sum(h.solver_time for h in rest) / len(rest)
            out["resolve_over_first"] = out["resolve_wall"] / max(first.wall, 1e-12)
            out["warm"] = sum(h.warm for h in rest)
        return out
