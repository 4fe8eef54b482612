"""Certification for nonlinear zero dynamics (polynomial, or recast to polynomial), by SOS.

Order of work (each step can end the search with a verdict):

1. structure: the zero dynamics must have an equilibrium for some mu >= 0 (none: ``refuted``);
   an equilibrium on the singular set or where x -> (phi, eta) is singular cannot be certified;
2. fixed input (Def. 3): the mu_e >= 0 whose equilibrium has the fastest linearised decay, then a
   polynomial V (degree 2, then 4) with V >= eps |e|^2 and -V' >= eps |e|^2 on the domain
   (Putinar multipliers for the domain's polynomial constraints), and the largest sublevel set
   {V <= rho} inside the domain (bisection with a re-used compiled program);
3. positive feedback (Def. 4) with the user's ``[feedback] kappa`` when it is polynomial.

Every candidate passes the SOS engine's sound Gram test and then ``certify.verification``
(dense sampling and an ipopt falsification search) before it is called ``certified``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy

from certify import verification
from certify.certificate import Certificate
from certify.errors import CertifyError
from certify.normal_form import NormalForm
from certify.sos import Polynomial, SOSProgram
from certify.symbolic import _SimplifyTimeout, _time_limit, numeric, tidy
from certify.zero_dynamics import MU, ZeroDynamics

TIME_LIMIT = 60.0
GRAM_MARGIN = 1e-6
EPSILON = 1e-3
"""Decay and positivity margins: V >= EPSILON |e|^2 and -V' >= EPSILON |e|^2 on the region."""


@dataclass(frozen=True)
class Equilibrium:
    mu_e: float
    eta_e: np.ndarray
    decay: float  # -max Re(eig(Jacobian))
    jacobian_eigenvalues: np.ndarray


def certify_nonlinear(nf: NormalForm, zd: ZeroDynamics, say) -> Certificate:
    problem = nf.problem
    base = {"problem": problem.name,
            "zero_dynamics": {"kind": "nonlinear", "eta": [str(s) for s in zd.eta],
                              "q": [sympy.sstr(q) for q in zd.q], "manifold": [sympy.sstr(e) for e in zd.manifold],
                              "leftover_states": [str(s) for s in zd.leftover]}}
    if nf.multi_input:
        return Certificate(verdict="inconclusive", condition="closed-loop", method="none",
                           reason="several inputs with nonlinear dynamics: the closed-loop condition (Def. 6) needs "
                                  "the filter's policy in closed form; the declared filter (a QP"
                                  + (" with a CLF" if problem.filter.clf is not None else "") + ") is checked by "
                                  "simulation instead (certify simulate / the validation section); a certificate "
                                  "would need an explicit feedback for the free inputs", **base)
    equilibria = _equilibria(nf, zd, say)
    if equilibria == "none":
        return Certificate(verdict="refuted", condition="fixed-input", method="structure",
                           reason="not minimum phase: the CBF zero dynamics " + _q_text(zd) + " have no equilibrium "
                                  "for any mu >= 0 (sympy.solve finds no solution of q = 0 on the zero-dynamics "
                                  "manifold), so the internal state cannot converge under any filter that keeps the "
                                  "barrier constraint",
                           proof={"equations": [sympy.sstr(e) for e in (*zd.q, *zd.manifold)],
                                  "solution_set": "empty"}, **base)
    blocked = _structural_block(nf, zd, equilibria)
    if blocked:
        return Certificate(verdict="inconclusive", condition="fixed-input", method="structure", reason=blocked,
                           **base)
    if zd.leftover:
        return Certificate(verdict="inconclusive", condition="fixed-input", method="none",
                           reason=f"the zero dynamics keep the states {', '.join(map(str, zd.leftover))} tied to mu by "
                                  "manifold equations; recasting them is not supported for this problem", **base)
    candidates = [e for e in equilibria if e.decay > 0]
    if not candidates:
        return Certificate(verdict="inconclusive", condition="fixed-input", method="linearisation",
                           reason="no equilibrium of the zero dynamics with a constant mu >= 0 has a Hurwitz "
                                  "linearisation on the domain, so no fixed-input certificate exists there; a "
                                  "positive feedback kappa(eta) would be needed", **base)
    best = max(candidates, key=lambda e: e.decay)
    say(f"{problem.name}: fixed input mu_e = {best.mu_e:.4g}, eta_e = {np.round(best.eta_e, 6).tolist()}, "
        f"linearised decay {best.decay:.4g}")
    for degree in (2, 4):
        found = _fixed_input_sos(nf, zd, best, degree, say)
        if found is not None:
            return found.with_(**{k: v for k, v in base.items() if k != "problem"})
    return Certificate(verdict="inconclusive", condition="fixed-input", method="sos-fixed-input",
                       reason=f"the equilibrium eta_e = {np.round(best.eta_e, 6).tolist()} under mu_e = {best.mu_e:.4g} is "
                              "locally exponentially stable (linearisation), but no SOS Lyapunov function of degree "
                              "2 or 4 was certified on the domain: try a smaller domain or a higher degree", **base)


