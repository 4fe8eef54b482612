"""The CBF normal form, all symbolic (paper Sections II and III-B).

From a Problem this module derives the relative degree r, the output derivative vector xi,
the cascading constraint vector phi = T xi, A_k, A_gamma, B, Gamma, the CBF virtual input
mu(x, u), the internal coordinates eta and the internal dynamics q(eta, phi[, u]). Each
function names the paper equation it implements.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import sympy

from certify.errors import AnalysisError, ProblemError
from certify.model.problem import Problem
from certify.analysis.symbolic import Box, is_identically_zero, lie_derivative, numeric, tidy, zero_set

# ----------------------------------------------------------------------------------------
# gamma, k and the cascade matrices


@dataclass(frozen=True)
class Cascade:
    """gamma_1..gamma_r, k, and the matrices of the cascading constraint form.

    Shapes: T, A_k, A_gamma are r x r; B and Gamma are r x 1.
    """

    gamma: tuple[sympy.Expr, ...]
    k: tuple[sympy.Expr, ...]
    T: sympy.ImmutableMatrix
    A_k: sympy.ImmutableMatrix
    A_gamma: sympy.ImmutableMatrix
    B: sympy.ImmutableMatrix
    Gamma: sympy.ImmutableMatrix

    @property
    def gamma_min(self) -> sympy.Expr:
        return sympy.Min(*self.gamma)


def k_from_gamma(gamma: Sequence[sympy.Expr]) -> tuple[sympy.Expr, ...]:
    """k from (s + gamma_1)...(s + gamma_r) = s^r + k_r s^(r-1) + ... + k_1 (paper Def. 5)."""
    s = sympy.Symbol("s")
    coefficients = sympy.Poly(sympy.prod([s + g for g in gamma]), s).all_coeffs()[::-1]
    return tuple(sympy.nsimplify(c) if c.is_Float else c for c in coefficients[:-1])


def gamma_from_k(k: Sequence[sympy.Expr], *, where: str | None = None) -> tuple[sympy.Expr, ...]:
    """The roots -gamma_i of s^r + k_r s^(r-1) + ... + k_1, which must be negative reals.

    Returned in increasing order (gamma_1 <= ... <= gamma_r), the order of the paper's linear
    example (k = [6, 5] gives gamma = (2, 3), T = [[1, 0], [2, 1]]).
    """
    s = sympy.Symbol("s")
    r = len(k)
    polynomial = sympy.Poly(s**r + sum(c * s**i for i, c in enumerate(k)), s)
    roots = polynomial.all_roots() if all(c.is_rational for c in k) else [
        sympy.nsimplify(complex(root).real) if abs(complex(root).imag) < 1e-12 else complex(root)
        for root in np.roots([1.0] + [float(c) for c in reversed(k)])
    ]
    shown = sympy.sstr(polynomial.as_expr())
    bad = [root for root in roots if not (isinstance(root, sympy.Basic) and root.is_real)]
    if bad:
        raise ProblemError(f"the roots of {shown} are not all real ({', '.join(sympy.sstr(b) for b in bad)}): "
                           "k must have negative real roots; give [cbf] gamma instead", where=where, key="cbf.k")
    if any(not (root < 0) for root in roots):
        raise ProblemError(f"the roots of {shown} are {', '.join(sympy.sstr(x) for x in roots)}: they must all be "
                           "negative (k_1 .. k_r are the coefficients of (s + gamma_1)...(s + gamma_r))",
                           where=where, key="cbf.k")
    return tuple(sorted((sympy.nsimplify(-root) if root.is_Float else -root for root in roots), key=float))


def cascade(gamma: Sequence[sympy.Expr]) -> Cascade:
    """T (eq. output2cascade), A_k (eq. A_xi), A_gamma = T A_k T^-1, B = e_r, Gamma (eq. def-Gamma)."""
    r = len(gamma)
    s = sympy.Symbol("s")
    k = k_from_gamma(gamma)
    T = sympy.zeros(r, r)
    for i in range(r):
        row = sympy.Poly(sympy.prod([s + g for g in gamma[:i]]) if i else sympy.Integer(1), s).all_coeffs()[::-1]
        for j, c in enumerate(row):
            T[i, j] = c
    A_k = sympy.zeros(r, r)
    for i in range(r - 1):
        A_k[i, i + 1] = 1
    for j in range(r):
        A_k[r - 1, j] = -k[j]
    A_gamma = (T * A_k * T.inv()).applyfunc(sympy.simplify)
    B = sympy.zeros(r, 1)
    B[r - 1] = 1
    Gamma = (-A_gamma.inv() * B).applyfunc(sympy.simplify)
    return Cascade(tuple(gamma), k, *(sympy.ImmutableMatrix(M) for M in (T, A_k, A_gamma, B, Gamma)))


# ----------------------------------------------------------------------------------------
# the normal form


@dataclass(frozen=True)
class SingularSet:
    """{x in C : L_g L_f^(r-1) h(x) = 0}, where the relative degree is lost (paper Def. 2)."""

    equations: tuple[str, ...]
    in_safe_set: tuple[bool, ...]
    method: str
    min_abs_sampled: float

    @property
    def intersects_safe_set(self) -> bool:
        return any(self.in_safe_set)


@dataclass(frozen=True)
class Inversion:
    """x expressed in (xi, eta) as far as a closed form exists on the domain.

    ``solved`` maps each recovered state to an expression in the xi/eta symbols and the
    ``leftover`` states; ``manifold`` holds the remaining equations xi_i - xi_i(x) = 0 that tie
    the leftover states to xi. ``notes`` say which coefficient was proved nonzero and why a
    state could not be recovered.
    """

    solved: dict[sympy.Symbol, sympy.Expr]
    leftover: tuple[sympy.Symbol, ...]
    manifold: tuple[sympy.Expr, ...]
    injective: bool | None
    notes: tuple[str, ...]


@dataclass(frozen=True)
class LinearInternal:
    """Exact internal dynamics of a linear system: eta' = A_eta eta + B_eta phi + E_eta u + d_eta."""

    A_eta: sympy.ImmutableMatrix
    B_eta: sympy.ImmutableMatrix
    E_eta: sympy.ImmutableMatrix
    d_eta: sympy.ImmutableMatrix


