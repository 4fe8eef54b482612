"""Positive feedback kappa(eta) >= 0 for nonlinear zero dynamics (paper Def. 4), by SOS.

Two sources of kappa:

* the user's ``[feedback] kappa`` (with ``gamma`` set to the problem's gamma_min), certified as
  given: it must be polynomial after recasting, provably >= 0 on the region (an SOS
  certificate), and the closed loop eta' = q(eta, Gamma kappa(eta)) must admit a Lyapunov
  certificate; otherwise it is refused with the reason;
* a designed one, starting from the linearisation at an equilibrium with mu_e > 0: with the LQR
  gain K of (dq/deta, dq/dmu), kappa(eta) = (2 mu_e - K (eta - eta_e))^2 / (4 mu_e), which equals
  mu_e - K e to first order and is a square, so kappa >= 0 everywhere by construction.

The Lyapunov search, recasting and the checks on the true dynamics are those of
``certify.synthesis.lyapunov``.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import scipy.linalg
import sympy

from certify.model.certificate import Certificate
from certify.model.readable import kappa_text
from certify.errors import CertifyError
from certify.synthesis.kappa import gamma_scaling, negative_on_domain, negative_text
from certify.synthesis.lipschitz import lipschitz_phi
from certify.synthesis.exact_equilibrium import equilibrium_record
from certify.synthesis.lyapunov import lyapunov_certificate
from certify.synthesis.region_kappa import kappa_on_region
from certify.synthesis.saturated_polynomial import saturated_feedback
from certify.synthesis.settings import Search
from certify.analysis.normal_form import NormalForm
from certify.model.problem import GAMMA
from certify.analysis.zero_dynamics import MU, ZeroDynamics


def designed_feedback(nf: NormalForm, zd: ZeroDynamics, equilibria, domain, say, search=None) -> Certificate | None:
    """Try the linearisation-based square feedback at the equilibria with mu_e > 0 (best decay first)."""
    bounds, constraints, described = domain
    J = sympy.Matrix(zd.q).jacobian(zd.eta)
    b = sympy.Matrix(zd.q).diff(MU)
    tried = 0
    for eq in sorted((e for e in equilibria if e.mu_e > 0), key=lambda e: -e.decay):
        at = dict(zip(zd.eta, eq.eta_e)) | {MU: eq.mu_e}
        A = np.array(J.subs(at), dtype=float)
        B = np.array(b.subs(at), dtype=float).reshape(-1, 1)
        tried += 1
        for r_weight in (1e2, 1.0):  # a gentle gain first: the square term (K e)^2 / (4 mu_e) grows with K
            try:
                X = scipy.linalg.solve_continuous_are(A, B, np.eye(len(zd.eta)), r_weight * np.eye(1))
            except (np.linalg.LinAlgError, ValueError):
                continue
            K = (B.T @ X).ravel() / r_weight
            exact = eq.eta_exact is not None and all(isinstance(v, sympy.Rational) for v in eq.eta_exact)
            if exact:  # a rational gain (to 1e-6) keeps kappa exact, so the closed loop is shifted exactly
                K = np.array([float(Fraction(float(k)).limit_denominator(10**6)) for k in K])
            if np.max(np.linalg.eigvals(A - B @ K[None, :]).real) >= 0:
                continue
            centre = eq.eta_exact if exact else [sympy.Float(c) for c in eq.eta_e]
            gain = [sympy.Rational(Fraction(float(k)).limit_denominator(10**6)) if exact else sympy.Float(k) for k in K]
            mu_e = eq.mu_value if exact else sympy.Float(eq.mu_e)
            deviation = sum(k * (s - c) for k, s, c in zip(gain, zd.eta, centre))
            kappa = (2 * mu_e - deviation) ** 2 / (4 * mu_e)
            say(f"{nf.problem.name}: designed kappa at mu_e = {eq.mu_e:.4g} with K = {np.round(K, 4).tolist()}")
            try:
                certificate = _certify_kappa(nf, zd, kappa, centre if exact else eq.eta_e, bounds, constraints,
                                             described, say,
                                             kind="polynomial",
                                             nonneg_reason="a square: kappa >= 0 everywhere by construction",
                                             search=search)
            except CertifyError as error:  # the closed loop cannot be recast: no designed kappa helps
                say(f"{nf.problem.name}: designed kappa: {error}")
                return None
            if certificate is not None:
                return certificate.with_(kappa=certificate.kappa | {"mu_e": eq.mu_e, "K": K.tolist(),
                                                                    "design": "square of the LQR-linearised feedback"})
        if tried >= 3:
            break
    return None


def user_feedback(nf: NormalForm, zd: ZeroDynamics, domain, say, search=None) -> tuple[Certificate | None, str]:
    """Certify the user's kappa as given; returns (certificate or None, reason when refused)."""
    bounds, constraints, described = domain
    kappa = nf.problem.kappa.subs(GAMMA, sympy.nsimplify(min(nf.cascade.gamma)))
    stray = kappa.free_symbols - set(zd.eta)
    if stray:
        return None, f"the [feedback] kappa uses {', '.join(sorted(map(str, stray)))}, which are not eta1..eta{len(zd.eta)}"
    witness = negative_on_domain(nf, kappa)  # not a refusal: kappa >= 0 is needed on the certified region only
    q_cl = [q.subs(MU, kappa) for q in zd.q]
    eta_e = _closed_loop_equilibrium(q_cl, zd.eta, bounds)
    if eta_e is None:
        return None, "the closed loop eta' = q(eta, Gamma kappa(eta)) has no equilibrium in the domain"
    if float(kappa.subs(dict(zip(zd.eta, map(sympy.Float, eta_e))))) <= 0:
        return None, (f"kappa = {sympy.sstr(kappa)} is not > 0 at the closed-loop equilibrium eta_e = "
                      f"{np.round(eta_e, 6).tolist()}, so no region around it has kappa >= 0 proved")
    if witness is not None:  # negative somewhere: its saturation max(0, kappa) is >= 0 everywhere, try it first
        try:
            saturated = saturated_feedback(nf, zd, kappa, eta_e, domain, say, search)
        except CertifyError as error:
            say(f"{nf.problem.name}: max(0, kappa): {error}")
            saturated = None
        if saturated is not None:
            return saturated, (f"kappa = {sympy.sstr(kappa)} is negative on part of the domain, so its saturation "
                               "max(0, kappa) is certified instead (two-piece certificate)")
    nonneg = ("proved >= 0 on the certified region {V <= rho} by an S-procedure (SOS, proof.kappa_nonnegative)" +
              (f"; it is negative elsewhere in the domain ({negative_text(witness)})" if witness else ""))
    try:
        certificate = _certify_kappa(nf, zd, kappa, eta_e, bounds, constraints, described, say, kind="user",
                                     nonneg_reason=nonneg, on_region=True, search=search)
    except CertifyError as error:
        return None, f"the [feedback] kappa cannot be certified as given: {error}"
    if certificate is None:
        degrees = " or ".join(map(str, (search or Search(nf.problem.synthesis)).v_degrees))
        return None, (f"no Lyapunov certificate of degree {degrees} was found for the closed loop under the given kappa, "
                      "with kappa >= 0 proved on its region")
    return certificate, ""


