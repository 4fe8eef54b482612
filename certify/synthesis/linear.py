"""Linear zero dynamics eta' = A eta + b mu + d: exact LMI verdicts (paper Prop. 1 and its correction).

Fixed input (Def. 3): A Hurwitz gives a global quadratic V (exact rational LDL' checks).
Positive feedback (Def. 4): an unstable complex pair is stabilised by the saturated feedback
kappa = max(0, mu_e - K (eta - eta_e)) with a piecewise-quadratic V; a real eigenvalue >= 0 with
v'b >= 0 refutes. Several inputs (Def. 6): the closed-loop zero dynamics under the declared
filter's policy, plus the tool's own design of the input directions that do not enter mu.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import sympy

from certify.synthesis import lmi
from certify.synthesis.kappa import gamma_scaling, with_kappa_origin
from certify.model.certificate import Certificate
from certify.analysis.normal_form import NormalForm
from certify.analysis.symbolic import tidy
from certify.analysis.zero_dynamics import MU, ZeroDynamics

Progress = Callable[[str], None]


@dataclass(frozen=True)
class LinearZeroDynamics:
    """eta' = A eta + b mu + d (after any closed-loop policy), arrays of shapes (N, N), (N,), (N,)."""

    A: np.ndarray
    b: np.ndarray
    d: np.ndarray
    eta: tuple[str, ...]
    policy: str

    def to_json(self) -> dict:
        return {"kind": "linear", "eta": list(self.eta), "A": self.A.tolist(), "b": self.b.tolist(),
                "d": self.d.tolist(), "policy": self.policy}


# ----------------------------------------------------------------------------------------
# linear systems


def _arrays(zd: ZeroDynamics) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return (np.array(zd.A_eta, dtype=float), np.array(zd.b_mu, dtype=float).ravel(),
            np.array(zd.d_eta, dtype=float).ravel())


def certify_linear(nf: NormalForm, zd: ZeroDynamics, say: Progress) -> Certificate:
    """The verdict for linear zero dynamics, with the kappa's origin recorded (``with_kappa_origin``)."""
    return with_kappa_origin(_certify_linear(nf, zd, say), nf)


def _certify_linear(nf: NormalForm, zd: ZeroDynamics, say: Progress) -> Certificate:
    names = tuple(str(s) for s in zd.eta)
    if not nf.multi_input:
        A, b, d = _arrays(zd)
        return _linear_verdict(nf, LinearZeroDynamics(A, b, d, names, "single input"), say, "fixed-input")
    policies = closed_loop_policies(nf, zd)
    declared = policies[0]
    certificate = _linear_verdict(nf, declared, say, "closed-loop")
    alternatives = []
    for other in policies[1:]:
        alternative = _linear_verdict(nf, other, say, "closed-loop")
        alternatives.append({"policy": other.policy, "verdict": alternative.verdict, "reason": alternative.reason,
                             "zero_dynamics": other.to_json()})
    return certificate.with_(alternatives=alternatives)


def _reference_equilibrium_mu(nf: NormalForm) -> tuple[float, str]:
    """mu_e matching the reference's equilibrium: h(x_e) = Gamma_1 mu_e on the manifold, if h(x_e) >= 0."""
    spec = nf.problem.reference_lqr
    if spec is not None:
        h_e = float(nf.problem.h.subs(dict(zip(nf.states, spec.x_e))))
        if h_e >= 0:
            return h_e / float(nf.cascade.Gamma[0]), f"the reference's equilibrium x_e (h(x_e) = {h_e:g})"
    return 0.0, "mu_e = 0 (no reference equilibrium with h >= 0 given)"


