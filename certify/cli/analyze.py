"""``certify analyze FILE``: the normal form and zero dynamics, as text, LaTeX or JSON."""

from __future__ import annotations

import argparse
import sys

import sympy

from certify.cli.common import print_json, problem_files
from certify.analysis.normal_form import NormalForm, normal_form
from certify.model.problem import load_problem
from certify.analysis.zero_dynamics import zero_dynamics


def add_parser(subparsers) -> argparse.ArgumentParser:
    parser = subparsers.add_parser("analyze", help="derive the normal form, internal and zero dynamics",
                                   description="Derive the relative degree, normal form, internal coordinates, "
                                   "internal dynamics and CBF zero dynamics of a problem (paper Sections II-III).")
    parser.add_argument("target", metavar="FILE", help="a problem .toml file, or a folder of them")
    output = parser.add_mutually_exclusive_group()
    output.add_argument("--json", action="store_true", help="print the JSON object of problem-format.md")
    output.add_argument("--latex", action="store_true", help="print each quantity as LaTeX")
    return parser


def run(args: argparse.Namespace) -> int:
    files = problem_files(args.target)
    results = []
    for path in files:
        nf = normal_form(load_problem(path))
        if args.json:
            results.append(nf.to_json())
        elif args.latex:
            sys.stdout.write(latex_report(nf) + "\n")
        else:
            sys.stdout.write(text_report(nf) + "\n")
    if args.json:
        print_json(results[0] if len(results) == 1 else results)
    return 0


def _matrix(matrix: sympy.Matrix) -> str:
    return "[" + "; ".join(", ".join(sympy.sstr(v) for v in matrix.row(i)) for i in range(matrix.rows)) + "]"


def text_report(nf: NormalForm) -> str:
    p, c = nf.problem, nf.cascade
    zd = zero_dynamics(nf)
    lines = [f"== {p.name}: {p.title}" if p.title else f"== {p.name}",
             f"states {', '.join(map(str, p.states))}; inputs {', '.join(map(str, p.inputs))}; "
             f"{'linear' if nf.linear is not None else 'nonlinear'}",
             f"h = {sympy.sstr(p.h)}   relative degree r = {nf.relative_degree}",
             f"gamma = {[sympy.sstr(g) for g in c.gamma]}   k = {[sympy.sstr(v) for v in c.k]}   "
             f"Gamma = {[sympy.sstr(v) for v in c.Gamma]}",
             f"T = {_matrix(c.T)}   A_gamma = {_matrix(c.A_gamma)}"]
    lines += [f"xi{i + 1} = {sympy.sstr(e)}" for i, e in enumerate(nf.xi)]
    lines += [f"phi{i + 1} = {sympy.sstr(e)}" for i, e in enumerate(nf.phi)]
    lines.append(f"mu(x, u) = {sympy.sstr(nf.mu)}   (barrier constraint mu >= 0)")
    lines.append(f"internal coordinates ({nf.eta_style}):")
    lines += [f"  {s} = {sympy.sstr(e)}" for s, e in zip(nf.eta_symbols, nf.eta)]
    lines.append("internal dynamics:")
    lines += [f"  {s}' = {sympy.sstr(q)}" for s, q in zip(nf.eta_symbols, nf.internal)]
    if nf.inversion.manifold:
        lines.append(f"  with {', '.join(map(str, nf.inversion.leftover))} tied to phi by: " +
                     "; ".join(f"{sympy.sstr(e)} = 0" for e in nf.inversion.manifold))
    if nf.linear is not None:
        lines.append(f"  A_eta = {_matrix(nf.linear.A_eta)}   B_eta = {_matrix(nf.linear.B_eta)}"
                     + (f"   E_eta = {_matrix(nf.linear.E_eta)}" if nf.multi_input else "")
                     + (f"   d_eta = {_matrix(nf.linear.d_eta)}" if any(nf.linear.d_eta) else ""))
    lines.append("zero dynamics (phi = Gamma mu, mu >= 0):")
    lines += [f"  {s}' = {sympy.sstr(q)}" for s, q in zip(nf.eta_symbols, zd.q)]
    if zd.manifold:
        lines.append("  on the manifold: " + "; ".join(f"{sympy.sstr(e)} = 0" for e in zd.manifold))
    if nf.singular_set.equations:
        inside = [e for e, i in zip(nf.singular_set.equations, nf.singular_set.in_safe_set) if i]
        lines.append(f"singular set (L_g L_f^{nf.relative_degree - 1} h = 0): {', '.join(nf.singular_set.equations)}"
                     + (f" -- inside the safe set: {', '.join(inside)}" if inside else ""))
    else:
        lines.append("singular set: empty")
    lines += [f"warning: {w}" for w in nf.warnings]
    return "\n".join(lines)


def latex_report(nf: NormalForm) -> str:
    zd = zero_dynamics(nf)
    c = nf.cascade
    rows = [("h", sympy.latex(nf.problem.h)), ("r", str(nf.relative_degree)),
            (r"\xi", sympy.latex(sympy.Matrix(nf.xi))), (r"\phi", sympy.latex(sympy.Matrix(nf.phi))),
            ("T", sympy.latex(c.T)), (r"A_\gamma", sympy.latex(c.A_gamma)), (r"\Gamma", sympy.latex(c.Gamma)),
            (r"\mu(x,u)", sympy.latex(nf.mu)), (r"\eta", sympy.latex(sympy.Matrix(nf.eta))),
            (r"\dot\eta = q(\eta,\phi)", sympy.latex(sympy.Matrix(nf.internal))),
            (r"\dot\eta = q(\eta,\Gamma\mu)", sympy.latex(sympy.Matrix(zd.q)))]
    return f"% {nf.problem.name}\n" + "\n".join(f"{name} &= {value} \\\\" for name, value in rows)
