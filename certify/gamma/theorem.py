"""Theorem 2's own bound on gamma (the proof's constants C1..C4), reported beside the certified gamma_min."""

from __future__ import annotations

import numpy as np
import scipy.linalg
import sympy

from certify.analysis.normal_form import NormalForm, cascade
from certify.errors import CertifyError
from certify.gamma.loop import ClosedLoop
from certify.model.certificate import Certificate
from certify.sos import Polynomial


def theorem_bound(nf: NormalForm, certificate: Certificate, loop: ClosedLoop,
                  fixed_gamma: float | None = None) -> dict:
    """gamma_min_theorem from Appendix B's constants (eq. proof-uvdot, eq. proof-gamma-poly).

    Two readings are evaluated, each with every constant computed at the gamma tested:

    * ``scaled`` (reported as gamma_min_theorem): the proof's argument with U = w'P_s w,
      w = D^-1 dphi, (s A_ref)'P_s + P_s (s A_ref) = -I. There Gamma_ref, l_kappa (of kappa_ref) and,
      when q sees only h, l_phi are gamma-independent, as the proof assumes, and ||P_s|| = ||P_ref||/s
      (Lemma lem:P), so the matrix of eq. proof-uvdot becomes positive definite for gamma large;
    * ``literal``: U = dphi'P dphi in the paper's coordinates with the kappa that follows gamma:
      l_kappa grows as gamma^r while ||P Gamma|| decays as gamma^-2, so 1 - C1/gamma^2 tends to a
      constant and the bound may not exist (reported with the reason).

    V's scale is free (U's is fixed by eq. lyap): V is replaced by c V with the c > 0 that
    maximises the determinant, so the test is scale-invariant.

    Long because it follows the proof of Theorem 2 (Appendix B) constant by constant, C1..C4, in the proof's order, so each line can be read against the paper.
    """
    constants = dict(certificate.constants or {})
    polynomial_notes = []
    if loop.polynomial and constants.get("alpha3") is None:
        try:
            constants.update(_polynomial_constants(nf, certificate, loop))
            polynomial_notes.append(constants["method"])
        except CertifyError as error:
            return {"gamma_min_theorem": None, "reason": f"no Theorem 2 constants for this kappa: {error}"}
    a4, a3 = constants.get("alpha4"), constants.get("alpha3")
    if a4 is None or a3 is None:
        return {"gamma_min_theorem": None, "reason": "the zero-dynamics certificate has no alpha constants"}
    a4, a3 = float(a4), float(a3)
    K = loop.K
    l_kappa_ref = 0.0 if K is None else float(np.linalg.norm(K))
    if loop.polynomial:
        l_kappa_ref = float(constants["l_kappa"])
    r = loop.r
    if nf.linear is not None:
        l_eta = float(np.linalg.norm(np.array(nf.linear.A_eta, dtype=float), 2))
        l_eta_method = "exact: spectral norm of A_eta"
    else:
        l_eta = constants.get("l_eta")
        l_eta_method = constants.get("l_eta_method", "from the zero-dynamics certificate")
        if l_eta is None:
            l_eta = _sampled_lipschitz(nf, certificate)
            l_eta_method = "sampled: max ||dq/deta|| at mu_e over eta_e + [-2, 2]^N (not a bound)"
    ref_cascade = cascade([sympy.nsimplify(c * loop.gamma_ref) for c in loop.ratios])
    A_ref = np.array(ref_cascade.A_gamma, dtype=float)
    Gamma_ref = np.array(ref_cascade.Gamma, dtype=float).ravel()
    P_ref = scipy.linalg.solve_continuous_lyapunov(A_ref.T, -np.eye(r))
    B_xi = None
    if nf.linear is not None and not nf.multi_input:
        B_xi = np.array(sympy.Matrix(nf.internal_xi).jacobian(nf.xi_symbols), dtype=float)
    T_ref = np.array(ref_cascade.T, dtype=float)

    def l_phi_at(s: float, scaled: bool) -> float:
        if B_xi is not None:  # q = A eta + B_xi xi, xi = T(gamma)^-1 phi, T(gamma) = D T_ref D^-1
            D = np.diag(s ** np.arange(r))
            B = B_xi @ D @ np.linalg.inv(T_ref) @ np.linalg.inv(D)
            return float(np.linalg.norm(B @ D if scaled else B, 2))
        base = float(constants.get("l_phi", 0.0))
        if nf.internal_sees_only_h:
            return base
        return base * (s ** (r - 1))  # q sees phi_r ~ s^(r-1) w_r: a growth estimate

    def matrix_at(gamma: float, scaled: bool) -> dict:
        s = gamma / loop.gamma_ref
        if scaled:
            A = s * A_ref
            Gamma = Gamma_ref * s ** (loop.kappa_power - r)
            l_kappa = l_kappa_ref
        else:
            D = np.diag(s ** np.arange(r))
            A = D @ (s * A_ref) @ np.linalg.inv(D)
            Gamma = Gamma_ref * s ** (-(r - np.arange(r)))
            l_kappa = l_kappa_ref * s**loop.kappa_power
        P = P_ref / s if scaled else scipy.linalg.solve_continuous_lyapunov(A.T, -np.eye(r))
        PG = float(np.linalg.norm(P @ Gamma))
        l_phi = l_phi_at(s, scaled)
        c11 = 1.0 - 2.0 * PG * l_kappa * l_phi
        X = PG * l_kappa * (l_phi * l_kappa * float(np.linalg.norm(Gamma)) + l_eta)
        C4 = a3 * l_phi / 2.0
        c_best = max((a4 * c11 - 2 * X * C4) / (2 * C4**2), 0.0) if C4 > 0 else 1.0
        det = c_best * a4 * c11 - (X + c_best * C4) ** 2
        return {"gamma": gamma, "norm_P": float(np.linalg.norm(P, 2)), "norm_Gamma": float(np.linalg.norm(Gamma)),
                "norm_PGamma": PG, "l_kappa": l_kappa, "l_phi": l_phi, "l_eta": l_eta,
                "C1": 2.0 * PG * l_kappa * l_phi * gamma**2, "C4": C4, "offdiag_U": X, "one_minus_C1_over_g2": c11,
                "V_scale": c_best, "positive_definite": bool(c11 > 0 and c_best > 0 and det > 0)}

    def smallest(scaled: bool) -> tuple[float | None, str | None, bool]:
        grid = loop.gamma_ref * np.logspace(-3, 8, 221)
        flags = [matrix_at(float(g), scaled)["positive_definite"] for g in grid]
        if all(flags):
            return None, "positive definite at every gamma tried (l_kappa = 0: any gamma > 0)", True
        if not any(flags):
            last = matrix_at(float(grid[-1]), scaled)
            return None, (f"eq. proof-uvdot's matrix is not positive definite for any gamma up to {grid[-1]:.3g} "
                          f"(there 1 - C1/gamma^2 = {last['one_minus_C1_over_g2']:.4g}; with the best V scale the "
                          "determinant stays <= 0)"), False
        i = flags.index(True)
        lo, hi = float(grid[max(i - 1, 0)]), float(grid[i])
        for _ in range(50):
            mid = float(np.sqrt(lo * hi))
            if matrix_at(mid, scaled)["positive_definite"]:
                hi = mid
            else:
                lo = mid
        return hi, None, False

    notes = list(polynomial_notes)
    if not nf.internal_sees_only_h:
        notes.append("the internal dynamics see derivatives of h: l_phi = |dq/dphi| grows with gamma "
                     "(q(eta, phi) = p(eta, T^-1 phi)), so the proof's 'constants independent of gamma' do not hold; "
                     "l_phi is evaluated at each gamma")
    if loop.kappa_power and (K is not None or loop.polynomial):
        notes.append(f"kappa follows gamma (kappa_gamma = (gamma/gamma_ref)^{loop.kappa_power} kappa): in the paper's "
                     f"coordinates l_kappa grows as gamma^{loop.kappa_power} while ||P Gamma|| decays as gamma^-2, so "
                     "C1/gamma^2 = 2 ||P Gamma|| l_kappa l_phi does not vanish; in the scaled coordinates "
                     "w = D^-1 dphi the constants are gamma-independent and the proof goes through")
    scaled_value, scaled_reason, every = smallest(True)
    literal_value, literal_reason, _ = smallest(False)
    if every:
        scaled_value = fixed_gamma
        scaled_reason = ("any gamma > 0: l_kappa = 0 (constant kappa), so eq. proof-uvdot's matrix is "
                         "[[c a4, -c C4], [-c C4, 1]], positive definite for every c < a4/C4^2 and every gamma; "
                         "reported as the smallest gamma checked")
    at = matrix_at(scaled_value, True) if scaled_value else None
    return {"gamma_min_theorem": scaled_value, "reason": scaled_reason,
            "alpha1": constants.get("alpha1"), "alpha2": constants.get("alpha2"), "alpha3": a3, "alpha4": a4,
            "l_eta": l_eta, "l_eta_method": l_eta_method, "l_kappa_ref": l_kappa_ref,
            "at_problem_gamma": matrix_at(loop.gamma_ref, True), "at_gamma_min_theorem": at,
            "literal": {"gamma_min": literal_value, "reason": literal_reason,
                        "at_problem_gamma": matrix_at(loop.gamma_ref, False)},
            "normalisation": "U's scale is fixed by A'P + PA = -I (eq. lyap); V is replaced by c V with the c > 0 "
                             "that maximises the determinant of eq. proof-uvdot's matrix (the test "
                             "a4 > (a3 l_phi / 2)^2 alone is not scale-invariant in V)",
            "notes": notes}


