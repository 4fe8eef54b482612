"""Internal coordinates eta and the internal dynamics q (paper Sections III-A/B, Theorem 3).

* ``automatic_coordinates``: for constant g, rows N with N g = 0 completing d xi to a
  nonsingular Jacobian (Condition 1); for several inputs, completed by unit vectors.
* ``h_only_shift``: eta~ = eta - sum_k c_k xi_k so that the internal dynamics see phi only
  through phi_1 = h (the Byrnes-Isidori form; DESIGN.md "choice of internal coordinates").
* ``invert``: x in terms of (xi, eta) as far as a closed form exists on the domain.
* ``internal_dynamics``: q = L_f eta + L_g eta u, written in (eta, xi) and (eta, phi).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import sympy

from certify.errors import ProblemError
from certify.model.problem import Problem
from certify.analysis.symbolic import Box, is_identically_zero, lie_derivative, numeric, tidy, zero_set


def _nonzero_on_box(coefficient: sympy.Expr, states: Sequence[sympy.Symbol], box: Box) -> str | None:
    """Why ``coefficient`` never vanishes on the box, or None when it may vanish."""
    if coefficient.is_number:
        return "constant" if coefficient != 0 else None
    if not (coefficient.free_symbols <= set(states)):
        return None
    values = numeric([coefficient], states)(box.sample(600, seed=17))[0]
    if not np.all(np.isfinite(values)):
        return None
    if values.min() > 0 or values.max() < 0:
        if np.min(np.abs(values)) > 1e-6 and not zero_set(coefficient, states, box):
            return f"{sympy.sstr(coefficient)} keeps one sign on the domain (no zero found by factor/solve)"
    return None


def automatic_coordinates(problem: Problem, xi: Sequence[sympy.Expr], box: Box) -> list[sympy.Expr]:
    """eta = N x with N g = 0 where possible and [d xi; N] nonsingular (Condition 1).

    Needs a constant g. Candidates are a basis of the left null space of g (sympy's rational
    basis, so unit vectors come out where they can), then unit vectors; rows are added greedily
    while they raise the rank of [d xi; N] at sample points of the domain.
    """
    states, g = problem.states, problem.g
    if any(entry.free_symbols & set(states) for entry in g):
        raise ProblemError(
            "g depends on the state, so certify cannot derive internal coordinates automatically: "
            f"give [internal] eta = [...] ({problem.n - len(xi)} functions of x with L_g eta = 0 "
            "for one input, and [d xi; d eta] nonsingular)", where=problem.source, key="internal.eta")
    n, r = problem.n, len(xi)
    candidates = [sympy.Matrix(v).T for v in sympy.Matrix(g).T.nullspace()]
    candidates += [sympy.Matrix([[1 if j == i else 0 for j in range(n)]]) for i in range(n)]
    jacobian = sympy.Matrix(xi).jacobian(states)
    points = box.sample(5, seed=23)
    evaluate = numeric(list(jacobian), states)
    blocks = [evaluate(points)[:, p].reshape(r, n) for p in range(len(points))]
    chosen: list[sympy.Matrix] = []
    for row in candidates:
        trial = [np.vstack([b] + [np.array(c, dtype=float) for c in chosen + [row]]) for b in blocks]
        current = [np.vstack([b] + [np.array(c, dtype=float) for c in chosen]) for b in blocks]
        if min(np.linalg.matrix_rank(t) for t in trial) > min(np.linalg.matrix_rank(c) for c in current):
            chosen.append(row)
        if len(chosen) == n - r:
            break
    if len(chosen) < n - r:
        raise ProblemError("cannot complete d xi to nonsingular coordinates: give [internal] eta",
                           where=problem.source, key="internal.eta")
    x = sympy.Matrix(states)
    return [tidy((row * x)[0]) for row in chosen]


def check_user_coordinates(problem: Problem, eta: Sequence[sympy.Expr], box: Box) -> None:
    """For one input, L_g eta_j must vanish identically (Theorem 1; Condition 2)."""
    if problem.m != 1:
        return
    for j, coordinate in enumerate(eta):
        value = tidy(lie_derivative(coordinate, problem.g[:, 0], problem.states))
        if not is_identically_zero(value, problem.states, box):
            raise ProblemError(
                f"L_g eta = {sympy.sstr(value)} is not zero: with one input the internal dynamics must not "
                "depend on u (choose eta with L_g eta = 0)", where=problem.source, key=f"internal.eta[{j}]")


def invert(states: Sequence[sympy.Symbol], xi: Sequence[sympy.Expr], eta: Sequence[sympy.Expr],
           xi_symbols: Sequence[sympy.Symbol], eta_symbols: Sequence[sympy.Symbol], box: Box):
    """x as a function of (xi, eta) where a closed form exists on the domain.

    Equations eta_j = eta_j(x) are used first, solving for states the output does not see;
    then xi_i = xi_i(x). A state is solved from an equation linear in it whose coefficient is
    proved nonzero on the domain, or from a nonlinear equation with exactly one solution branch
    on the domain. Returns (solved, leftover states, manifold equations, injective, notes).

    Long because it is one elimination loop over the equations (eta's first, then xi's) with both
    solving rules and their domain proofs inline.
    """
    seen_by_output = set().union(*(e.free_symbols for e in xi)) & set(states)
    pending = [(z, e) for z, e in zip(eta_symbols, eta)] + [(z, e) for z, e in zip(xi_symbols, xi)]
    z_of_x = dict(pending)
    solved: dict[sympy.Symbol, sympy.Expr] = {}
    notes: list[str] = []
    injective: bool | None = True

    def substitute(expr: sympy.Expr) -> sympy.Expr:
        return expr.subs(solved) if solved else expr

    def record(state: sympy.Symbol, value: sympy.Expr) -> None:
        for other in list(solved):
            solved[other] = tidy(solved[other].subs(state, value))
        solved[state] = tidy(value)

    progress = True
    while progress and pending:
        progress = False
        for index, (z, e) in enumerate(pending):
            current = substitute(e)
            order = sorted(current.free_symbols & (set(states) - set(solved)),
                           key=lambda s: (s in seen_by_output, list(states).index(s)))
            for state in order:
                coefficient = tidy(sympy.diff(current, state))
                if state in coefficient.free_symbols:
                    continue
                reason = _nonzero_on_box(coefficient, states, box)
                if reason is None:
                    continue
                record(state, (z - current.subs(state, 0)) / coefficient)
                if reason != "constant":
                    notes.append(f"{state} solved from {z}: coefficient {reason}")
                pending.pop(index)
                progress = True
                break
            if progress:
                break
        if progress:
            continue
        for index, (z, e) in enumerate(pending):
            current = substitute(e)
            free = sorted(current.free_symbols & (set(states) - set(solved)), key=str)
            if len(free) != 1:
                continue
            state = free[0]
            if not _one_to_one_in(current, state, states, box, z_of_x):
                if injective is not False:
                    notes.append(f"{z} = {sympy.sstr(current)} takes the same value at two values of {state} on the "
                                 f"domain: x -> (phi, eta) is not one-to-one ({z} fixes {state} only up to a branch)")
                injective = False
                continue
            branches = _branches_on_box(current, z, state, states, box, z_of_x)
            if len(branches) == 1:
                record(state, branches[0])
                notes.append(f"{state} = {sympy.sstr(branches[0])} (the one branch of {z} = {sympy.sstr(current)} "
                             "on the domain)")
                pending.pop(index)
                progress = True
                break
    leftover = tuple(s for s in states if s not in solved)
    manifold = tuple(tidy(z - substitute(e)) for z, e in pending)
    for z, e in pending:
        current = substitute(e)
        for state in sorted(current.free_symbols & set(leftover), key=str):
            coefficient = tidy(sympy.diff(current, state))
            if state not in coefficient.free_symbols and not coefficient.is_number:
                vanish = ", ".join(str(p) for p in zero_set(coefficient, states, box)) or "somewhere"
                notes.append(f"{state} enters {z} with coefficient {sympy.sstr(coefficient)}, which vanishes at "
                             f"{vanish}: {state} cannot be recovered there")
    if pending and injective is True:
        injective = None  # no closed form: one-to-one-ness not decided symbolically
    return solved, leftover, manifold, injective, tuple(notes)


def _one_to_one_in(expr, state, states, box: Box, z_of_x) -> bool:
    """Whether z = expr is strictly monotone in ``state`` over its domain interval.

    Other xi/eta symbols in ``expr`` are held at their values at a few sample points. A
    function that is not monotone takes one value at two states: the map is not one-to-one.
    """
    index = list(states).index(state)
    grid = np.linspace(box.low[index], box.high[index], 801)
    others = sorted(expr.free_symbols - {state}, key=str)
    anchors = box.sample(4, seed=37)
    for anchor in anchors:
        values_at = {v: float(numeric([z_of_x[v]], states)(anchor[None, :])[0][0]) for v in others if v in z_of_x}
        if len(values_at) != len(others):
            return False
        function = sympy.lambdify([state], expr.subs(values_at), modules="numpy")
        with np.errstate(all="ignore"):
            values = np.broadcast_to(np.asarray(function(grid), dtype=float), grid.shape)
        steps = np.diff(values)
        if not np.all(np.isfinite(values)) or not (np.all(steps > 0) or np.all(steps < 0)):
            return False
    return True


def _branches_on_box(expr, z, state, states, box: Box, z_of_x) -> list[sympy.Expr]:
    """Solutions of z = expr for ``state`` that reproduce every sample point of the domain.

    ``z_of_x`` maps every xi/eta symbol to its expression in x, so a candidate solution (which
    may use other xi/eta symbols and states) can be evaluated at the sampled points. A branch
    counts only if it is finite on the whole box (its denominator has no zero there).
    """
    try:
        solutions = sympy.solve(sympy.Eq(z, expr), state)
    except (NotImplementedError, ValueError, TypeError):
        return []
    points = box.sample(200, seed=29)
    truth = points[:, list(states).index(state)]
    symbols = list(z_of_x)
    z_values = numeric([z_of_x[v] for v in symbols], states)(points)
    hits = []
    for solution in solutions:
        free = sorted(solution.free_symbols, key=str)
        if state in free or not set(free) <= set(states) | set(symbols):
            continue
        columns = [z_values[symbols.index(v)] if v in symbols else points[:, list(states).index(v)] for v in free]
        function = sympy.lambdify(free, solution, modules="numpy")
        with np.errstate(all="ignore"):
            values = np.broadcast_to(np.asarray(function(*columns), dtype=complex), truth.shape)
        if not np.all(np.abs(values - truth) < 1e-7 * (1 + np.abs(truth))):
            continue
        denominator = sympy.fraction(sympy.together(solution))[1].subs(z_of_x)
        if not denominator.is_number and zero_set(denominator, states, box):
            continue
        hits.append(solution)
    return hits


def internal_dynamics_in_x(problem: Problem, eta: Sequence[sympy.Expr]) -> list[sympy.Expr]:
    """q in the original coordinates: d/dt eta = L_f eta + L_g eta u (u appears for m > 1)."""
    states, inputs = problem.states, problem.inputs
    return [tidy(lie_derivative(e, problem.f, states) + sum(
        lie_derivative(e, problem.g[:, j], states) * u for j, u in enumerate(inputs))) for e in eta]


def h_only_shift(q_xi: Sequence[sympy.Expr], eta: Sequence[sympy.Expr], xi: Sequence[sympy.Expr],
                 xi_symbols: Sequence[sympy.Symbol], eta_symbols: Sequence[sympy.Symbol]) -> list[sympy.Expr] | None:
    """eta~ = eta - sum_{k<r} c_k xi_k with eta~' free of xi_2..xi_r (Byrnes-Isidori form).

    With q(eta, xi) = F_eta eta + sum_j F_j xi_j + ..., the recursion c_(r-1) = F_r,
    c_(k-1) = F_k + F_eta c_k removes every xi_j, j >= 2. It is exact when F_eta and F_j
    (j >= 2) are constant (linear internal dynamics in those directions); otherwise None.
    """
    r = len(xi)
    if r == 1:
        return list(eta)
    F_eta = sympy.Matrix(q_xi).jacobian(eta_symbols)
    F = [sympy.Matrix(q_xi).diff(z) for z in xi_symbols]
    if all(entry == 0 for M in F[1:] for entry in M):
        return list(eta)  # already sees xi_1 = h only
    parts = [F_eta] + F[1:]
    if any(entry.free_symbols for M in parts for entry in M):
        return None
    c: list[sympy.Matrix] = [sympy.zeros(len(eta), 1) for _ in range(r + 1)]  # c[1..r], c[r] = 0
    for k in range(r, 1, -1):  # c_(k-1) = F_k + F_eta c_k
        c[k - 1] = F[k - 1] + F_eta * c[k]
    shifted = sympy.Matrix(eta) - sum((c[k] * xi[k - 1] for k in range(1, r)), sympy.zeros(len(eta), 1))
    return [tidy(e) for e in shifted]


def sees_only_h(q_phi: Sequence[sympy.Expr], phi_symbols: Sequence[sympy.Symbol],
                leftover: Sequence[sympy.Symbol], manifold: Sequence[sympy.Expr]) -> bool:
    """True when q depends on phi only through phi_1 = h (then l_phi does not grow with gamma).

    A leftover state in q counts as seen through h only if the one manifold equation it appears
    in is the one of xi_1 = h (``manifold[0]`` when xi_1 was not solved); any other makes q
    depend on the derivatives of h, i.e. on phi_2.. .
    """
    if any(q.free_symbols & set(phi_symbols[1:]) for q in q_phi):
        return False
    used = set().union(*(q.free_symbols for q in q_phi)) & set(leftover)
    for state in used:
        equations = [e for e in manifold if state in e.free_symbols]
        if any(e.free_symbols & set(phi_symbols[1:]) for e in equations):
            return False
    return True