@dataclass(frozen=True)
class NormalForm:
    """Everything Sections II-III derive from the problem. Expressions in x unless named otherwise."""

    problem: Problem
    relative_degree: int
    lie_derivatives: tuple[sympy.Expr, ...]  # L_f^i h, i = 0..r
    LgLf: sympy.ImmutableMatrix  # 1 x m: L_g L_f^(r-1) h
    singular_set: SingularSet
    cascade: Cascade
    xi: tuple[sympy.Expr, ...]
    phi: tuple[sympy.Expr, ...]
    mu: sympy.Expr  # mu(x, u), eq. barrier-constraint
    eta: tuple[sympy.Expr, ...]
    eta_style: str  # "user", "h-only" or "plain"
    xi_symbols: tuple[sympy.Symbol, ...]
    phi_symbols: tuple[sympy.Symbol, ...]
    eta_symbols: tuple[sympy.Symbol, ...]
    jacobian_det: sympy.Expr
    jacobian_singular_at: tuple[str, ...]
    inversion: Inversion
    internal_x: tuple[sympy.Expr, ...]  # L_f eta + L_g eta u, in x and u
    internal_xi: tuple[sympy.Expr, ...]  # q in (eta, xi, leftover states[, u]): gamma-independent
    internal: tuple[sympy.Expr, ...]  # q(eta, phi[, leftover states][, u]), eq. cascade-form-internal
    internal_sees_only_h: bool
    linear: LinearInternal | None
    box: Box
    warnings: tuple[str, ...] = field(default=())

    @property
    def n(self) -> int:
        return self.problem.n

    @property
    def states(self) -> tuple[sympy.Symbol, ...]:
        return self.problem.states

    @property
    def inputs(self) -> tuple[sympy.Symbol, ...]:
        return self.problem.inputs

    @property
    def multi_input(self) -> bool:
        return self.problem.m > 1

    def internal_dynamics_for_gamma(self, gamma: Sequence[float]) -> tuple[sympy.Expr, ...]:
        """q(eta, phi) for another gamma profile: q_xi(eta, T(gamma)^-1 phi) (T^-1 grows with gamma)."""
        T_inv = cascade([sympy.nsimplify(g) for g in gamma]).T.inv()
        xi_of_phi = dict(zip(self.xi_symbols, T_inv * sympy.Matrix(self.phi_symbols)))
        return tuple(tidy(q.subs(xi_of_phi)) for q in self.internal_xi)

    def to_json(self) -> dict[str, Any]:
        from certify.analysis.zero_dynamics import zero_dynamics

        zd = zero_dynamics(self)
        c = self.cascade
        result: dict[str, Any] = {
            "problem": self.problem.name,
            "relative_degree": self.relative_degree,
            "xi": [sympy.sstr(e) for e in self.xi],
            "phi": [sympy.sstr(e) for e in self.phi],
            "mu": sympy.sstr(self.mu),
            "k": [float(v) for v in c.k],
            "gamma": [float(v) for v in c.gamma],
            "Gamma": [float(v) for v in c.Gamma],
            "A_gamma": _rows(c.A_gamma),
            "T": _rows(c.T),
            "A_k": _rows(c.A_k),
            "eta": [sympy.sstr(e) for e in self.eta],
            "eta_style": self.eta_style,
            "internal_dynamics": [f"{s}' = {sympy.sstr(q)}" for s, q in zip(self.eta_symbols, self.internal)],
            "internal_dynamics_x": [f"d/dt({sympy.sstr(e)}) = {sympy.sstr(q)}" for e, q in zip(self.eta, self.internal_x)],
            "internal_sees_only_h": self.internal_sees_only_h,
            "leftover_states": [str(s) for s in self.inversion.leftover],
            "manifold": [f"{sympy.sstr(e)} = 0" for e in self.inversion.manifold],
            "zero_dynamics": [f"{s}' = {sympy.sstr(q)}" for s, q in zip(self.eta_symbols, zd.q)],
            "zero_dynamics_constraints": [f"{sympy.sstr(e)} = 0" for e in zd.manifold],
            "singular_set": list(self.singular_set.equations),
            "singular_set_in_safe_set": list(self.singular_set.in_safe_set),
            "jacobian_det": sympy.sstr(self.jacobian_det),
            "jacobian_singular_at": list(self.jacobian_singular_at),
            "injective": self.inversion.injective,
            "linear": self.linear is not None,
            "warnings": list(self.warnings),
        }
        if self.linear is not None:
            result.update({
                "A_eta": _rows(self.linear.A_eta), "B_eta": _rows(self.linear.B_eta),
                "E_eta": _rows(self.linear.E_eta), "d_eta": [float(v) for v in self.linear.d_eta],
            })
        return result