def _polynomial_constants(nf: NormalForm, certificate: Certificate, loop: ClosedLoop) -> dict:
    """Theorem 2's constants for a polynomial kappa and a quadratic V = e'P_V e on {V <= rho_V}.

    alpha2 = lambda_max(P_V), alpha3 = 2 lambda_max(P_V) (exact for a quadratic V); alpha1, alpha4 as
    certified (eps |e|^2); l_kappa = max |grad kappa_ref|, l_phi = max |dq/dphi|, l_eta = max |dq/deta| over
    {V <= rho_V} (phi on the manifold Gamma kappa), sampled (20000 points: estimates, not bounds)."""
    P_V, rho_V = zero_dynamics_V(loop, certificate)
    lmax = float(np.linalg.eigvalsh(P_V).max())
    r, names = loop.r, loop.variables
    N = len(names) - r
    rng = np.random.default_rng(11)
    d = rng.normal(size=(20000, N))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    e = np.linalg.solve(np.linalg.cholesky(P_V).T, (d * np.sqrt(rho_V) * rng.uniform(0, 1, (20000, 1)) ** (1 / N)).T).T
    points = np.hstack([np.zeros((len(e), r)), e])
    grad = np.column_stack([loop.kappa_ref.diff(v).evaluate(points) for v in names[r:]])
    flow = loop.flow_at(loop.pieces[0], 1.0)[r:]  # q(eta, Gamma kappa + D w) at s = 1: dq/dw_1 = dq/dh
    J_phi = np.stack([np.column_stack([f.diff(v).evaluate(points) for v in names[:r]]) for f in flow], axis=1)
    J_eta = np.stack([np.column_stack([(f.diff(v)).evaluate(points) for v in names[r:]]) for f in flow], axis=1)
    # dq/de above is the total derivative on the manifold (h = Gamma_1 kappa(e) + w_1): remove the kappa path
    Gamma1 = float(cascade([sympy.nsimplify(c * loop.gamma_ref) for c in loop.ratios]).Gamma[0])
    J_eta = J_eta - Gamma1 * J_phi[:, :, :1] * grad[:, None, :]
    return {"alpha2": lmax, "alpha3": 2 * lmax, "l_kappa": float(np.linalg.norm(grad, axis=1).max()),
            "l_phi": float(np.linalg.norm(J_phi, ord=2, axis=(1, 2)).max()),
            "l_eta": float(np.linalg.norm(J_eta, ord=2, axis=(1, 2)).max()),
            "l_eta_method": "sampled: max ||dq/deta|| over {V <= rho_V} on the manifold (not a bound)",
            "method": ("Theorem 2 constants for the polynomial kappa: alpha2, alpha3 exact for the quadratic V; "
                       "alpha1 = alpha4 = eps as certified; l_kappa, l_phi, l_eta sampled over {V <= rho_V} "
                       "(estimates, not bounds)")}