def _q_text(zd: ZeroDynamics) -> str:
    text = ", ".join(f"{s}' = {sympy.sstr(q)}" for s, q in zip(zd.eta, zd.q))
    if zd.manifold:
        text += " (with " + ", ".join(f"{sympy.sstr(e)} = 0" for e in zd.manifold) + ")"
    return text


# ----------------------------------------------------------------------------------------
# equilibria


def _mu_range(nf: NormalForm) -> tuple[float, float]:
    """mu values whose manifold point h = Gamma_1 mu lies in the domain (h sampled over the box)."""
    points = nf.box.sample(4000, seed=41)
    h = numeric([nf.problem.h], nf.states)(points)[0]
    h_max = float(np.nanmax(h)) if np.isfinite(h).any() else 10.0
    return 0.0, max(h_max, 0.0) / float(nf.cascade.Gamma[0])


def _equilibria(nf: NormalForm, zd: ZeroDynamics, say) -> list[Equilibrium] | str:
    """Equilibria of the zero dynamics for mu on a grid of [0, mu_max], or "none" if there are none."""
    unknowns = list(zd.eta) + list(zd.leftover)
    equations = [sympy.numer(sympy.together(e)) for e in (*zd.q, *zd.manifold)]
    try:
        with _time_limit(5.0):
            solutions = sympy.solve(equations, unknowns + [MU], dict=True)
    except (_SimplifyTimeout, NotImplementedError, ValueError, TypeError):
        solutions = None
    if solutions == []:
        return "none"
    low, high = _mu_range(nf)
    grid = np.linspace(low, high, 41)[1:] if high > low else np.array([1.0])
    J = sympy.Matrix(zd.q).jacobian(zd.eta)
    found = []
    if not zd.leftover:
        branches = _branches(zd, solutions)
        for mu_value in grid:
            for branch in branches:
                try:
                    eta_e = np.array([complex(branch[s].subs(MU, mu_value)) for s in zd.eta])
                except (TypeError, KeyError):
                    continue
                if np.max(np.abs(eta_e.imag)) > 1e-9 or not np.all(np.isfinite(eta_e.real)):
                    continue
                eta_e = eta_e.real
                Jv = np.array(J.subs(dict(zip(zd.eta, eta_e)) | {MU: mu_value}), dtype=float)
                eig = np.linalg.eigvals(Jv)
                found.append(Equilibrium(float(mu_value), eta_e, float(-eig.real.max()), eig))
    else:
        found = [Equilibrium(float("nan"), np.array([]), float("nan"), np.array([]))]
    say(f"{nf.problem.name}: {len(found)} equilibrium candidate(s) for mu in [{low:.3g}, {high:.3g}]")
    return found


def _branches(zd: ZeroDynamics, solutions) -> list[dict]:
    """Isolated solution branches eta_e(mu) from sympy.solve (mu free)."""
    branches = []
    for solution in solutions or []:
        if MU in solution or not all(s in solution for s in zd.eta):
            continue  # a branch that fixes mu, or a continuum of equilibria (not isolated)
        branch = {s: solution[s] for s in zd.eta}
        if any(v.free_symbols - {MU} for v in branch.values()):
            continue
        branches.append(branch)
    return branches


def _structural_block(nf: NormalForm, zd: ZeroDynamics, equilibria) -> str | None:
    """Why no certificate can be claimed (singular set at the equilibria), or None."""
    if not zd.leftover:
        return None
    unknowns = list(zd.eta) + list(zd.leftover) + [MU]
    equations = [sympy.numer(sympy.together(e)) for e in (*zd.q, *zd.manifold)]
    try:
        with _time_limit(5.0):
            solutions = sympy.solve(equations, unknowns, dict=True)
    except (_SimplifyTimeout, NotImplementedError, ValueError, TypeError):
        return None
    if not solutions:
        return None
    singular = [p for p, inside in zip(nf.singular_set.equations, nf.singular_set.in_safe_set) if inside]
    solutions = [s for s in solutions if _admissible(nf, s)]
    if not solutions:
        return None
    texts = []
    on_singular = True
    for solution in solutions:
        texts.append(", ".join(f"{k} = {sympy.sstr(v)}" for k, v in solution.items()))
        values = {s: solution.get(s) for s in nf.states if s in solution}
        hits = False
        for equation in singular:
            state, _, value = equation.partition(" = ")
            symbol = next((s for s in nf.states if str(s) == state), None)
            if symbol is not None and symbol in values and sympy.simplify(values[symbol] - _number(value)) == 0:
                hits = True
        on_singular = on_singular and hits
        free = set(unknowns) - set(solution)
        if free & set(zd.eta):
            texts[-1] += f" ({', '.join(map(str, sorted(free & set(zd.eta), key=str)))} free: not isolated)"
    if singular and on_singular:
        return ("every equilibrium of the zero dynamics (" + "; ".join(texts) + ") lies on the singular set "
                f"{', '.join(singular)} where L_g L_f^(r-1) h = 0: the relative degree is lost there, so the "
                "normal form and the filter's authority over h fail exactly where the internal state would have "
                "to settle, and no certificate may claim a region containing it. A user feedback kappa that "
                "drives theta to 0 (as the paper's theta_d(eta) does at eta = 0) inherits this; simulation "
                "(certify simulate --controller minphase) shows the behaviour instead")
    return None