def _rows(matrix: sympy.Matrix) -> list[list[float]]:
    return [[float(matrix[i, j]) for j in range(matrix.cols)] for i in range(matrix.rows)]


def relative_degree(problem: Problem, box: Box) -> tuple[int, list[sympy.Expr], sympy.Matrix]:
    """Smallest r with L_g L_f^(r-1) h not identically zero (paper Def. 2, eq. io-linearization).

    Returns r, [L_f^0 h .. L_f^r h] and the 1 x m row L_g L_f^(r-1) h.
    """
    states, f, g = problem.states, problem.f, problem.g
    derivatives = [problem.h]
    for r in range(1, problem.n + 1):
        previous = derivatives[-1]
        row = sympy.Matrix([[tidy(lie_derivative(previous, g[:, j], states)) for j in range(problem.m)]])
        if any(not is_identically_zero(entry, states, box) for entry in row):
            derivatives.append(tidy(lie_derivative(previous, f, states)))
            return r, derivatives, row
        derivatives.append(tidy(lie_derivative(previous, f, states)))
    raise ProblemError(
        f"h has no relative degree <= n = {problem.n}: L_g L_f^k h is identically zero for every k < n, "
        "so no input ever affects h; choose a CBF that the inputs can influence",
        where=problem.source, key="cbf.h")


def cbf_virtual_input(derivatives: Sequence[sympy.Expr], LgLf: sympy.Matrix, k: Sequence[sympy.Expr],
                      inputs: Sequence[sympy.Symbol]) -> sympy.Expr:
    """mu(x, u) = L_f^r h + L_g L_f^(r-1) h u + k' xi (paper eq. barrier-constraint)."""
    r = len(k)
    value = derivatives[r] + sum(LgLf[j] * u for j, u in enumerate(inputs)) + sum(
        k[i] * derivatives[i] for i in range(r))
    return tidy(value)


def _rates(problem: Problem, r: int) -> tuple[sympy.Expr, ...]:
    if problem.gamma is not None:
        if len(problem.gamma) != r:
            raise ProblemError(f"has {len(problem.gamma)} entries but the relative degree of h is {r}: give {r} rates",
                               where=problem.source, key="cbf.gamma")
        return problem.gamma
    assert problem.k is not None
    if len(problem.k) != r:
        raise ProblemError(f"has {len(problem.k)} entries but the relative degree of h is {r}: give {r} coefficients",
                           where=problem.source, key="cbf.k")
    return gamma_from_k(problem.k, where=problem.source)