def _sampled_lipschitz(nf: NormalForm, certificate: Certificate) -> float:
    from certify.analysis.zero_dynamics import MU, zero_dynamics

    zd = zero_dynamics(nf)
    J = sympy.Matrix(zd.q).jacobian(zd.eta)
    f = sympy.lambdify(list(zd.eta) + [MU], J, modules="numpy")
    eta_e = np.array(certificate.eta_e, dtype=float)
    rng = np.random.default_rng(0)
    best = 0.0
    for _ in range(400):
        eta = eta_e + rng.uniform(-1, 1, size=len(eta_e)) * 2
        best = max(best, float(np.linalg.norm(np.array(f(*eta, float(certificate.mu_e or 0.0)), dtype=float), 2)))
    return best


def zero_dynamics_V(loop: ClosedLoop, certificate: Certificate) -> tuple[np.ndarray, float]:
    """The zero-dynamics certificate's quadratic V(e) = e'P_V e (z_of_eta the identity) and rho_V."""
    V = certificate.V or {}
    poly = Polynomial.from_dict(V["polynomial"])
    if poly.degree != 2 or any(str(text) != f"eta{i + 1}" for i, text in enumerate(V.get("z_of_eta", {}).values())):
        raise CertifyError("the zero-dynamics target needs a quadratic V in eta - eta_e (V of degree 2 without "
                           "recasting)")
    N = len(poly.variables)
    P = np.zeros((N, N))
    for exponent, c in zip(poly.exponents, poly.coefficients):
        idx = [i for i in range(N) for _ in range(exponent[i])]
        if len(idx) == 2:
            P[idx[0], idx[1]] += c / (1 if idx[0] == idx[1] else 2)
            if idx[0] != idx[1]:
                P[idx[1], idx[0]] += c / 2
    rho = (certificate.region or {}).get("rho")
    return P, float(rho) if rho is not None else 1.0