def _linear_verdict(nf: NormalForm, lz: LinearZeroDynamics, say: Progress, condition: str) -> Certificate:
    """The verdict for eta' = A eta + b mu + d (paper Prop. 1, corrected by positive stabilisability).

    Long because it is the linear decision tree in one place: A Hurwitz (fixed input, a global
    LMI), a real eigenvalue >= 0 whose eigenvector refutes, else the saturated feedback; each
    branch builds and returns its certificate.
    """
    A, b, d, names = lz.A, lz.b, lz.d, lz.eta
    problem = nf.problem
    spectrum = np.linalg.eigvals(A)
    l_phi = float(np.linalg.norm(np.array(nf.linear.B_eta, dtype=float), 2))
    base = dict(problem=problem.name, zero_dynamics=lz.to_json())
    where = f" under the policy '{lz.policy}'" if nf.multi_input else ""
    if np.max(spectrum.real) < 0:
        say(f"{problem.name}: A_eta Hurwitz (eigenvalues {_eigs(spectrum)}): fixed-input LMI")
        V = lmi.lyapunov_lmi(A, names)
        if V is None:
            return Certificate(verdict="inconclusive", condition=condition, method="lmi-fixed-input",
                               reason="A_eta is Hurwitz but the Lyapunov LMI did not pass its exact re-check "
                                      "(ill-conditioned?): try rescaling the states", **base)
        mu_e, why = _reference_equilibrium_mu(nf)
        eta_e = lmi.equilibrium(A, b, d, mu_e)
        x_e = _state_at(nf, eta_e, mu_e)
        constants = _constants(V, l_phi)
        reason = (f"the zero dynamics{where} eta' = A_eta eta + b mu + d have A_eta Hurwitz (eigenvalues "
                  f"{_eigs(spectrum)}): for every constant mu_e >= 0 the internal state converges to "
                  f"eta_e = -A_eta^-1 (b mu_e + d), so the CBF-filtered system stays bounded for every gamma "
                  f"(Theorem 1, global; the fixed input needs no gamma condition). With {why}: mu_e = {mu_e:.6g}, "
                  f"eta_e = {_vec(eta_e)}" + (f", x_e = {_vec(x_e)}" if x_e is not None else ""))
        return Certificate(verdict="certified", condition="fixed-input" if not nf.multi_input else condition,
                           method="lmi-fixed-input", reason=reason, mu_e=mu_e, eta_e=eta_e.tolist(),
                           x_e=None if x_e is None else x_e.tolist(),
                           kappa={"kind": "constant", "expression": f"{mu_e:.12g}", "mu_e": mu_e,
                                  "holds_for_every_mu_e": True, "gamma_scaling": gamma_scaling(nf)},
                           V=V.to_json(), constants=constants,
                           region={"kind": "global", "description": "all of R^N (V is a global Lyapunov function "
                                                                   "of the zero dynamics for every mu_e >= 0)"},
                           proof={"lyapunov": "A'P + PA + alpha4 I < 0 and P > 0, checked in exact rational arithmetic"},
                           verification=_linear_verification(A, V), **base)
    refutation = lmi.refute(A, b, d)
    if refutation is not None:
        say(f"{problem.name}: refuted: {refutation.statement}")
        return Certificate(verdict="refuted", condition=condition, method="eigenvector-refutation",
                           reason=f"not minimum phase{where}: {refutation.statement}; {refutation.scope}",
                           proof={"eigenvalue": [refutation.eigenvalue.real, refutation.eigenvalue.imag],
                                  "left_eigenvector": list(refutation.left_eigenvector), "v_b": refutation.v_b,
                                  "v_d": refutation.v_d, "statement": refutation.statement,
                                  "scope": refutation.scope} | ({"left_eigenvector_imag": list(
                                      refutation.left_eigenvector_imag)} if refutation.left_eigenvector_imag else {}),
                           **base)
    say(f"{problem.name}: A_eta not Hurwitz ({_eigs(spectrum)}) and not refuted: saturated feedback")
    forced = lmi.forced_input(A, b, d)
    eta0 = None
    if problem.x0 is not None:
        eta0 = np.array([float(e.subs(dict(zip(nf.states, problem.x0)))) for e in nf.eta])
    if forced is not None:
        mu_e, v = forced
        eta_e = lmi.equilibrium(A, b, d, mu_e, near=eta0)
        opening = (f"A_eta has eigenvalues {_eigs(spectrum)}; the eigenvalue 0 has the left eigenvector v = {_vec(v)} "
                   f"with v'b = {float(v @ b):.6g} > 0 and v'd = {float(v @ d):.6g} < 0: d/dt(v'eta) = (v'b) mu + v'd, so "
                   f"equilibria exist only for mu_e = -v'd/v'b = {mu_e:.6g} and no constant mu makes one asymptotically "
                   "stable (A_eta is not Hurwitz), but feedback around mu_e can. ")
    else:
        mu_e, eta_e = 1.0, None
        opening = (f"A_eta has eigenvalues {_eigs(spectrum)}: not Hurwitz, so no constant mu works, but no real "
                   "eigenvalue is >= 0, so mu >= 0 can stabilise it (the paper's Prop. 1 is too strict here). ")
    sat = lmi.best_saturated_feedback(A, b, d, names, mu_e, progress=say, eta_e=eta_e)
    if sat is not None and sat.homogeneous and eta0 is not None:
        scale = lmi.covering_scale(sat, eta0)
        if 1.0 < scale < np.inf:
            say(f"{problem.name}: mu_e scaled to {scale:.4g} so that the region contains x0's eta")
            scaled = lmi.saturated_feedback(A, b, d, names, scale, r_weight=sat.r_weight, progress=say)
            if scaled is not None:
                sat, mu_e = scaled, scale
    if sat is None:
        return Certificate(verdict="inconclusive", condition="positive-feedback", method="lmi-saturated-feedback",
                           reason=opening + "No saturated linear feedback could be certified, so nothing is "
                                  "claimed",
                           **base)
    radius = float(np.sqrt(sat.rho / sat.lyapunov.alpha2))
    x_e = _state_at(nf, sat.eta_e, mu_e)
    scaling = (f"; the zero dynamics are homogeneous (d = 0), so with mu_e scaled by s the region scales by s: every "
               f"bounded set of initial states is covered by a large enough mu_e (semi-global)" if sat.homogeneous else "")
    # full precision: the printed kappa is the certified one (certify check compares them)
    deviation = sum(sympy.Float(k, 17) * (s - sympy.Float(e, 17)) for k, s, e in zip(sat.K, nf.eta_symbols, sat.eta_e))
    kappa_text = f"max(0, {float(mu_e)!r} - ({sympy.sstr(sympy.expand(deviation))}))"
    gamma_scale = gamma_scaling(nf)
    if gamma_scale:
        kappa_text = f"(gamma/{gamma_scale['gamma_min']:g})**{gamma_scale['power']}*{kappa_text}"
    reason = (opening + f"The saturated feedback kappa = max(0, mu_e - K (eta - eta_e)) with mu_e = {mu_e:g}, K = {_vec(sat.K)} makes the zero dynamics "
              f"converge to eta_e = {_vec(sat.eta_e)} from every state in {{V <= {sat.rho:.4g}}} (a ball of radius "
              f"{radius:.4g} around eta_e fits inside){scaling}")
    constants = _constants(sat.lyapunov, l_phi) | {"alpha4": min(sat.lyapunov.alpha4, sat.epsilon),
                                                   "alpha4_unsaturated": sat.lyapunov.alpha4,
                                                   "alpha4_saturated": sat.epsilon}
    return Certificate(verdict="certified", condition="positive-feedback" if not nf.multi_input else condition,
                       method="lmi-saturated-feedback", reason=reason, mu_e=mu_e, eta_e=sat.eta_e.tolist(),
                       x_e=None if x_e is None else x_e.tolist(),
                       kappa={"kind": "saturated-linear", "expression": kappa_text, "mu_e": mu_e, "K": sat.K.tolist(),
                              "eta_e": sat.eta_e.tolist(), "gamma_scaling": gamma_scaling(nf)},
                       V=sat.lyapunov.to_json() | {"center": sat.eta_e.tolist()}, constants=constants,
                       region={"kind": "sublevel", "rho": sat.rho, "center": sat.eta_e.tolist(),
                               "inner_radius": radius, "homogeneous": sat.homogeneous,
                               "description": f"(eta - eta_e)' P (eta - eta_e) <= {sat.rho:.6g}"},
                       proof={"saturated_piece": {"epsilon": sat.epsilon, "tau1": sat.tau[0], "tau2": sat.tau[1],
                                                  "gram": sat.gram.tolist(), "basis": ["1", *names]},
                              "unsaturated_piece": "(A - bK)'P + P(A - bK) + alpha4 I < 0, exact rational check"},
                       verification=_saturated_verification(A, b, sat), **base)


