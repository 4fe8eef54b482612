"""Certification for nonlinear zero dynamics (polynomial, or recast to polynomial), by SOS.

Order of work (each step can end the search with a verdict):

1. structure: the zero dynamics must have an equilibrium for some mu >= 0 (none: ``refuted``);
   an equilibrium on the singular set or where x -> (phi, eta) is singular cannot be certified;
2. fixed input (Def. 3): the mu_e >= 0 whose equilibrium has the fastest linearised decay, then a
   polynomial V (degree 2, then 4) with V >= eps |e|^2 and -V' >= eps |e|^2 on the domain
   (Putinar multipliers for the domain's polynomial constraints), and the largest sublevel set
   {V <= rho} inside the domain (bisection with a re-used compiled program);
3. positive feedback (Def. 4) with the user's ``[feedback] kappa`` when it is polynomial.

Every candidate passes the SOS engine's sound Gram test and then ``certify.synthesis.falsification``
(dense sampling and an ipopt falsification search) before it is called ``certified``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy


from certify.model.certificate import Certificate
from certify.errors import CertifyError
from certify.analysis.normal_form import NormalForm

from certify.analysis.symbolic import _SimplifyTimeout, _time_limit, numeric, tidy
from certify.model.problem import GAMMA as GAMMA_SYMBOL
from certify.synthesis.kappa import gamma_scaling, kappa_expression, with_kappa_origin
from certify.synthesis.lipschitz import lipschitz_phi
from certify.synthesis.feedback import designed_feedback, user_feedback
from certify.synthesis.kappa_alternation import escalated_feedback
from certify.synthesis.refutation_nonlinear import comparison_certificate, unstable_certificate
from certify.synthesis.sector_lmi import global_sector_certificate
from certify.synthesis.exact_equilibrium import equilibrium_record, rational_equilibrium
from certify.synthesis.settings import Search
from certify.analysis.zero_dynamics import MU, ZeroDynamics



@dataclass(frozen=True)
class Equilibrium:
    """An equilibrium of the zero dynamics under the constant input mu_e.

    ``mu_exact`` and ``eta_exact`` are the same point as exact sympy numbers (mu_e rational, eta_e
    rational or algebraic) when q(eta, mu_e) = 0 was solved exactly over the rationals; then the
    flow is shifted exactly and no rounding of the equilibrium enters the SOS identities.
    """

    mu_e: float
    eta_e: np.ndarray
    decay: float  # -max Re(eig(Jacobian))
    jacobian_eigenvalues: np.ndarray
    mu_exact: sympy.Expr | None = None
    eta_exact: tuple[sympy.Expr, ...] | None = None
    grid_mu: float | None = None  # the mu of the search grid; mu_e differs by < 1e-7 when moved onto an exact point

    @property
    def shift_point(self):
        """eta_e for the shift of the flow: exact when known, else the float point."""
        return self.eta_exact if self.eta_exact is not None else self.eta_e

    @property
    def mu_value(self) -> sympy.Expr:
        """mu_e as a sympy number: exact when known."""
        return self.mu_exact if self.mu_exact is not None else sympy.Float(self.mu_e)


def certify_nonlinear(nf: NormalForm, zd: ZeroDynamics, say) -> Certificate:
    """The verdict for nonlinear zero dynamics, with the kappa's origin recorded (``with_kappa_origin``)."""
    refusal: list[str] = []
    certificate = _search(nf, zd, say, refusal)
    return with_kappa_origin(certificate, nf, refused=refusal[0] if refusal else None)


