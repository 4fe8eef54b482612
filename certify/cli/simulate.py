"""`certify simulate FILE`: one closed-loop run, summary or JSON, optional figure."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from certify.cli.common import print_json
from certify.errors import ProblemError
from certify.validation.filters import CONTROLLERS


def add_parser(subparsers) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(
        "simulate", help="simulate the closed loop under a controller and report boundedness",
        description="Simulate xdot = f(x) + g(x) u under a controller (RK4, u held over each dt) and report "
                    "min h, max |eta|, boundedness, convergence and events (singular control, blow-up, "
                    "safety violation, QP infeasibility).")
    parser.add_argument("file", help="problem file (.toml)")
    parser.add_argument("--controller", default=None, choices=CONTROLLERS,
                        help="reference: pi_ref; filter: the designed filter ([filter] equalities/CLF if any); "
                             "plain: min-norm CBF filter ignoring [filter]; baseline: mu = 0; minphase: "
                             "mu = kappa(eta); clf-cbf-qp: CLF-CBF-QP with [filter] clf (default: filter; "
                             "minphase with --certificate)")
    parser.add_argument("--certificate", default=None, metavar="CERT.json",
                        help="run the certified kappa of this certificate (written by certify run for FILE) under the "
                             "minphase controller, at the certified gamma_min unless --gamma is given")
    parser.add_argument("--gamma", type=float, default=None,
                        help="CBF rate gamma_min; the [cbf] profile is scaled so min gamma_i = G")
    parser.add_argument("--x0", type=float, nargs="+", default=None, metavar="X",
                        help="initial state, one number per state (default: [simulation] x0)")
    parser.add_argument("--t-final", type=float, default=None, help="horizon in seconds (default: [simulation])")
    parser.add_argument("--dt", type=float, default=None, help="control period in seconds (default: [simulation])")
    parser.add_argument("--method", choices=("casadi", "scipy"), default="casadi",
                        help="casadi: compiled RK4 (default); scipy: solve_ivp reference path")
    parser.add_argument("--plot", action="store_true", help="write a PNG of the run under <out>/<problem>/")
    parser.add_argument("--out", default="results", help="output folder for --plot (default: results)")
    parser.add_argument("--json", action="store_true", help="print the JSON object of problem-format.md")
    parser.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                        help="override a [parameters] value (repeatable)")
    return parser


def _parameters(items: list[str]) -> dict[str, float]:
    values = {}
    for item in items:
        name, sep, value = item.partition("=")
        try:
            if not sep:
                raise ValueError
            values[name.strip()] = float(value)
        except ValueError:
            raise ProblemError(f"--param needs NAME=NUMBER, got {item!r}") from None
    return values


def run(args: argparse.Namespace) -> int:
    from certify.model.problem import load_problem
    from certify.validation.simulate import simulate

    for flag, value in (("--gamma", args.gamma), ("--t-final", args.t_final), ("--dt", args.dt)):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise ProblemError(f"{flag} must be a positive number, got {value}")
    problem = load_problem(args.file, _parameters(args.param) or None)
    if args.x0 is not None and len(args.x0) != problem.n:
        raise ProblemError(f"--x0 has {len(args.x0)} numbers but the problem has {problem.n} states "
                           f"({', '.join(map(str, problem.states))})", where=problem.source)
    controller, gamma, kappa = args.controller or "filter", args.gamma, None
    if args.certificate is not None:
        if args.controller not in (None, "minphase"):
            raise ProblemError(f"--certificate runs the certified kappa under the minphase controller; it cannot be "
                               f"combined with --controller {args.controller}")
        if args.param:
            raise ProblemError("--param changes the problem, so a certificate written for the file does not apply; "
                               "drop --param or certify the changed problem first")
        controller = "minphase"
        kappa, gamma = _certified_kappa(problem, args.certificate, args.gamma)
    elif controller == "minphase" and problem.kappa is not None:
        warning = _kappa_warning(problem, gamma)
        if warning:
            print(warning, file=sys.stderr)
    progress = None
    if not args.json and sys.stderr.isatty():
        progress = _progress_bar()
    result = simulate(problem, controller, gamma=gamma, x0=args.x0, t_final=args.t_final, dt=args.dt,
                      method=args.method, progress=progress, kappa=kappa)
    if progress is not None:
        progress(None, None)
    figure = None
    if args.plot:
        from certify.report.standard_figure import standard_figure

        figure = standard_figure(problem, result, Path(args.out) / problem.name / f"simulate-{result.controller}.png",
                                 f"{problem.name}: {result.description}, gamma = {min(result.gamma):.4g}")
    if args.json:
        data = result.to_json()
        if figure is not None:
            data["figure"] = str(figure)
        print_json(data)
    else:
        _print_summary(result, figure)
    return 0


def _certified_kappa(problem, path: str, gamma: float | None):
    """kappa(eta) (over eta1.. and gamma) and the gamma to run: from a certificate written for this problem."""
    from certify.analysis.normal_form import normal_form
    from certify.certificate.io import load_certificate
    from certify.model.certificate import Certificate
    from certify.synthesis.kappa import kappa_expression

    data = load_certificate(path)
    written_for = (data.get("meta") or {}).get("problem_sha256")
    if written_for != problem.sha256:
        raise ProblemError(f"the certificate is for another problem (meta.problem_sha256 = {str(written_for)[:12]}.., "
                           f"{problem.source} has {problem.sha256[:12]}..): run 'certify run {problem.source}' and use "
                           "its certificate", where=path)
    if not data.get("kappa"):
        raise ProblemError(f"the certificate has no kappa (verdict {data.get('verdict')}), so there is no certified "
                           "feedback to run", where=path, key="kappa")
    try:
        kappa = kappa_expression(Certificate.from_json(data), normal_form(problem))
    except (KeyError, TypeError, ValueError) as error:
        raise ProblemError(f"the kappa section is malformed ({type(error).__name__}: {error})", where=path,
                           key="kappa") from None
    if kappa is None:
        raise ProblemError(f"kappa of kind {data['kappa'].get('kind')!r} cannot be rebuilt as an expression",
                           where=path, key="kappa")
    if gamma is None:
        gamma = _certified_gamma(data)
    return kappa, gamma


def _certified_gamma(data: dict) -> float | None:
    """The gamma the full-state claim covers: its one gamma, or None (the problem's own gamma) when it covers
    every gamma > 0 (a global linear cascade: the smallest gamma checked would only make the run slow)."""
    from certify.model.claims import derive_claims, full_state_claim

    claim = full_state_claim(data.get("claims") or derive_claims(data))
    if claim is not None and claim["gamma"]["kind"] == "every":
        return None
    return (data.get("gamma") or {}).get("gamma_min")


def _kappa_warning(problem, gamma: float | None) -> str | None:
    """One line when the [feedback] kappa is not >= 0 on the domain (the synthesis stage would refuse it)."""
    import sympy

    from certify.analysis.normal_form import normal_form
    from certify.model.problem import GAMMA
    from certify.synthesis.kappa import negative_on_domain, negative_text

    nf = normal_form(problem)
    at = float(gamma) if gamma is not None else float(min(nf.cascade.gamma))
    witness = negative_on_domain(nf, problem.kappa.subs(GAMMA, sympy.nsimplify(at)))
    if witness is None:
        return None
    return (f"warning: the [feedback] kappa is not >= 0 on the domain ({negative_text(witness)}, gamma = {at:g}): "
            "the filter's barrier constraint can be violated")


def _progress_bar():
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    bar = Progress(TextColumn("simulating"), BarColumn(), TextColumn("t = {task.completed:.2f} s"),
                   TimeRemainingColumn(), transient=True)
    task = None

    def update(done, total):
        nonlocal task
        if done is None:
            bar.stop()
            return
        if task is None:
            bar.start()
            task = bar.add_task("sim", total=total)
        bar.update(task, completed=done)

    return update


def _print_summary(result, figure) -> None:
    def fmt(values):
        return "[" + ", ".join(f"{v:.4g}" for v in values) + "]"

    lines = [
        f"{result.problem}: {result.description}",
        f"  gamma = {fmt(result.gamma)}, dt = {result.dt:g} s, t = 0 .. {result.t_final:g} s"
        + (f" (stopped early; {result.t_requested:g} s requested)" if result.t_final < result.t_requested - 1e-9
           else ""),
        f"  x0          = {fmt(result.x0)}",
        f"  final state = {fmt(result.final_state)}  ({', '.join(result.states)})",
        f"  min h       = {result.min_h:.4g}" + ("  (safe)" if result.safe else "  (SAFETY VIOLATED)"),
        f"  max |eta|   = {fmt(result.max_abs_eta)}  (eta = {', '.join(result.eta_expressions)})",
        f"  bounded     = {'yes' if result.bounded else 'NO'} ({result.bounded_reason})",
        f"  converged   = {'yes' if result.converged else 'no'}",
    ]
    if result.distance_to_equilibrium is not None:
        lines.append(f"  distance to the predicted equilibrium {result.equilibrium_kind}: "
                     f"{result.distance_to_equilibrium:.3g}")
    lines.append("  events: " + ("none" if not result.events else ""))
    lines += [f"    - {event}" for event in result.events]
    if figure is not None:
        lines.append(f"  figure: {figure}")
    print("\n".join(lines))