def _closed_loop_equilibrium(q_cl, eta, bounds) -> np.ndarray | None:
    """An equilibrium of eta' = q_cl(eta) in the domain bounds, a locally exponentially stable one if any.

    Roots from several starts; among those inside the bounds, the one with the most negative
    largest real part of the Jacobian's eigenvalues (an unstable root cannot be certified).
    """
    import scipy.optimize

    function = sympy.lambdify([list(eta)], q_cl, modules="numpy")
    jacobian = sympy.lambdify([list(eta)], sympy.Matrix(q_cl).jacobian(list(eta)), modules="numpy")
    rng = np.random.default_rng(47)
    starts = [np.zeros(len(eta))] + list(rng.uniform(-1, 1, size=(8, len(eta))))
    found = []
    for start in starts:
        with np.errstate(all="ignore"):
            solution = scipy.optimize.root(lambda e: np.array(function(list(e)), dtype=float), start)
        if solution.success and np.max(np.abs(solution.fun)) < 1e-10:
            inside = all(lo <= solution.x[list(eta).index(s)] <= hi for s, (lo, hi) in bounds.items())
            if inside and not any(np.allclose(solution.x, other, atol=1e-8) for other in found):
                found.append(solution.x)
    if not found:
        return None

    def growth(point: np.ndarray) -> float:
        with np.errstate(all="ignore"):
            J = np.array(jacobian(list(point)), dtype=float)
        return float(np.max(np.linalg.eigvals(J).real)) if np.all(np.isfinite(J)) else np.inf

    return min(found, key=growth)