def _search(nf: NormalForm, zd: ZeroDynamics, say, refusal: list[str]) -> Certificate:
    """The order of work of the module docstring; a refused [feedback] kappa's reason goes to ``refusal``."""
    problem = nf.problem
    search = Search(problem.synthesis)
    base = {"problem": problem.name,
            "zero_dynamics": {"kind": "nonlinear", "eta": [str(s) for s in zd.eta],
                              "q": [sympy.sstr(q) for q in zd.q], "manifold": [sympy.sstr(e) for e in zd.manifold],
                              "leftover_states": [str(s) for s in zd.leftover]}}
    if nf.multi_input:  # Def. 6: certify's design of the free input directions (certify.synthesis.mimo_policy)
        from certify.synthesis.mimo_policy import certify_designed_policy

        return certify_designed_policy(nf, zd, say, base)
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
    if not candidates:  # no locally exponentially stable equilibrium: try a comparison refutation first
        refuted = comparison_certificate(zd, say, problem.name, base) or unstable_certificate(zd, say, problem.name, base)
        if refuted is not None:
            return refuted
    attempts = []
    if candidates:
        found, tried = _fixed_input_choice(nf, zd, candidates, say, search)
        if found is None:
            found = global_sector_certificate(nf, zd, max(candidates, key=lambda e: e.decay), say, base)
            if found is not None:
                return _guard_singular(nf, found, say)
        if found is not None:
            return _guard_singular(nf, found.with_(**{k: v for k, v in base.items() if k != "problem"}), say)
        attempts.append(tried)
    else:
        attempts.append("fixed input: no equilibrium with a constant mu >= 0 has a Hurwitz linearisation on the domain")
    anchor = max(equilibria, key=lambda e: e.decay) if equilibria else None
    domain = _eta_domain(nf, zd, anchor) if anchor is not None else _coordinate_domain(nf, zd)
    if problem.kappa is not None:
        found, why = user_feedback(nf, zd, domain, say, search)
        if found is not None:
            refusal.extend([why] if why else [])
            return _guard_singular(nf, found.with_(**{k: v for k, v in base.items() if k != "problem"}), say)
        attempts.append(f"the given [feedback] kappa: {why}")
        refusal.append(why)
    found = designed_feedback(nf, zd, equilibria, domain, say, search)
    found = escalated_feedback(nf, zd, equilibria, domain, found, say, search)  # [synthesis] kappa_alternations
    if found is not None:
        return _guard_singular(nf, found.with_(**{k: v for k, v in base.items() if k != "problem"}), say)
    attempts.append("a designed polynomial kappa (square of the linearised LQR feedback): no certificate")
    condition = "positive-feedback" if len(attempts) > 1 else "fixed-input"
    return Certificate(verdict="inconclusive", condition=condition, method="sos",
                       reason="nothing certified with the settings tried: " + "; ".join(attempts) +
                              ". Next: a smaller [domain], a higher degree ([synthesis] v_degree), or a [feedback] "
                              "kappa (" + search.summary() + ")", **base)


def _fixed_input_choice(nf: NormalForm, zd: ZeroDynamics, candidates: list[Equilibrium], say, search: Search):
    """(certificate or None, what was tried): the fixed-input search (Def. 3) and the choice of mu_e.

    mu_e = 0 comes first: when its equilibrium has a global certificate, no other input is needed
    (the filter then only has to keep h at 0 on the manifold). Otherwise the equilibrium with the
    fastest linearised decay is tried (as before issue 14), and the certificate says why mu_e = 0 was
    not taken; a regional certificate at mu_e = 0 is kept only when the fastest one finds none.
    """
    at_zero = next((e for e in candidates if e.mu_e == 0.0 or e.grid_mu == 0.0), None)  # or moved by < 1e-7 from 0
    positive = [e for e in candidates if e is not at_zero]
    best = max(positive, key=lambda e: e.decay) if positive else at_zero  # as before issue 14: mu_e > 0
    regional_at_zero, why_not_zero = None, "mu_e = 0 has no locally exponentially stable equilibrium in the domain"
    if at_zero is not None:
        found = _fixed_input_at(nf, zd, at_zero, say, search)
        if found is not None and found.region.get("kind") == "global":
            return found, ""
        regional_at_zero = found
        why_not_zero = ("mu_e = 0: only a regional certificate" if found is not None
                        else f"mu_e = 0: no SOS V of degree {' or '.join(map(str, search.v_degrees))} was certified")
    if best is not at_zero:
        found = _fixed_input_at(nf, zd, best, say, search)
        if found is not None:
            reason = f"{found.reason}. mu_e = {best.mu_e:.6g} (the fastest linearised decay) was chosen because {why_not_zero}"
            return found.with_(reason=reason, notes=[*found.notes, f"choice of mu_e: {why_not_zero}"]), ""
    if regional_at_zero is not None:
        return regional_at_zero, ""
    return None, (f"fixed input: the equilibrium eta_e = {np.round(best.eta_e, 6).tolist()} under mu_e = "
                  f"{best.mu_e:.4g} is locally exponentially stable, but no SOS V of degree "
                  f"{' or '.join(map(str, search.v_degrees))} was certified")


