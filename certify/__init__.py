"""certify: is a CBF safety filter safe for the whole state?

The public Python API (see docs/python-api.md)::

    import certify as cf
    p = cf.load_problem("problems/cartpole-drag.toml")
    nf = cf.normal_form(p)          # also cf.analyze(p)
    zd = cf.zero_dynamics(nf)
    cert = cf.certify(p)            # Certificate (synthesis + validation)
    sim = cf.simulate(p, "filter", t_final=5.0)
    g = cf.gamma_min(p, cert)       # when certify/gamma.py is installed
"""

from certify.errors import AnalysisError, CertifyError, ProblemError, SolverError
from certify.normal_form import NormalForm, normal_form
from certify.problem import Problem, load_problem, make_problem
from certify.zero_dynamics import ZeroDynamics, zero_dynamics

__version__ = "0.1.0"

analyze = normal_form
"""Alias: ``cf.analyze(problem)`` derives the normal form."""

from certify.api import Simulation, certify, grid, has_gamma_stage, render_report, run, run_sweep, simulate  # noqa: E402

__all__ = [
    "AnalysisError", "CertifyError", "NormalForm", "Problem", "ProblemError", "SolverError", "ZeroDynamics",
    "__version__", "analyze", "load_problem", "make_problem", "normal_form", "zero_dynamics",
    "Simulation", "certify", "grid", "has_gamma_stage", "render_report", "run", "run_sweep", "simulate",
]


def __getattr__(name: str):
    """``cf.gamma_min``: the gamma stage's function, imported on first use when certify/gamma.py exists."""
    if name == "gamma_min":
        import importlib

        try:
            stage = importlib.import_module("certify.gamma")
        except ModuleNotFoundError as error:
            if error.name != "certify.gamma":
                raise
            stage = None
        function = getattr(stage, "gamma_min", None)
        if function is None:
            raise AttributeError("certify.gamma_min needs the gamma stage (certify/gamma.py with a gamma_min "
                                 "function), which this version of certify does not have")
        return function
    raise AttributeError(f"module 'certify' has no attribute {name!r}")