def _constants(V: lmi.QuadraticLyapunov, l_phi: float) -> dict:
    """alpha1..4, l_phi and Theorem 2's test a4 > (a3 l_phi / 2)^2 (with its scaling caveat)."""
    a3 = V.alpha3
    holds = V.alpha4 > (a3 * l_phi / 2) ** 2
    scale = 4 * V.alpha4 / (a3 * l_phi) ** 2 if l_phi > 0 else float("inf")
    return {"alpha1": V.alpha1, "alpha2": V.alpha2, "alpha3": a3, "alpha4": V.alpha4, "l_phi": l_phi,
            "l_phi_method": "exact: spectral norm of B_eta (q is linear in phi)",
            "theorem2_test": {"holds": holds, "a4": V.alpha4, "rhs": (a3 * l_phi / 2) ** 2,
                              "note": "the test is not scale-invariant: c V passes it for every c < "
                                      f"{scale:.4g}; the composite certificate of gamma_min decides instead"}}


def _state_at(nf: NormalForm, eta_e: np.ndarray, mu_e: float) -> np.ndarray | None:
    """The full state x_e on phi = Gamma mu_e, eta = eta_e (linear systems: a linear solve)."""
    if nf.inversion.leftover:
        return None
    xi_values = nf.cascade.T.inv() * nf.cascade.Gamma * sympy.Float(mu_e)
    values = dict(zip(nf.xi_symbols, xi_values)) | {s: sympy.Float(v) for s, v in zip(nf.eta_symbols, eta_e)}
    return np.array([float(nf.inversion.solved[s].subs(values)) for s in nf.states])