def _fixed_input_at(nf: NormalForm, zd: ZeroDynamics, eq: Equilibrium, say, search: Search) -> Certificate | None:
    eq = _made_exact(zd, eq)
    say(f"{nf.problem.name}: fixed input mu_e = {eq.mu_e:.4g}, eta_e = {np.round(eq.eta_e, 6).tolist()}"
        f"{' (exact)' if eq.eta_exact is not None else ''}, linearised decay {eq.decay:.4g}")
    for degree in search.degrees("fixed input"):
        found = _fixed_input_sos(nf, zd, eq, degree, say, search)
        if found is not None:
            return found
    return None


def _made_exact(zd: ZeroDynamics, eq: Equilibrium) -> Equilibrium:
    """eq with its exact point when q(eta, mu_e) = 0 solves exactly at mu_e read as the exact rational
    it is (so mu_e keeps its value): the solution nearest eta_e within 1e-9; else eq unchanged."""
    if eq.eta_exact is not None:
        return eq
    mu = sympy.Rational(eq.mu_e)
    for point in _exact_equilibria(zd, mu):
        values = np.array([complex(v) for v in point])
        if np.max(np.abs(values - eq.eta_e)) <= 1e-9 * max(1.0, float(np.abs(eq.eta_e).max(initial=0.0))):
            return Equilibrium(eq.mu_e, np.real(values), eq.decay, eq.jacobian_eigenvalues, mu_exact=mu,
                               eta_exact=point)
    return eq


def _guard_singular(nf: NormalForm, certificate: Certificate, say) -> Certificate:
    """A certificate whose region meets the singular set (L_g L_f^(r-1) h = 0) is not a certificate."""
    meets = _region_meets_singular_set(nf, certificate)
    if meets is None:
        return certificate
    say(f"{nf.problem.name}: certificate withdrawn: {meets}")
    return certificate.with_(verdict="inconclusive", method=certificate.method + "+singular-set",
                             reason=f"a certificate was found but its region meets the singular set, so it is not "
                                    f"claimed: {meets} (the relative degree is lost there and the filter has no "
                                    f"authority over h). Found: {certificate.reason}")


