"""certify: is a CBF safety filter safe for the whole state?

The public Python API (see docs/python-api.md)::

    import certify as cf
    p = cf.load_problem("problems/cartpole-drag.toml")
    nf = cf.normal_form(p)          # also cf.analyze(p)
    zd = cf.zero_dynamics(nf)
    cert = cf.certify(p)            # Certificate (synthesis + validation)
    sim = cf.simulate(p, "filter", t_final=5.0)
    g = cf.gamma_min(p, cert)       # GammaResult: smallest certified gamma, bracket, theorem bound
"""

from certify.errors import AnalysisError, CertifyError, ProblemError, SolverError
from certify.analysis.normal_form import NormalForm, normal_form
from certify.model.problem import Problem, load_problem, make_problem
from certify.analysis.zero_dynamics import ZeroDynamics, zero_dynamics

from certify.version import __version__  # noqa: E402,F401
import certify.report  # noqa: E402,F401  (attaches the notebook presentation of NormalForm and Certificate)

analyze = normal_form
"""Alias: ``cf.analyze(problem)`` derives the normal form."""

from certify.api import (  # noqa: E402
    Simulation, certify, check, gamma_min, grid, has_gamma_stage, render_report, run, run_sweep, simulate,
)

__all__ = [
    "AnalysisError", "CertifyError", "NormalForm", "Problem", "ProblemError", "SolverError", "ZeroDynamics",
    "__version__", "analyze", "load_problem", "make_problem", "normal_form", "zero_dynamics",
    "Simulation", "certify", "check", "gamma_min", "grid", "has_gamma_stage", "render_report", "run", "run_sweep", "simulate",
]
