"""The pipeline as one call: problem -> normal form -> certificate -> validation.

``run_problem`` is what ``certify run`` does for each problem, and what the Python API's
``certify.certify`` returns; the CLI only prints.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any


from certify.model.certificate import Certificate
from certify.model.claims import full_state_claim
from certify.report.document import headline
from certify.report.verdict_line import filter_part, verdict_lines
from certify.analysis.normal_form import NormalForm, normal_form
from certify.model.problem import Problem
from certify.gamma.bounded import with_bounded_full_state
from certify.synthesis.bounded_minphase import with_bounded_zero_dynamics
from certify.synthesis.filter_feasibility import feasibility_section
from certify.synthesis.verdict import certify_problem


@dataclass(frozen=True)
class RunOutcome:
    problem: Problem
    normal_form: NormalForm
    certificate: Certificate
    runs: dict[str, Any] = field(default_factory=dict, compare=False)
    """The validation's simulations (SimulationResult by name, e.g. "filter_from_x0"), for the report's figures."""
    timings: dict[str, tuple[float, float]] = field(default_factory=dict, compare=False)
    """Seconds per stage of ``run_problem`` in pipeline order: (wall, CPU time of this process). On the shared
    2-core machine the CPU time is the load-independent measure."""

    def run_json(self, certificate_path: str | None) -> dict[str, Any]:
        """The ``run --json`` object of problem-format.md."""
        c = self.certificate
        gamma = c.gamma or {}
        data = c.to_json()  # serialised once: the claims, the headline and x0's membership all read it
        claims = data["claims"]
        full = full_state_claim(claims)
        cbf_line, filter_line = verdict_lines(data)
        filter_object = {k: v for k, v in filter_part(data).items() if k != "text"}
        return {"problem": c.problem, "verdict": c.verdict, "condition": c.condition, "reason": c.reason,
                "verdict_line": [cbf_line, filter_line], "filter": filter_object,
                "headline": headline(data, self.normal_form), "claims": claims,
                "method": c.method, "gamma_min": gamma.get("gamma_min"),
                "gamma_min_theorem": gamma.get("gamma_min_theorem"), "gamma_matters": gamma.get("gamma_matters"),
                "region": c.region, "full_state": None if full is None else {
                    "gamma": full["gamma"], "region": gamma.get("region") if full["region"].get("kind") != "global" else
                    {"kind": "global", "description": "all of x"}},
                "x0_in_region": x0_in_region(self.normal_form, c, claims), "certificate": certificate_path,
                "feasibility": (c.input_bounds or {}).get("verdict"),  # filter feasibility under [inputs] bounds
                "validation": c.validation}


def run_problem(problem: Problem, *, validation: bool = True, progress=None,
                gamma_time_budget: float | None = None) -> RunOutcome:
    """The pipeline on one problem. The gamma_min bracket is refined by a fixed number of bisection steps
    (certify.gamma.settings.REFINEMENT_STEPS), so reruns agree; ``gamma_time_budget`` (seconds) also caps
    that refinement by time, and only when the caller asks for it (``certify run --gamma-time-budget``)."""
    clock = StageClock()
    with clock("normal form"):
        nf = normal_form(problem)
    with clock("synthesis"):
        certificate = certify_problem(problem, nf=nf, progress=progress)
    with clock("input bounds"):
        section = with_bounded_zero_dynamics(feasibility_section(nf), nf, certificate)
        certificate = certificate.with_(input_bounds=section)
    with clock("gamma"):
        certificate = gamma_stage(certificate, nf, progress=progress, time_budget=gamma_time_budget)
    with clock("input bounds"):
        certificate = with_bounded_full_state(nf, certificate)  # the admissible gammas under [inputs] bounds
    runs: dict[str, Any] = {}
    if validation:
        from certify.validation.validate import validate

        with clock("validation"):
            certificate, summary = validate(certificate, nf, progress=progress, runs=runs)
            certificate = certificate.with_(validation=summary)
    if progress is not None:
        progress(f"{problem.name}: {clock.summary()}")
    return RunOutcome(problem, nf, certificate, runs, clock.timings)


class StageClock:
    """Wall and CPU seconds per named stage, summed when a name recurs (``with clock(name): ...``)."""

    def __init__(self) -> None:
        self.timings: dict[str, tuple[float, float]] = {}

    @contextlib.contextmanager
    def __call__(self, name: str) -> Iterator[None]:
        wall, cpu = time.perf_counter(), time.process_time()
        try:
            yield
        finally:
            before = self.timings.get(name, (0.0, 0.0))
            self.timings[name] = (before[0] + time.perf_counter() - wall, before[1] + time.process_time() - cpu)

    def summary(self) -> str:
        """'seconds per stage (CPU): normal form 4.10, synthesis 0.80, ...'."""
        return "seconds per stage (CPU): " + ", ".join(f"{name} {cpu:.2f}" for name, (_, cpu) in self.timings.items())


def gamma_stage(certificate: Certificate, nf: NormalForm, *, progress=None, **options) -> Certificate:
    """Fill ``Certificate.gamma`` with the smallest certified gamma_min (certify.gamma.search), when there is a kappa."""
    from certify.errors import CertifyError
    from certify.gamma.search import find_gamma_min, gamma_section

    if certificate.verdict != "certified" or not certificate.kappa:
        return certificate
    try:
        result = find_gamma_min(nf, certificate, progress=progress, **options)
    except CertifyError as error:
        return certificate.with_(gamma={"gamma_min": None, "gamma_min_theorem": None, "bracket": [None, None],
                                        "steps": [], "region": None, "x0_in_region": None,
                                        "reason": f"no composite certificate attempted: {error}"})
    return certificate.with_(gamma=gamma_section(result))


def x0_in_region(nf: NormalForm, certificate: Certificate, claims: list[dict] | None = None) -> bool | None:
    """Whether the problem's x0 lies in the certified FULL-STATE region (None: no x0 or no full-state claim).

    The region is the full-state claim's: all of x for a global linear cascade, else the composite
    certificate's {W <= rho} at its gamma (computed by the gamma stage, re-computed by ``certify check``).
    """
    claim = full_state_claim(certificate.claims if claims is None else claims)
    if nf.problem.x0 is None or claim is None:
        return None
    if claim["region"].get("kind") == "global" and claim["gamma"]["kind"] == "every":
        return True
    return (certificate.gamma or {}).get("x0_in_region")