def singular_set(problem: Problem, LgLf: sympy.Matrix, box: Box) -> SingularSet:
    """{x in C : L_g L_f^(r-1) h = 0}, solved where sympy can, checked against C by sampling.

    For several inputs the relative degree is lost only where every entry of the row vanishes:
    the pieces common to all entries.
    """
    states = problem.states
    safe = [problem.h, *problem.constraints]
    points = box.sample(2000, seed=5)
    inside = np.all(numeric(safe, states)(points) >= 0, axis=0)
    norms = np.sqrt(np.sum(numeric(list(LgLf), states)(points[inside]) ** 2, axis=0))
    smallest = float(np.min(norms)) if norms.size else float("inf")
    if any(entry.is_number and entry != 0 for entry in LgLf):
        return SingularSet((), (), "L_g L_f^(r-1) h has a nonzero constant entry", smallest)
    per_entry = [{str(p): p for p in zero_set(entry, states, box)} for entry in LgLf]
    common = sorted(set.intersection(*(set(d) for d in per_entry)))
    pieces = [per_entry[0][text] for text in common]
    in_safe = tuple(piece.meets(states, box, safe) for piece in pieces)
    return SingularSet(tuple(common), in_safe, "symbolic (factor and solve on the domain box), "
                       "checked against h >= 0 by sampling", smallest)


