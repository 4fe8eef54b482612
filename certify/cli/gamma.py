"""``certify gamma FILE``: the smallest certified gamma_min (composite Lyapunov certificate, bisection)."""

from __future__ import annotations

import argparse

from certify.cli.common import print_json


def add_parser(subparsers) -> argparse.ArgumentParser:
    parser = subparsers.add_parser("gamma", help="smallest certified gamma_min of the CBF closed loop",
                                   description="Certify the zero dynamics, then search the smallest gamma_min for "
                                   "which a composite Lyapunov function W = dphi'P dphi + V(eta) (+ cross terms) of the "
                                   "full closed loop under mu = kappa(eta) is certified (bisection), beside the bound "
                                   "of Theorem 2's proof.")
    parser.add_argument("problem", metavar="FILE")
    parser.add_argument("--profile", default=None,
                        help="gamma ratios gamma_i / gamma_min, comma separated (default: the [cbf] ratios)")
    parser.add_argument("--tol", type=float, default=0.02, help="relative bisection tolerance (default 0.02)")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--quiet", action="store_true", help="no progress messages")
    return parser


def run(args: argparse.Namespace) -> int:
    from certify.errors import ProblemError
    from certify.gamma.search import find_gamma_min
    from certify.analysis.normal_form import normal_form
    from certify.model.problem import load_problem
    from certify.synthesis.verdict import certify_problem

    if not (0 < args.tol < 1):
        raise ProblemError(f"--tol must be in (0, 1), got {args.tol}")
    profile = None
    if args.profile:
        try:
            profile = [float(v) for v in args.profile.split(",")]
        except ValueError:
            raise ProblemError(f"--profile must be comma-separated numbers, got {args.profile!r}") from None
    problem = load_problem(args.problem)
    progress = None
    if not (args.quiet or args.json):
        from certify.cli.run import _progress_printer

        progress = _progress_printer()
    nf = normal_form(problem)
    certificate = certify_problem(problem, nf=nf, progress=progress)
    if certificate.verdict != "certified" or not certificate.kappa:
        out = {"problem": problem.name, "gamma_min": None, "gamma_min_theorem": None, "bracket": [None, None],
               "steps": [], "region": None, "x0_in_region": None,
               "reason": f"the zero dynamics are {certificate.verdict}: {certificate.reason}"}
    else:
        out = {"problem": problem.name} | find_gamma_min(nf, certificate, profile=profile, tol=args.tol,
                                                          progress=progress).to_json()
    if args.json:
        print_json(out)
        return 0
    print(_summary_line(problem.name, out))
    for step in out["steps"]:
        print(f"  gamma = {step['gamma']:.6g}: {step['outcome']}")
    print(f"  region: {(out['region'] or {}).get('description', '-')}; x0 in region: {out['x0_in_region']}")
    print(f"  {out['reason']}")
    return 0


def _summary_line(name: str, out: dict) -> str:
    """gamma_min, the theorem's bound and the search, each blank with its reason (no bracket for a fixed input)."""
    steps = out.get("steps") or []
    if out.get("gamma_min") is None:
        head = f"{name}: no certified gamma_min ({str(out.get('reason') or '').split('; ')[0]})"
    else:
        head = f"{name}: gamma_min = {_num(out['gamma_min'])} (certified)"
    theorem = out.get("gamma_min_theorem")
    bound = _num(theorem) if theorem is not None else \
        f"not available ({(out.get('theorem') or {}).get('reason') or 'not estimated'})"
    if out.get("gamma_matters"):
        search = f"bisection bracket [{_num(out['bracket'][0])}, {_num(out['bracket'][1])}]"
    else:
        certified = sum(step.get("outcome") == "certified" for step in steps)
        search = f"fixed input: {len(steps)} gammas checked, W certified at {certified}"
    return f"{head}; theorem bound {bound}; {search}"


def _num(value) -> str:
    return "-" if value is None else f"{value:.6g}"