def _admissible(nf: NormalForm, solution: dict) -> bool:
    """mu >= 0 and every state fixed by the solution inside the domain box."""
    mu = solution.get(MU)
    if mu is not None and mu.is_number and float(mu) < 0:
        return False
    index = {s: i for i, s in enumerate(nf.states)}
    for state, value in solution.items():
        if state in index and value.is_number:
            i = index[state]
            if not (nf.box.low[i] - 1e-12 <= float(value) <= nf.box.high[i] + 1e-12):
                return False
    return True


def _number(text: str) -> sympy.Expr:
    from certify.expressions import parse_expression

    return parse_expression(text, {}, key="singular set")


# ----------------------------------------------------------------------------------------
# SOS certificates


def _region_constraints(nf: NormalForm, zd: ZeroDynamics, eq: Equilibrium, names) -> tuple[list[Polynomial], list[str]]:
    """Domain bounds (and constraints) in the shifted coordinates e = eta - eta_e, as g(e) >= 0."""
    xi_on = nf.cascade.T.inv() * nf.cascade.Gamma * sympy.Float(eq.mu_e)
    e_symbols = [sympy.Symbol(n, real=True) for n in names]
    shift = {s: e + sympy.Float(c) for s, e, c in zip(zd.eta, e_symbols, eq.eta_e)}
    state_of = {s: tidy(expr.subs(dict(zip(nf.xi_symbols, xi_on))).subs(shift))
                for s, expr in nf.inversion.solved.items()}
    constraints, described = [], []
    for state, (lo, hi) in nf.problem.bounds.items():
        expr = state_of.get(state)
        if expr is None:
            continue
        g = sympy.expand((expr - lo) * (hi - expr))
        if not g.free_symbols:
            if float(g) < 0:
                raise CertifyError(f"the equilibrium has {state} = {float(expr):.4g} outside the domain [{lo}, {hi}]")
            continue
        constraints.append(Polynomial.from_sympy(g, e_symbols))
        described.append(f"{sympy.sstr(lo)} <= {state} <= {sympy.sstr(hi)}")
    for c in nf.problem.constraints:
        g = sympy.expand(c.subs(state_of))
        if g.free_symbols:
            constraints.append(Polynomial.from_sympy(g, e_symbols))
            described.append(f"{sympy.sstr(g)} >= 0")
    return constraints, described