def _eigs(values: np.ndarray) -> str:
    return ", ".join(f"{v.real:.4g}" if abs(v.imag) < 1e-12 else f"{v.real:.4g}{v.imag:+.4g}i" for v in values)


def _vec(v) -> str:
    return "[" + ", ".join(f"{float(x) + 0.0:.6g}" for x in v) + "]"  # + 0.0 turns -0.0 into 0.0


# ----------------------------------------------------------------------------------------
# several inputs: closed-loop zero dynamics under a policy (Def. 6)


def closed_loop_policies(nf: NormalForm, zd: ZeroDynamics) -> list[LinearZeroDynamics]:
    """The declared filter's closed-loop zero dynamics first, then the tool's own design.

    On the zero-dynamics manifold the filter sets mu(x, u) = mu; the min-norm QP
    min |u - u_ref|^2 s.t. M u = c (M: the barrier row L_g L_f^(r-1) h and the [filter]
    equalities) gives u = u_ref + M'(M M')^-1 (c - M u_ref). The tool's design replaces u_ref's
    free part by w = -K eta, with K an LQR gain for the directions that do not enter mu.
    """
    from certify.analysis.reference import reference_expressions

    problem = nf.problem
    u_ref, _ = reference_expressions(problem)
    on_manifold = _manifold_substitution(nf)
    rows = [list(nf.LgLf)]
    targets = [MU - (nf.mu - sum(nf.LgLf[j] * u for j, u in enumerate(nf.inputs)))]
    for equality in problem.filter.equalities:
        rows.append([sympy.diff(equality, u) for u in nf.inputs])
        targets.append(-equality.subs({u: 0 for u in nf.inputs}))
    declared = "the declared filter (min-norm QP with the [filter] equalities)" if problem.filter.equalities \
        else "the plain min-norm filter (no [filter] equalities)"
    if problem.filter.clf is not None:
        declared += "; the CLF constraint is not part of this analysis"
    policies = [_policy(nf, rows, targets, list(u_ref), on_manifold, declared)]
    if problem.filter.equalities:
        policies.append(_policy(nf, rows[:1], targets[:1], list(u_ref), on_manifold,
                                "the plain min-norm filter (the [filter] equalities dropped)"))
    design = _designed_policy(nf, on_manifold)
    if design is not None:
        policies.append(design)
    return policies


def _manifold_substitution(nf: NormalForm) -> dict:
    xi_on = nf.cascade.T.inv() * nf.cascade.Gamma * MU
    subs = dict(zip(nf.xi_symbols, xi_on))
    return {s: e.subs(subs) for s, e in nf.inversion.solved.items()}


def _policy(nf: NormalForm, rows, targets, u_ref, on_manifold, label: str) -> LinearZeroDynamics:
    M = sympy.Matrix(rows)
    c = sympy.Matrix(targets)
    u_ref = sympy.Matrix(u_ref)
    u = u_ref + M.T * (M * M.T).inv() * (c - M * u_ref)
    q = [tidy(expr.subs(dict(zip(nf.inputs, u))).subs(on_manifold)) for expr in nf.internal_x]
    return _linear_from(q, nf, label)