def _region_meets_singular_set(nf: NormalForm, certificate: Certificate) -> str | None:
    """Sample the certified region (on the zero-dynamics manifold) and look for L_g L_f^(r-1) h = 0.

    Exact at eta_e; in the region, a sampled |L_g L_f^(r-1) h| below 1e-9 of its maximum or, for one
    input, a sign change (a zero in between, by continuity) counts as meeting it.
    """
    from certify.model.expressions import parse_expression
    from certify.sos import Polynomial

    if all(entry.is_number and entry != 0 for entry in nf.LgLf):
        return None
    kappa = kappa_expression(certificate, nf)
    if kappa is None:
        return None
    kappa = kappa.subs(GAMMA_SYMBOL, sympy.Float(min(nf.cascade.gamma))) if kappa.has(GAMMA_SYMBOL) else kappa
    xi_on = nf.cascade.T.inv() * nf.cascade.Gamma * kappa
    state_of = [nf.inversion.solved[s].subs(dict(zip(nf.xi_symbols, xi_on))) for s in nf.states]
    lglf = [entry.subs(dict(zip(nf.states, state_of))) for entry in nf.LgLf]
    function = sympy.lambdify(list(nf.eta_symbols), lglf, modules="numpy")
    eta_e = np.array(certificate.eta_e, dtype=float)
    at_equilibrium = np.array(function(*eta_e), dtype=float)
    if np.all(np.abs(at_equilibrium) < 1e-12):
        return f"L_g L_f^(r-1) h = 0 at the equilibrium eta_e = {np.round(eta_e, 6).tolist()}"
    V = Polynomial.from_dict(certificate.V["polynomial"])
    names = {str(s): s for s in nf.eta_symbols}
    z_of = [parse_expression(text, names, key="V.z_of_eta") for text in certificate.V["z_of_eta"].values()]
    z_fun = sympy.lambdify(list(nf.eta_symbols), z_of, modules="numpy")
    z_e = np.array(certificate.V["z_e"], dtype=float)
    rng = np.random.default_rng(59)
    lows = np.array([nf.problem.bounds.get(s, (c - 5, c + 5))[0] if s in nf.states else c - 5
                     for s, c in zip(nf.eta, eta_e)], dtype=float)
    highs = np.array([nf.problem.bounds.get(s, (c - 5, c + 5))[1] if s in nf.states else c + 5
                      for s, c in zip(nf.eta, eta_e)], dtype=float)
    points = rng.uniform(lows, highs, size=(20000, len(eta_e)))
    with np.errstate(all="ignore"):
        w = np.column_stack([np.broadcast_to(np.asarray(v, dtype=float), (len(points),))
                             for v in z_fun(*points.T)]) - z_e
        inside = np.ones(len(points), dtype=bool)
        for g in certificate.region.get("constraints", []):
            inside &= Polynomial.from_dict(g).evaluate(w) >= 0
        if certificate.region.get("rho") is not None:
            inside &= V.evaluate(w) <= certificate.region["rho"]
        kept = points[inside]
        values = np.column_stack([np.broadcast_to(np.asarray(v, dtype=float), (len(kept),))
                                  for v in function(*kept.T)]) if len(kept) else np.zeros((0, 1))
    if not len(values):
        return None
    norms = np.linalg.norm(values, axis=1)
    if norms.min() <= 1e-9 * max(norms.max(), 1e-300):
        return f"L_g L_f^(r-1) h vanishes in the certified region (sampled min |.| = {norms.min():.3g})"
    if values.shape[1] == 1 and values[:, 0].min() < 0 < values[:, 0].max():
        return "L_g L_f^(r-1) h changes sign in the certified region, so it vanishes there"
    return None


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
    grid = np.concatenate([[0.0], grid])  # mu_e = 0 first: its equilibrium is solved exactly
    J = sympy.Matrix(zd.q).jacobian(zd.eta)
    found = []
    if not zd.leftover:
        branches = _branches(zd, solutions)
        equations_of = sympy.lambdify([list(zd.eta), MU], list(zd.q), modules="numpy")
        jacobian_of = sympy.lambdify([list(zd.eta), MU], J, modules="numpy")
        in_domain = _domain_test(nf, zd)
        for mu_value in grid:
            exact = _exact_equilibria(zd, sympy.Rational(mu_value)) if mu_value == 0 else []
            candidates = [np.array([complex(v) for v in point]) for point in exact]
            candidates += [np.array([complex(b[s].subs(MU, mu_value)) for s in zd.eta]) for b in branches]
            candidates += _numeric_roots(equations_of, mu_value, nf, zd)
            for eta_e in _distinct(candidates):
                if np.max(np.abs(np.imag(eta_e))) > 1e-9 or not np.all(np.isfinite(np.real(eta_e))):
                    continue
                eta_e = _polished(zd, np.real(eta_e), float(mu_value))
                if not in_domain(eta_e, float(mu_value)):
                    continue
                point = next((p for p in exact if np.allclose([complex(v) for v in p], eta_e, atol=1e-9)), None)
                mu_exact = sympy.Rational(mu_value) if point is not None else None
                if point is None or not all(v.is_Rational for v in point):
                    on_curve = rational_equilibrium(zd, eta_e, float(mu_value))
                    if on_curve is not None:  # mu_e moved by < 1e-7 along a rational curve of equilibria
                        mu_exact, point = on_curve.mu, on_curve.eta
                        eta_e = np.array([float(v) for v in point])
                mu_float = float(mu_exact) if mu_exact is not None else float(mu_value)
                eig = np.linalg.eigvals(np.array(jacobian_of(list(eta_e), mu_float), dtype=float))
                found.append(Equilibrium(mu_float, eta_e, float(-eig.real.max()), eig,
                                         mu_exact=mu_exact, eta_exact=point, grid_mu=float(mu_value)))
    else:
        found = [Equilibrium(float("nan"), np.array([]), float("nan"), np.array([]))]
    say(f"{nf.problem.name}: {len(found)} equilibrium candidate(s) for mu in [{low:.3g}, {high:.3g}]")
    return found