def _fixed_input_sos(nf: NormalForm, zd: ZeroDynamics, eq: Equilibrium, degree: int, say) -> Certificate | None:
    names = tuple(f"e{i + 1}" for i in range(len(zd.eta)))
    e_symbols = [sympy.Symbol(n, real=True) for n in names]
    shift = {s: e + sympy.Float(c) for s, e, c in zip(zd.eta, e_symbols, eq.eta_e)}
    try:
        flow = [Polynomial.from_sympy(sympy.expand(q.subs(MU, sympy.Float(eq.mu_e)).subs(shift)), e_symbols)
                for q in zd.q]
    except CertifyError as error:
        say(f"{nf.problem.name}: zero dynamics not polynomial ({error})")
        return None
    box, described = _region_constraints(nf, zd, eq, names)
    e = Polynomial.variables_of(names)
    zero = Polynomial.zero(names)
    norm2 = sum((x * x for x in e), zero)

    prog = SOSProgram(names, margin=GRAM_MARGIN, name=f"fixed-input V degree {degree}")
    basis = np.vstack([row for row in _monomials(len(names), degree // 2) if row.sum() >= 1])
    V, _ = prog.sos_poly(basis, name="V")
    prog.add_sos(V - EPSILON * norm2, basis=basis, name="V_positive")
    V_dot = sum((V.diff(n) * f for n, f in zip(names, flow)), zero)
    # Putinar on the domain, with multipliers that vanish at e = 0 (basis degree >= 1): the decrease
    # condition is zero there, so constant terms in s_i would make it infeasible under a Gram margin.
    decrease = -V_dot - EPSILON * norm2
    for i, g in enumerate(box):
        s_i, _ = prog.sos_poly(max(degree, 2), min_degree=2, name=f"s{i}")
        decrease = decrease - s_i * g
    prog.add_sos(decrease, name="V_decrease")
    # normalise: trace of V's quadratic part = number of states (any positive scale would do)
    quad = sum((V.diff(n).diff(n) for n in names), zero)
    prog.add_equal(quad, Polynomial.constant(2.0 * len(names), names))
    result = prog.solve(time_limit=TIME_LIMIT)
    say(f"{nf.problem.name}: SOS for V of degree {degree}: {result.status} ({result.solver_status}, "
        f"{result.solve_time:.2f} s)")
    if not result.feasible:
        return None
    V_num = result.value(V)
    rho = _largest_sublevel(V_num, box, names, say, nf.problem.name) if box else float("inf")
    V_sym = V_num.to_sympy([sympy.Symbol(n) for n in names])
    checks = verification.check_lyapunov(V_num, flow, box, names, rho, EPSILON)
    say(f"{nf.problem.name}: verification: sampled max margin {checks['max_sampled_margin']:.3g}, "
        f"falsification min {checks['falsification_min']:.3g}")
    if not checks["passed"]:
        return Certificate(problem=nf.problem.name, verdict="inconclusive", condition="fixed-input",
                           method="sos-fixed-input", reason="an SOS certificate was found but failed independent "
                           f"re-verification ({checks['failure']}); not claimed", verification=checks)
    alphas = verification.alpha_constants(V_num, flow, names, box, rho, EPSILON)
    eta_text = ", ".join(f"{s} - ({c:.6g})" for s, c in zip(zd.eta, eq.eta_e))
    region_text = ("the domain " + "; ".join(described) + (f", within V <= {rho:.4g}" if np.isfinite(rho) else "")
                   if box else "all of R^N")
    return Certificate(
        problem=nf.problem.name, verdict="certified", condition="fixed-input", method="sos-fixed-input",
        reason=(f"with the constant virtual input mu_e = {eq.mu_e:.6g} the zero dynamics " + _q_text(zd) +
                f" have the equilibrium eta_e = {np.round(eq.eta_e, 6).tolist()}, and the degree-{degree} polynomial V "
                f"(in e = eta - eta_e) decreases at rate >= {EPSILON:g} |e|^2 on {region_text}: every state of the "
                "zero dynamics starting there converges to eta_e (Def. 3, regional), and with a fixed mu the "
                "CBF-filtered system stays bounded for every gamma (Theorem 1's proof needs no gamma condition)"),
        mu_e=eq.mu_e, eta_e=eq.eta_e.tolist(),
        kappa={"kind": "constant", "expression": f"{eq.mu_e:.12g}", "mu_e": eq.mu_e},
        V={"kind": "polynomial", "variables": list(names), "shift": {n: float(c) for n, c in zip(names, eq.eta_e)},
           "expression": sympy.sstr(V_sym), "polynomial": V_num.to_dict(), "degree": degree},
        constants=alphas,
        region={"kind": "sublevel" if np.isfinite(rho) else "global", "rho": rho if np.isfinite(rho) else None,
                "description": region_text, "constraints": [g.to_dict() for g in box]},
        proof={"sos": result.certificate_data(), "flow": [f.to_dict() for f in flow], "epsilon": EPSILON},
        verification=checks | {"sos": result.verification.to_json() if result.verification else None})


def _monomials(nvars: int, max_degree: int) -> np.ndarray:
    from certify.sos import monomials

    return monomials(nvars, max_degree)


def _largest_sublevel(V: Polynomial, box: list[Polynomial], names, say, label: str) -> float:
    """Largest rho with {V <= rho} inside the box: V - rho + s_i g_i SOS for each face (g_i <= 0 outside)."""
    prog = SOSProgram(names, margin=GRAM_MARGIN, name="largest sublevel set")
    rho = prog.parameter("rho", 1.0)
    for g in box:
        # deg s = deg V - deg g (even): a higher degree would put -s's top part into V - rho + s g.
        s, _ = prog.sos_poly(max(0, V.degree - g.degree) // 2 * 2)
        prog.add_sos(V - rho + s * g)

    def ok(value: float) -> bool:
        prog.set_parameters(rho=value)
        return prog.solve(time_limit=TIME_LIMIT).feasible

    low, high = 0.0, 1.0
    while ok(high) and high < 1e8:
        low, high = high, high * 2
    for _ in range(25):
        if high - low <= 0.01 * max(low, 1e-9):
            break
        middle = (low + high) / 2
        if ok(middle):
            low = middle
        else:
            high = middle
    say(f"{label}: largest certified sublevel set V <= {low:.4g}")
    return low