def _linear_from(q, nf: NormalForm, label: str) -> LinearZeroDynamics:
    Q = sympy.Matrix(q)
    eta = list(nf.eta_symbols)
    zero = {v: 0 for v in eta + [MU]}
    A = np.array(Q.jacobian(eta), dtype=float)
    b = np.array(Q.jacobian([MU]), dtype=float).ravel()
    d = np.array(Q.subs(zero), dtype=float).ravel()
    return LinearZeroDynamics(A, b, d, tuple(str(s) for s in eta), label)


def _designed_policy(nf: NormalForm, on_manifold) -> LinearZeroDynamics | None:
    """u = M'(MM')^-1 (mu - a(x)) + N w with w = -K eta: LQR on the directions N that leave mu alone."""
    M = sympy.Matrix([list(nf.LgLf)])
    N = M.nullspace()
    if not N:
        return None
    N = sympy.Matrix.hstack(*N)
    a = nf.mu - sum(nf.LgLf[j] * u for j, u in enumerate(nf.inputs))
    w = sympy.symbols(f"w1:{N.cols + 1}", real=True)
    u = M.T * (M * M.T).inv() * (MU - a) + N * sympy.Matrix(w)
    q = sympy.Matrix([expr.subs(dict(zip(nf.inputs, u))).subs(on_manifold) for expr in nf.internal_x])
    eta = list(nf.eta_symbols)
    A = np.array(q.jacobian(eta).subs({s: 0 for s in w}), dtype=float)
    F = np.array(q.jacobian(w), dtype=float)
    import scipy.linalg

    try:
        X = scipy.linalg.solve_continuous_are(A, F, np.eye(len(eta)), np.eye(F.shape[1]))
    except (np.linalg.LinAlgError, ValueError):
        return None
    K = F.T @ X
    closed = q.subs(dict(zip(w, -sympy.Matrix(K) * sympy.Matrix(eta))))
    equality = " + ".join(f"{sympy.sstr(tidy(row))}" for row in (N.T * sympy.Matrix(nf.inputs) + sympy.Matrix(K) * sympy.Matrix(nf.eta)))
    label = f"certify's design: add [filter] equalities = [\"{equality}\"] (w = N'u = -K eta, K = {np.round(K, 6).tolist()})"
    return _linear_from(list(closed), nf, label)


# ----------------------------------------------------------------------------------------
# independent verification of linear certificates (beyond the exact LMI checks)


def _linear_verification(A: np.ndarray, V: lmi.QuadraticLyapunov) -> dict:
    """Dense sampling of V' <= -alpha4 |e|^2 for e = eta - eta_e on the unit sphere (homogeneous)."""
    rng = np.random.default_rng(0)
    e = rng.normal(size=(20000, A.shape[0]))
    e /= np.linalg.norm(e, axis=1, keepdims=True)
    values = 2 * np.einsum("ni,ij,jk,nk->n", e, V.P, A, e) + V.alpha4
    return {"exact_rational_check": True, "samples": int(len(e)), "max_sampled_margin": float(values.max()),
            "sampling_passed": bool(values.max() <= 0), "falsification": "not needed: the claim is a quadratic "
            "form, proved by the exact LDL' check"}


def _saturated_verification(A: np.ndarray, b: np.ndarray, sat: lmi.SaturatedFeedback) -> dict:
    """Sample the region {V <= rho} and check V' <= -alpha |e|^2 under the actual kappa = max(0, ...)."""
    rng = np.random.default_rng(1)
    n = A.shape[0]
    L = np.linalg.cholesky(sat.lyapunov.P)
    directions = rng.normal(size=(40000, n))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    radii = rng.uniform(0, 1, size=(40000, 1)) ** (1 / n)
    e = np.linalg.solve(L.T, (directions * radii * np.sqrt(sat.rho)).T).T
    mu = np.maximum(0.0, sat.mu_e - e @ sat.K)
    flow = e @ A.T + np.outer(mu - sat.mu_e, b)
    v_dot = 2 * np.einsum("ni,ij,nj->n", e, sat.lyapunov.P, flow)
    bound = -min(sat.epsilon, sat.lyapunov.alpha4) * np.sum(e * e, axis=1)
    margin = v_dot - bound
    return {"samples": int(len(e)), "max_sampled_margin": float(margin.max()),
            "sampling_passed": bool(margin.max() <= 1e-12), "exact_rational_check": True}