def _exact_equilibria(zd: ZeroDynamics, mu_value: sympy.Rational) -> list[tuple[sympy.Expr, ...]]:
    """Real solutions of the polynomial system q(eta, mu_value) = 0 over the rationals, as exact numbers.

    Rational or algebraic (radicals) points from sympy.solve within 5 s; [] when q is not polynomial,
    the solution set is not finite, or sympy cannot solve it in time (the numeric roots remain).
    """
    equations = [sympy.expand(q.subs(MU, mu_value)) for q in zd.q]
    if not all(e.is_polynomial(*zd.eta) for e in equations) or any(e.has(sympy.Float) for e in equations):
        return []
    try:
        with _time_limit(5.0):
            solutions = sympy.solve(equations, list(zd.eta), dict=True)
    except (_SimplifyTimeout, NotImplementedError, ValueError, TypeError):
        return []
    points = []
    for solution in solutions:
        point = tuple(solution.get(s) for s in zd.eta)
        if any(v is None or v.free_symbols or not v.is_real for v in point):
            continue
        points.append(point)
    return points


def _polished(zd: ZeroDynamics, eta_e: np.ndarray, mu_value: float) -> np.ndarray:
    """eta_e refined by Newton's method at 30 digits (mpmath) and rounded to doubles.

    The same equilibrium comes from sympy.solve (time-limited, so it may not finish under load) or
    from the numeric roots, a few ulps apart; polished, both give the same doubles, so a rerun's
    certificate does not depend on the machine's load. Unchanged if the refinement fails.
    """
    import mpmath

    try:
        with mpmath.workdps(30):
            q = sympy.lambdify(list(zd.eta), [e.subs(MU, sympy.Float(mu_value, 30)) for e in zd.q], modules="mpmath")
            root = mpmath.findroot(lambda *e: q(*e), [mpmath.mpf(float(v)) for v in eta_e])
            values = [root] if len(eta_e) == 1 else list(root)
            refined = np.array([float(v) for v in values])
    except (ValueError, TypeError, ZeroDivisionError, ArithmeticError):
        return eta_e
    return refined if np.all(np.isfinite(refined)) and np.max(np.abs(refined - eta_e)) < 1e-6 else eta_e


def _numeric_roots(equations_of, mu_value: float, nf: NormalForm, zd: ZeroDynamics) -> list[np.ndarray]:
    """Roots of q(eta, mu) = 0 from a few starting points in the domain (scipy.optimize.root)."""
    import scipy.optimize

    starts = np.random.default_rng(43).uniform(-1, 1, size=(6, len(zd.eta)))
    starts[0] = 0.0
    roots = []
    for start in starts:
        with np.errstate(all="ignore"):
            solution = scipy.optimize.root(lambda e: np.array(equations_of(list(e), mu_value), dtype=float), start)
        if solution.success and np.max(np.abs(solution.fun)) < 1e-10:
            roots.append(solution.x.astype(complex))
    return roots


def _distinct(points: list[np.ndarray]) -> list[np.ndarray]:
    kept: list[np.ndarray] = []
    for p in points:
        if all(np.max(np.abs(p - k)) > 1e-7 for k in kept):
            kept.append(p)
    return kept