def normal_form(problem: Problem) -> NormalForm:
    """Derive the CBF normal form and cascading constraint form of ``problem`` (Sections II-III).

    Long because it runs the paper's stages in order (relative degree, cascade, mu, internal coordinates, internal dynamics, singular set), each a call, with the checks between them.
    """
    from certify.analysis import internal_coordinates
    box = Box.from_problem(problem.states, problem.bounds)
    r, derivatives, LgLf = relative_degree(problem, box)
    warnings: list[str] = []
    if r == problem.n:
        raise ProblemError(f"h has relative degree {r} = n: there are no internal dynamics to certify "
                           "(the CBF sees the whole state)", where=problem.source, key="cbf.h")
    rates = _rates(problem, r)
    c = cascade(rates)
    xi = tuple(derivatives[:r])
    phi = tuple(tidy(e) for e in c.T * sympy.Matrix(xi))
    mu = cbf_virtual_input(derivatives, LgLf, c.k, problem.inputs)
    singular = singular_set(problem, LgLf, box)
    for equation, inside in zip(singular.equations, singular.in_safe_set):
        if inside:
            warnings.append(f"relative degree lost at {equation} inside the safe set: L_g L_f^{r - 1} h = 0 there, "
                            "so the filter has no authority on h; no certificate may claim a region touching it")

    xi_symbols = tuple(sympy.Symbol(f"xi{i + 1}", real=True) for i in range(r))
    phi_symbols = tuple(sympy.Symbol(f"phi{i + 1}", real=True) for i in range(r))
    eta_symbols = tuple(sympy.Symbol(f"eta{j + 1}", real=True) for j in range(problem.n - r))

    if problem.internal is not None:
        if len(problem.internal) != problem.n - r:
            raise ProblemError(f"has {len(problem.internal)} coordinates but n - r = {problem.n} - {r} = "
                               f"{problem.n - r} are needed", where=problem.source, key="internal.eta")
        eta = tuple(problem.internal)
        internal_coordinates.check_user_coordinates(problem, eta, box)
        style = "user"
    else:
        eta = tuple(internal_coordinates.automatic_coordinates(problem, xi, box))
        style = "plain"

    def derive(eta: Sequence[sympy.Expr]):
        solved, leftover, manifold, injective, notes = internal_coordinates.invert(
            problem.states, xi, eta, xi_symbols, eta_symbols, box)
        q_x = internal_coordinates.internal_dynamics_in_x(problem, eta)
        q_xi = [tidy(q.subs(solved)) for q in q_x]
        return Inversion(solved, leftover, manifold, injective, notes), q_x, q_xi

    inversion, q_x, q_xi = derive(eta)
    if problem.internal is None and problem.internal_style == "h-only" and r > 1:
        shifted = internal_coordinates.h_only_shift(q_xi, eta, xi, xi_symbols, eta_symbols)
        if shifted is None:
            warnings.append("could not shift eta so that its dynamics see only h (they depend nonlinearly on the "
                            "derivatives of h): l_phi may grow with gamma")
        elif list(shifted) != list(eta):
            eta, style = tuple(shifted), "h-only"
            inversion, q_x, q_xi = derive(eta)
        else:
            style = "h-only"

    T_inv = c.T.inv()
    to_phi = dict(zip(xi_symbols, T_inv * sympy.Matrix(phi_symbols)))
    q_phi = tuple(tidy(q.subs(to_phi)) for q in q_xi)
    manifold_phi = tuple(tidy(e.subs(to_phi)) for e in inversion.manifold)
    only_h = internal_coordinates.sees_only_h(q_phi, phi_symbols, inversion.leftover, manifold_phi)
    if style == "h-only" and not only_h:
        style = "plain"
    inversion = Inversion(inversion.solved, inversion.leftover, manifold_phi, inversion.injective, inversion.notes)

    jacobian = sympy.Matrix(list(xi) + list(eta)).jacobian(problem.states)
    det = tidy(jacobian.det())
    if is_identically_zero(det, problem.states, box):
        key = "internal.eta" if problem.internal is not None else "cbf.h"
        raise ProblemError("the Jacobian [d xi; d eta] is singular everywhere: eta does not complete xi to "
                           "coordinates (Condition 1); choose other internal coordinates", where=problem.source, key=key)
    singular_jacobian = tuple(str(p) for p in zero_set(det, problem.states, box))
    if singular_jacobian:
        warnings.append(f"the coordinate change x -> (xi, eta) is singular at {', '.join(singular_jacobian)} "
                        f"(det [d xi; d eta] = {sympy.sstr(det)})")
    if inversion.injective is False:
        warnings.append("x -> (phi, eta) is not one-to-one on the domain: " + "; ".join(
            n for n in inversion.notes if "not one-to-one" in n))
    if problem.m > 1:
        warnings.append(f"{problem.m} inputs: the internal dynamics depend on u (Theorem 3); minimum phase is a "
                        "closed-loop property under the filter's policy (Def. 6)")
    if not only_h:
        warnings.append("the internal dynamics see derivatives of h (phi_2..), so l_phi grows with gamma and "
                        "Theorem 2's constants are not gamma-independent")
    warnings.extend(_domain_warnings(problem, box, phi))

    linear = None
    if problem.is_linear and not inversion.leftover:
        variables = list(eta_symbols) + list(phi_symbols) + list(problem.inputs)
        zero = {v: 0 for v in variables}
        Q = sympy.Matrix(q_phi)
        linear = LinearInternal(*(sympy.ImmutableMatrix(M) for M in (
            Q.jacobian(eta_symbols), Q.jacobian(phi_symbols), Q.jacobian(problem.inputs) if problem.m else
            sympy.zeros(len(eta), 0), Q.subs(zero))))

    return NormalForm(
        problem=problem, relative_degree=r, lie_derivatives=tuple(derivatives), LgLf=sympy.ImmutableMatrix(LgLf),
        singular_set=singular, cascade=c, xi=xi, phi=phi, mu=mu, eta=eta, eta_style=style,
        xi_symbols=xi_symbols, phi_symbols=phi_symbols, eta_symbols=eta_symbols, jacobian_det=det,
        jacobian_singular_at=singular_jacobian, inversion=inversion, internal_x=tuple(q_x),
        internal_xi=tuple(q_xi), internal=q_phi, internal_sees_only_h=only_h, linear=linear, box=box,
        warnings=tuple(warnings),
    )


def _domain_warnings(problem: Problem, box: Box, phi: Sequence[sympy.Expr]) -> list[str]:
    warnings = []
    if problem.bounds:
        points = box.sample(2000, seed=31)
        h_values = numeric([problem.h], problem.states)(points)[0]
        if np.any(h_values < 0):
            warnings.append("the domain box reaches outside the safe set {h >= 0}: certificates are sought on "
                            "the domain intersected with h >= 0")
    if problem.x0 is not None:
        at_x0 = dict(zip(problem.states, problem.x0))
        values = [float(p.subs(at_x0)) for p in phi]
        if any(v < 0 for v in values):
            warnings.append(f"x0 is not in S_phi = {{phi >= 0}} (phi(x0) = {[round(v, 6) for v in values]}): "
                            "Theorem 1's safety guarantee does not apply from x0")
    return warnings
