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
        lines += zeros_and_poles_lines(nf)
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


def _complex_list(values) -> str:
    """Eigenvalues for reading: a repeated root's rounding noise (~1e-8) is not printed as a complex pair."""
    def one(z: complex) -> str:
        noise = 1e-6 * (1 + abs(z))
        z = complex(0.0 if abs(z.real) < noise else z.real, 0.0 if abs(z.imag) < noise else z.imag)
        if z.imag == 0:
            return f"{z.real:.4g}"
        return f"{z.real:.4g} {'+' if z.imag > 0 else '-'} {abs(z.imag):.4g}i"

    ordered = sorted(values, key=lambda z: (round(z.real, 12), round(z.imag, 12)))
    return ", ".join(one(complex(z)) for z in ordered) or "none"


def zeros_and_poles(nf: NormalForm) -> tuple[list[complex], list[complex]]:
    """(zeros, poles) of a linear system from u to y = h: eig(A_eta) and eig(A).

    In the normal form the zero dynamics are eta' = A_eta eta + b mu: the invariant zeros of (A, b, h)
    are the eigenvalues of A_eta (the transmission zeros when the realisation is minimal; otherwise
    they also hold the modes h does not see), and the poles are the eigenvalues of A.
    """
    import numpy as np

    p = nf.problem
    A = np.array(sympy.Matrix(p.f).jacobian(p.states), dtype=float)
    A_eta = np.array(nf.linear.A_eta, dtype=float)
    return list(np.linalg.eigvals(A_eta)) if A_eta.size else [], list(np.linalg.eigvals(A))


def zeros_and_poles_lines(nf: NormalForm) -> list[str]:
    """The zeros and poles of a linear problem, and what the paper's Prop. 1 (and its correction) make of them."""
    zeros, poles = zeros_and_poles(nf)
    lines = [f"zeros (u -> h, invariant zeros; modes that h does not see included) = eigenvalues of A_eta: "
             f"{_complex_list(zeros)}",
             f"poles = eigenvalues of A: {_complex_list(poles)}"]
    if nf.multi_input:
        lines.append("  several inputs: the zero dynamics depend on the free inputs (Theorem 3), so the zeros alone do "
                     "not decide the condition")
        return lines
    tol = 1e-9
    hurwitz = all(z.real < -tol for z in zeros)
    real_positive = [z for z in zeros if abs(z.imag) < tol and z.real > tol]
    at_zero = [z for z in zeros if abs(z) <= tol]
    if hurwitz:
        here = "all zeros have negative real part: A_eta is Hurwitz, so the fixed-input condition holds"
    elif real_positive:
        here = ("a real zero > 0: no kappa >= 0 makes every internal state converge (the condition fails in the global "
                "sense; certify run proves it with the left eigenvector)")
    elif at_zero:
        here = "a zero at 0: decided by certify run (it depends on the constant term d_eta and on v'b)"
    else:
        here = ("the unstable zeros are complex: A_eta is not Hurwitz, yet a nonnegative feedback kappa(eta) can "
                "stabilise them (certify run searches for one)")
    return lines + ["  paper's Prop. 1: a single-input linear CBF is minimum phase iff A_eta is Hurwitz (all zeros stable).",
                    "  corrected (Brammer 1972; Heemels et al. 1998, Thm. 3.1): with mu >= 0 only a real zero >= 0 "
                    "(or an unstabilisable mode) rules out a kappa >= 0; an unstable complex pair does not.",
                    f"  here: {here}"]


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