def _domain_test(nf: NormalForm, zd: ZeroDynamics):
    """(eta_e, mu) -> whether the equilibrium's full state lies in the domain box.

    The state is x(xi, eta) at xi = T^-1 Gamma mu (the manifold phi = Gamma mu_e, as _eta_domain
    builds it) and eta = eta_e: every bounded state, those the CBF sees included (with h = x1 and
    x1 >= 1/10 in the domain, mu_e = 0 puts x1 = 0 outside it and is no candidate).
    """
    bounded = [(s, float(lo), float(hi)) for s, (lo, hi) in nf.problem.bounds.items() if s in nf.inversion.solved]
    if not bounded:
        return lambda eta_e, mu: True
    xi_on = nf.cascade.T.inv() * nf.cascade.Gamma * MU
    on = {x: e for x, e in zip(nf.xi_symbols, xi_on)}
    values = sympy.lambdify([list(zd.eta), MU], [nf.inversion.solved[s].subs(on) for s, _, _ in bounded],
                            modules="numpy")

    def inside(eta_e: np.ndarray, mu: float) -> bool:
        with np.errstate(all="ignore"):
            x = np.array(values(list(eta_e), mu), dtype=complex)
        if not np.all(np.isfinite(x)) or np.max(np.abs(x.imag), initial=0.0) > 1e-9:
            return True  # undecided here: _eta_domain decides it exactly for the candidate taken
        return all(lo - 1e-12 <= v <= hi + 1e-12 for v, (_, lo, hi) in zip(x.real, bounded))

    return inside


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
    from certify.model.expressions import parse_expression

    return parse_expression(text, {}, key="singular set")


# ----------------------------------------------------------------------------------------
# SOS certificates


def _eta_domain(nf: NormalForm, zd: ZeroDynamics, eq: Equilibrium):
    """The domain in eta on the manifold phi = Gamma mu_e: interval bounds and other constraints (>= 0)."""
    xi_on = nf.cascade.T.inv() * nf.cascade.Gamma * sympy.Float(eq.mu_e)
    state_of = {s: tidy(expr.subs(dict(zip(nf.xi_symbols, xi_on)))) for s, expr in nf.inversion.solved.items()}
    bounds, constraints, described = {}, [], []
    for state, (lo, hi) in nf.problem.bounds.items():
        expr = state_of.get(state)
        if expr is None:
            continue
        described.append(f"{sympy.sstr(lo)} <= {state} <= {sympy.sstr(hi)}")
        if not expr.free_symbols:
            if not float(lo) <= float(expr) <= float(hi):
                raise CertifyError(f"the equilibrium has {state} = {float(expr):.4g} outside the domain [{lo}, {hi}]")
            continue
        offset = expr.subs({s: 0 for s in zd.eta})
        if expr - offset in zd.eta:
            bounds[expr - offset] = (float(lo - offset), float(hi - offset))
        else:
            constraints.append((expr - lo) * (hi - expr))
    constraints += [c.subs(state_of) for c in nf.problem.constraints if c.subs(state_of).free_symbols]
    return bounds, constraints, described


def _coordinate_domain(nf: NormalForm, zd: ZeroDynamics):
    """The domain in eta without an equilibrium to place the manifold: the bounds of the states that are
    internal coordinates themselves (they do not depend on mu), as ``_eta_domain`` gives them."""
    bounds, described = {}, []
    for state, (lo, hi) in nf.problem.bounds.items():
        expr = nf.inversion.solved.get(state)
        if expr is not None and expr in zd.eta:
            bounds[expr] = (float(lo), float(hi))
            described.append(f"{sympy.sstr(lo)} <= {state} <= {sympy.sstr(hi)}")
    return bounds, [], described