def _nonnegative(kappa: sympy.Expr, eta, bounds, constraints) -> bool:
    """kappa >= 0 on the region: kappa - sum s_i g_i (- sum l e) SOS after recasting (certify.synthesis.lyapunov)."""
    from certify.synthesis.lyapunov import _positive_on
    from certify.synthesis.recast import recast
    from certify.sos import Polynomial

    rc = recast([kappa, *constraints], eta, bounds)
    w = list(rc.variables)
    names = tuple(str(v) for v in w)
    numerator, denominator = rc.rewrite(kappa)
    if not denominator.is_number or float(denominator) <= 0:
        return False

    def poly(expr):
        return Polynomial.from_sympy(sympy.expand(expr), w)

    inequalities = [poly(rc.rewrite(g)[0]) for g in constraints] + [poly(g) for g in rc.inequalities]
    inequalities += [poly((v - lo) * (hi - v)) for v, (lo, hi) in bounds.items() if v in w]
    equalities = [poly(e) for e in rc.equalities]
    return _positive_on(poly(numerator), inequalities, equalities, names) is not None


def _certify_kappa(nf, zd, kappa, eta_e, bounds, constraints, described, say, *, kind, nonneg_reason,
                   on_region: bool = False, search=None, shape=None, rho_cap=None) -> Certificate | None:
    """The positive-feedback certificate under ``kappa``; ``on_region``: prove kappa >= 0 on {V <= rho} too;
    ``shape``, ``rho_cap``: a given quadratic V and the largest level (the V <-> kappa alternation's)."""
    q_cl = [q.subs(MU, kappa) for q in zd.q]
    search = search or Search(nf.problem.synthesis)
    exact_point = tuple(eta_e) if all(isinstance(v, sympy.Rational) for v in eta_e) else None
    eta_e = np.asarray([float(v) for v in eta_e], dtype=float)
    for degree in search.degrees(f"{kind} kappa") if shape is None else (2,):
        found = lyapunov_certificate(q_cl, zd.eta, exact_point or eta_e, bounds, constraints, degree, say,
                                     nf.problem.name, extra=[kappa] if on_region else (), settings=search,
                                     shape=shape, rho_cap=rho_cap)
        if found is None:
            continue
        rho, kappa_proof = found.rho, None
        if on_region:
            kappa_proof = kappa_on_region(found, say, nf.problem.name)
            if kappa_proof is None:
                continue
            rho = min(rho, kappa_proof["rho"])
        w_symbols = [sympy.Symbol(n) for n in found.names]
        region_text = ("the domain " + "; ".join(described) if described else "all of R^N") + (
            f", within V <= {rho:.4g}" if np.isfinite(rho) else "")
        mu_at = float(kappa.subs(dict(zip(zd.eta, [sympy.Float(v) for v in eta_e]))))
        scaling = gamma_scaling(nf)
        return Certificate(
            problem=nf.problem.name, verdict="certified", condition="positive-feedback", method="sos-positive-feedback",
            reason=(f"the feedback kappa(eta) {kappa_text(sympy.sstr(sympy.expand(kappa)))} ({nonneg_reason}) makes the zero "
                    f"dynamics converge to eta_e = {np.round(eta_e, 6).tolist()} (mu_e = kappa(eta_e) = {mu_at:.6g}): the "
                    f"degree-{degree} V decreases at rate >= {found.epsilon:g} |w|^2 on {region_text} (Def. 4, regional);"
                    " the full CBF-filtered system needs gamma large enough (Theorem 2; see gamma_min)"),
            mu_e=mu_at, eta_e=list(map(float, eta_e)),
            kappa={"kind": kind, "expression": sympy.sstr(sympy.expand(kappa)), "nonnegative": nonneg_reason,
                   "eta_e": list(map(float, eta_e)), "gamma_scaling": scaling},
            V={"kind": "polynomial", "variables": list(found.names), "z_of_eta": found.z_of_eta,
               "z_e": found.z_e.tolist(), "shift": {n: float(c) for n, c in zip(found.names, found.z_e)},
               "expression": sympy.sstr(found.V.to_sympy(w_symbols)), "polynomial": found.V.to_dict(),
               "degree": degree},
            constants={"alpha1": found.epsilon, "alpha4": found.epsilon,
                       "alpha_method": "alpha1, alpha4 certified (SOS margin eps)"} | lipschitz_phi(nf, eta_e, bounds, mu_at),
            region={"kind": "sublevel" if np.isfinite(rho) else "global", "rho": rho if np.isfinite(rho) else None,
                    "description": region_text, "constraints": [g.to_dict() for g in found.inequalities],
                    "equalities": [e.to_dict() for e in found.equalities]},
            proof={"sos": found.sos_data, "flow": [f.to_dict() for f in found.flow],
                   "denominator": found.denominator.to_dict(), "denominator_positive": found.denominator_proof,
                   "multipliers": found.multipliers,
                   "epsilon": found.epsilon, "sublevel": found.sublevel,
                   "equilibrium": equilibrium_record(zd, exact_point, None, eta_e, mu_at, kappa=kappa)}
                  | ({"kappa_nonnegative": kappa_proof} if kappa_proof else {}),
            verification=found.verification)
    return None
