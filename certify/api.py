"""The notebook- and script-friendly Python API (re-exported by ``import certify as cf``)::

    import certify as cf
    p = cf.load_problem("problems/linear-siso-minphase.toml")   # or cf.make_problem(...)
    nf = cf.analyze(p)                     # NormalForm: shows as LaTeX/Markdown in Jupyter
    cert = cf.certify(p)                   # Certificate (synthesis + closed-loop validation)
    sim = cf.simulate(p, "filter", t_final=5.0)
    cf.render_report(p, cert)              # the report of `certify report`, rendered inline
    sw = cf.run_sweep(p, {"a": cf.grid(-2, 2, 9)})
    g = cf.gamma_min(p, cert)              # when the gamma stage (certify/gamma/search.py) is installed

(``cf.simulate`` is the function below, not the ``certify.validation.simulate`` module: import
``from certify.validation.simulate import ...`` for the module's other names.)

Every function here is a thin wrapper over the pipeline modules; none prints. Long work takes a
``progress`` callback (``progress(message: str)``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

from certify.validation.simulate import SimulationResult
from certify.validation.simulate import simulate as _simulate

if TYPE_CHECKING:  # the pipeline imports cvxpy: loaded on first use, not by `import certify`
    from certify.model.certificate import Certificate
    from certify.pipeline.run import RunOutcome
    from certify.model.problem import Problem
    from certify.report.document import Report
    from certify.pipeline.sweep import SweepResult

Progress = Callable[[str], None]


def run(problem: Problem, *, validation: bool = True, progress: Progress | None = None) -> RunOutcome:
    """The whole pipeline (normal form, certificate, validation): what ``certify run`` does for one problem."""
    from certify.pipeline.run import run_problem

    return run_problem(problem, validation=validation, progress=progress)


def certify(problem: Problem, *, validation: bool = True, progress: Progress | None = None) -> Certificate:
    """Certify one problem and return its ``Certificate`` (synthesis, re-verification, closed-loop validation).

    ``validation=False`` skips the closed-loop simulations (seconds faster; ``Certificate.validation`` is None).
    """
    from certify.pipeline.run import run_problem

    return run_problem(problem, validation=validation, progress=progress).certificate


@dataclass(frozen=True, eq=False)
class Simulation(SimulationResult):
    """A ``SimulationResult`` that summarises itself in Jupyter and plots itself."""

    def _repr_markdown_(self) -> str:
        def fmt(values) -> str:
            return "[" + ", ".join(f"{v:.4g}" for v in values) + "]"

        rows = [("controller", f"{self.controller}: {self.description}"),
                ("gamma", fmt(self.gamma)), ("t", f"0 .. {self.t_final:g} s (dt = {self.dt:g} s)"),
                ("x0", fmt(self.x0)), ("final state", fmt(self.final_state) + f" ({', '.join(self.states)})"),
                ("min h", f"{self.min_h:.4g} ({'safe' if self.safe else 'SAFETY VIOLATED'})"),
                ("max abs eta", fmt(self.max_abs_eta) + f" (eta = {', '.join(self.eta_expressions)})"),
                ("bounded", f"{'yes' if self.bounded else 'NO'} ({self.bounded_reason})"),
                ("converged", "yes" if self.converged else "no"),
                ("events", "; ".join(self.events) or "none")]
        body = "\n".join(f"| {k} | {str(v).replace('|', '&#124;')} |" for k, v in rows)
        return f"**Simulation of {self.problem}**\n\n| | |\n|---|---|\n{body}\n"

    def plot(self, path: str | Path | None = None, *, title: str = "", others: Sequence[SimulationResult] = (),
             labels: Sequence[str] | None = None) -> Path:
        """Write a PNG of this run (and ``others`` of the same problem) and return its path.

        Default path: ``<problem>-<controller>.png`` in the current folder (certify writes nowhere else
        unasked). In Jupyter show it with ``IPython.display.Image(sim.plot())``.
        """
        from certify.report.figures import plot_comparison

        runs = [self, *others]
        names = list(labels) if labels is not None else [f"{r.controller}, gamma = {min(r.gamma):g}" for r in runs]
        target = Path(path) if path is not None else Path(f"{self.problem}-{self.controller}.png")
        return plot_comparison(runs, names, target, title or f"{self.problem}: {self.description}")


def simulate(problem: Problem, controller: str = "filter", **options: Any) -> Simulation:
    """Closed-loop simulation (``certify.validation.simulate.simulate``; same options: gamma, x0, t_final, dt, kappa,
    method, progress, ...). Returns a ``Simulation`` (a ``SimulationResult`` with Jupyter display and ``plot``)."""
    result = _simulate(problem, controller, **options)
    return Simulation(**{f.name: getattr(result, f.name) for f in fields(result) if f.init})


def render_report(problem: Problem | RunOutcome, certificate: Certificate | None = None, *,
                  figures_dir: str | Path | None = None) -> Report:
    """The report of ``certify report`` as an object (``.markdown``, ``.html``, ``.write(folder)``).

    Give a ``RunOutcome`` (from ``cf.run``), or a problem and its certificate (then the normal form is
    recomputed). Figures: the PNG files in ``figures_dir`` (default: none).
    """
    from certify.analysis.normal_form import normal_form
    from certify.pipeline.run import RunOutcome
    from certify.report.document import build_report, figures_in

    if isinstance(problem, RunOutcome):
        outcome = problem
    else:
        if certificate is None:
            raise TypeError("render_report(problem, certificate): give the certificate, or a RunOutcome from cf.run")
        outcome = RunOutcome(problem, normal_form(problem), certificate)
    figures = figures_in(figures_dir) if figures_dir is not None else []
    return build_report(outcome.problem, outcome.normal_form, outcome.certificate, figures, figures_dir)


def grid(start: float, stop: float, count: int) -> list[float]:
    """``count`` evenly spaced values from start to stop inclusive, rounded to the grid's precision (what
    ``--param a=START:STOP:COUNT`` means)."""
    from certify.pipeline.sweep import grid_values

    return grid_values(float(start), float(stop), int(count))


def run_sweep(problem: Problem, grid: Mapping[str, Sequence[float]], **options: Any) -> SweepResult:
    """Parameter sweep (``certify.pipeline.sweep.run_sweep``): the verdict (and gamma_min) over a grid; returns a SweepResult."""
    from certify.pipeline.sweep import run_sweep

    return run_sweep(problem, grid, **options)


def gamma_min(problem: Problem, certificate: Certificate | None = None, *, progress: Progress | None = None,
              **options: Any):
    """The smallest certified CBF rate for ``problem`` (a ``certify.gamma.search.GammaResult``).

    ``certificate`` defaults to a fresh zero-dynamics certificate (without validation); ``options``
    go to ``certify.gamma.search.find_gamma_min`` (``profile``, ``tol``, ...).
    """
    from certify.gamma.search import find_gamma_min
    from certify.analysis.normal_form import normal_form
    from certify.synthesis.verdict import certify_problem

    nf = normal_form(problem)
    certificate = certificate or certify_problem(problem, nf=nf, progress=progress)
    return find_gamma_min(nf, certificate, progress=progress, **options)


def check(certificate: Certificate | dict | str | Path):
    """Re-prove a certificate from its content alone, as ``certify check`` does (a ``CheckReport``).

    ``certificate``: a ``Certificate``, its JSON data, or the path of a certificate file.
    ``report.passed``, ``report.checks`` (name, ok, detail), ``report.failures()``.
    """
    from certify.certificate.check import check_certificate
    from certify.certificate.io import load_certificate
    from certify.model.certificate import Certificate as _Certificate

    if isinstance(certificate, _Certificate):
        data = certificate.to_json()
    elif isinstance(certificate, dict):
        data = certificate
    else:
        data = load_certificate(certificate)
    return check_certificate(data)


def has_gamma_stage() -> bool:
    """Whether ``certify.gamma.search`` (the gamma_min stage) is available."""
    import importlib.util

    return importlib.util.find_spec("certify.gamma.search") is not None


__all__ = ["Simulation", "certify", "check", "gamma_min", "grid", "has_gamma_stage", "render_report", "run", "run_sweep",
           "simulate"]