def _fixed_input_sos(nf: NormalForm, zd: ZeroDynamics, eq: Equilibrium, degree: int, say,
                     search=None) -> Certificate | None:
    from certify.synthesis.lyapunov import lyapunov_certificate

    q = [qi.subs(MU, eq.mu_value) for qi in zd.q]
    bounds, constraints, described = _eta_domain(nf, zd, eq)
    try:
        found = lyapunov_certificate(q, zd.eta, eq.shift_point, bounds, constraints, degree, say, nf.problem.name,
                                     settings=search)
    except CertifyError as error:
        say(f"{nf.problem.name}: {error}")
        return None
    if found is None:
        return None
    rho = found.rho
    w_symbols = [sympy.Symbol(n) for n in found.names]
    region_text = ("the domain " + "; ".join(described) if described else "all of R^N") + (
        f", within V <= {rho:.4g}" if np.isfinite(rho) else "")
    recast_text = (" (recast exactly: " + "; ".join(found.recast_notes) + ")") if found.recast_notes else ""
    return Certificate(
        problem=nf.problem.name, verdict="certified", condition="fixed-input", method="sos-fixed-input",
        reason=(f"with the constant virtual input mu_e = {eq.mu_e:.6g} the zero dynamics " + _q_text(zd) +
                f" have the equilibrium eta_e = {np.round(eq.eta_e, 6).tolist()}, and the degree-{degree} polynomial V "
                f"(in w = z - z_e, z = {', '.join(found.z_of_eta.values())}) decreases at rate >= {found.epsilon:g} "
                f"|w|^2 on {region_text}{recast_text}: every state of the zero dynamics starting there converges to "
                f"eta_e (Def. 3, {'regional' if np.isfinite(rho) else 'global'}). This is a claim about the zero dynamics "
                "only: Theorem 1's cascade argument is global and does not carry over to a regional V, so whether "
                "the full state stays bounded is decided by the composite certificate of the gamma stage"),
        mu_e=eq.mu_e, eta_e=eq.eta_e.tolist(),
        kappa={"kind": "constant", "expression": f"{eq.mu_e:.12g}", "mu_e": eq.mu_e,
               "gamma_scaling": gamma_scaling(nf)},
        V={"kind": "polynomial", "variables": list(found.names), "z_of_eta": found.z_of_eta,
           "z_e": found.z_e.tolist(), "shift": {n: float(c) for n, c in zip(found.names, found.z_e)},
           "expression": sympy.sstr(found.V.to_sympy(w_symbols)), "polynomial": found.V.to_dict(), "degree": degree},
        constants=_alphas(found) | lipschitz_phi(nf, eq.eta_e, bounds, eq.mu_e),
        region={"kind": "sublevel" if np.isfinite(rho) else "global", "rho": rho if np.isfinite(rho) else None,
                "description": region_text, "constraints": [g.to_dict() for g in found.inequalities],
                "equalities": [e.to_dict() for e in found.equalities]},
        proof={"sos": found.sos_data, "flow": [f.to_dict() for f in found.flow], "denominator": found.denominator.to_dict(),
               "denominator_positive": found.denominator_proof,
               "multipliers": found.multipliers, "epsilon": found.epsilon, "sublevel": found.sublevel,
               "equilibrium": equilibrium_record(zd, eq.eta_exact, eq.mu_exact, eq.eta_e, eq.mu_e),
               "statement": "V - eps|w|^2 - sum l_k e_k and -(grad V . F) - eps|w|^2 - sum s_i g_i - sum m_k e_k are "
                            "SOS (F = D w', D > 0 proved on the region)"},
        verification=found.verification | {"sos": (found.sos_data or {}).get("format")})


def _alphas(found) -> dict:
    """alpha1..4 on the region: alpha1, alpha4 certified via eps; alpha2, alpha3 sampled (stated)."""
    from certify.synthesis.falsification import sample_region

    names = found.names
    points = sample_region(names, found.inequalities, found.V, found.rho,
                           radius=float(np.sqrt(found.rho / found.epsilon)) if np.isfinite(found.rho) else 5.0,
                           count=4000, seed=3)
    for e in found.equalities:
        points = points[np.abs(e.evaluate(points)) < 1e-2] if len(points) else points
    norms = np.sum(points**2, axis=1)
    keep = norms > 1e-8
    points, norms = points[keep], norms[keep]
    result = {"alpha1": found.epsilon, "alpha4": found.epsilon,
              "alpha_method": "alpha1, alpha4 certified (SOS with margin eps; alpha4 is for D V' with D the common "
                              "denominator); alpha2, alpha3 sampled on the region"}
    if len(points):
        V_values = found.V.evaluate(points)
        grad = np.stack([found.V.diff(n).evaluate(points) for n in names], axis=1)
        result.update(alpha2=float(np.max(V_values / norms)),
                      alpha3=float(np.max(np.linalg.norm(grad, axis=1) / np.sqrt(norms))), samples=int(len(points)))
    return result
