"""Exact analysis of linear CBF zero dynamics eta' = A eta + b mu + d, mu >= 0 (paper Remark 3,
Prop. 1 corrected as in DESIGN.md, Heemels et al. 1998).

* ``refute``: a real eigenvalue lambda >= 0 of A with left eigenvector v oriented so v'b >= 0
  gives d/dt (v'eta) >= lambda v'eta + v'd for every mu >= 0: no nonnegative input can stop v'eta
  from growing once v'eta > -v'd/lambda. That, or an uncontrollable unstable mode, is the proof.
* ``fixed_input``: A Hurwitz: eta_e = -A^-1 (b mu_e + d) for every mu_e >= 0, with one quadratic
  V = (eta - eta_e)' P (eta - eta_e) maximising a certified alpha_4 (an LMI).
* ``saturated_feedback``: A not Hurwitz but (A, b) positively stabilisable: kappa(eta) =
  max(0, mu_e - K (eta - eta_e)) with a quadratic V on the sublevel set {V <= rho}: on the
  unsaturated piece V decreases by the Lyapunov equation of A - b K, on the saturated half-space
  by an S-procedure certificate (one LMI per rho; rho by bisection).

Why not a global piecewise-quadratic certificate on the two half-spaces {K eta >= 0} and
{K eta <= 0}, as the issue suggested: on the saturated piece mu = 0 and V' = eta'(A'P1 + P1 A)eta
is an even quadratic form; negative on a half-space means negative everywhere, so A would be
Hurwitz. With an offset mu_e > 0 the saturated piece no longer contains the equilibrium, and the
certificate holds on {V <= rho}; when d = 0 the problem is homogeneous and rho grows as mu_e^2,
so every bounded set of initial states is covered by a large enough mu_e (semi-global).

All solves go through ``certify.sos`` (quadratic forms are Gram matrices of the monomials
eta_i, or of (1, eta) for non-homogeneous quadratics); every result is then re-checked exactly in
rational arithmetic (``exact_positive_definite``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np
import scipy.linalg
import sympy

from certify.sos import Polynomial, SOSProgram

TIME_LIMIT = 30.0
"""Seconds allowed per conic solve."""

GRAM_MARGIN = 1e-6
"""Strict-feasibility margin on every Gram matrix: optimal LMI solutions sit on the boundary of
the cone, which floating point cannot certify; the margin keeps them strictly inside."""


@dataclass(frozen=True)
class Refutation:
    """Why no mu >= 0 can make the zero dynamics converge (a proof, not a failure).

    ``statement`` is what the eigenvector shows; ``scope`` says in which sense the condition is
    refuted (global only, or local as well) and what the proof does not exclude.
    """

    eigenvalue: complex
    left_eigenvector: tuple[float, ...]
    v_b: float
    v_d: float
    statement: str
    scope: str = ""
    left_eigenvector_imag: tuple[float, ...] = ()
    """Imaginary part of a complex left eigenvector w (w'A = lambda w', w'b = 0), empty for a real one."""


@dataclass(frozen=True)
class QuadraticLyapunov:
    """V(eta) = (eta - center)' P (eta - center), with the alpha constants of eq. min-phase-lyap.

    Shapes: P (N, N), center (N,). P is stored as exact rationals (strings "p/q") in JSON.
    """

    P: np.ndarray
    center: np.ndarray
    alpha1: float
    alpha2: float
    alpha3: float
    alpha4: float
    P_exact: tuple[tuple[str, ...], ...] = field(default=(), repr=False)

    def to_json(self) -> dict:
        return {"kind": "quadratic", "P": self.P.tolist(), "P_exact": [list(r) for r in self.P_exact],
                "center": self.center.tolist(), "alpha1": self.alpha1, "alpha2": self.alpha2,
                "alpha3": self.alpha3, "alpha4": self.alpha4}


@dataclass(frozen=True)
class SaturatedFeedback:
    """kappa(eta) = max(0, mu_e - K (eta - eta_e)) with its regional certificate.

    ``rho``: V <= rho is the certified region; ``tau`` the S-procedure multipliers (tau1 for the
    half-space K d >= mu_e, tau2 for rho - V >= 0); ``gram`` the (N+1)x(N+1) matrix proving the
    saturated-piece inequality in the basis (1, d_1..d_N), d = eta - eta_e.
    """

    K: np.ndarray
    mu_e: float
    eta_e: np.ndarray
    lyapunov: QuadraticLyapunov
    rho: float
    epsilon: float
    tau: tuple[float, float]
    gram: np.ndarray
    homogeneous: bool
    r_weight: float = 1.0


# ----------------------------------------------------------------------------------------
# exact checks


def rational(value: float, max_denominator: int = 10**9) -> Fraction:
    return Fraction(value).limit_denominator(max_denominator)


def rational_matrix(M: np.ndarray) -> sympy.Matrix:
    return sympy.Matrix(M.shape[0], M.shape[1], lambda i, j: sympy.Rational(rational(float(M[i, j]))))


def exact_positive_definite(M: sympy.Matrix) -> bool:
    """Exact test of a symmetric rational matrix: every pivot of its LDL' factorisation > 0."""
    M = sympy.Matrix(M)
    if M != M.T:
        M = (M + M.T) / 2
    n = M.rows
    work = M.copy()
    for k in range(n):
        pivot = work[k, k]
        if not pivot > 0:
            return False
        for i in range(k + 1, n):
            factor = work[i, k] / pivot
            for j in range(k + 1, n):
                work[i, j] -= factor * work[k, j]
    return True


# ----------------------------------------------------------------------------------------
# refutation


def refute(A: np.ndarray, b: np.ndarray, d: np.ndarray, tol: float = 1e-9) -> Refutation | None:
    """A proof that eta' = A eta + b mu + d cannot be made to converge by any mu >= 0, or None.

    Real eigenvalue lambda > 0 with left eigenvector v (v'A = lambda v'), oriented v'b >= 0:
    d/dt(v'eta) = lambda v'eta + (v'b) mu + v'd >= lambda v'eta + v'd, so v'eta grows without
    bound from {v'eta > -v'd/lambda} (global refutation; if v'b = 0 the equality holds for every
    mu and every equilibrium is unstable: local refutation too). Eigenvalue 0: see
    ``_refute_zero``. An unstable mode that b cannot reach (PBH: v* b = 0 with Re lambda >= 0) is
    a proof as well.
    """
    eigenvalues, left = scipy.linalg.eig(A, left=True, right=False)
    order = np.argsort(-eigenvalues.real)
    singular = _left_null_space(A, tol).shape[1] > 0
    if singular and (found := _refute_zero(A, b, d, tol)) is not None:
        return found
    # a defective eigenvalue 0 comes out of eig as a cluster of size ~ sqrt(machine eps)
    zero_cluster = 1e-6 * max(1.0, float(np.linalg.norm(A, 2))) if singular else tol
    for index in order:
        lam = eigenvalues[index]
        v = left[:, index].conj()
        if abs(lam) <= zero_cluster:
            continue
        if abs(lam.imag) <= tol and lam.real >= -tol:
            v = np.real(v / v[np.argmax(np.abs(v))])
            v = v / np.linalg.norm(v)
            if v @ b < 0:
                v = -v
            vb, vd, lam_r = float(v @ b), float(v @ d), float(lam.real)
            threshold = -vd / lam_r + 0.0  # + 0.0 turns -0.0 into 0.0
            if vb <= tol * max(1.0, float(np.linalg.norm(b))):
                statement = (f"A_eta has the real eigenvalue {lam_r:.6g} > 0 with left eigenvector v = {_vec(v)} and "
                             f"v'b = 0: along the zero dynamics d/dt(v'eta) = {lam_r:.6g} v'eta + ({vd:.6g}) whatever "
                             f"mu is, so |v'eta - ({threshold:.6g})| grows exponentially from every state off the "
                             f"hyperplane v'eta = {threshold:.6g}")
                scope = ("every equilibrium is unstable whatever the filter does, so the condition fails locally as "
                         "well as globally")
                return Refutation(complex(lam), tuple(v), vb, vd, statement, scope)
            statement = (f"A_eta has the real eigenvalue {lam_r:.6g} > 0 with left eigenvector v = "
                         f"{_vec(v)}, oriented so that v'b = {vb:.6g} > 0; along the zero dynamics "
                         f"d/dt(v'eta) >= {lam_r:.6g} v'eta + ({vd:.6g}) for every mu >= 0, so v'eta grows "
                         f"without bound from every state with v'eta > {threshold:.6g}, whatever the filter does")
            scope = ("this refutes the global condition (no kappa >= 0 makes every state converge; Heemels et al. "
                     "1998, Thm. 3.1); it does not exclude local convergence near an equilibrium with mu_e > 0, where "
                     f"v'eta_e < {threshold:.6g}")
            return Refutation(complex(lam), tuple(v), vb, vd, statement, scope)
        elif lam.real >= -tol:
            w = left[:, index].conj()
            if abs(np.vdot(w, b)) <= tol * max(1.0, np.linalg.norm(b)):
                if lam.real > tol:
                    statement = (f"A_eta has the unstable mode {lam.real:.6g} {lam.imag:+.6g}i that mu cannot reach "
                                 "(w* b = 0 for its left eigenvector w): its component grows exponentially from every "
                                 "state where it is not at rest, whatever mu does")
                    scope = "every equilibrium is unstable, so the condition fails locally as well as globally"
                else:
                    statement = (f"A_eta has the mode {lam.real:.6g} {lam.imag:+.6g}i on the imaginary axis that mu "
                                 "cannot reach (w* b = 0 for its left eigenvector w): its component oscillates with "
                                 "constant amplitude whatever mu does")
                    scope = ("no equilibrium is asymptotically stable (hence none exponentially), locally or "
                             "globally; boundedness is not refuted")
                w = w / np.linalg.norm(w)
                return Refutation(complex(lam), tuple(np.real(w)), 0.0, float(np.real(w) @ d), statement, scope,
                                  tuple(np.imag(w)))
    return None


def _refute_zero(A: np.ndarray, b: np.ndarray, d: np.ndarray, tol: float) -> Refutation | None:
    """The eigenvalue 0: a left null vector v of A (v'A = 0) gives d/dt(v'eta) = (v'b) mu + v'd.

    With N a basis of the left null space, the ``w'N'`` with ``w ⟂ N'b`` (they exist when the
    null space has dimension >= 2 or N'b = 0) give v'b = 0 and d/dt(v'eta) = v'd exactly: a
    drift (v'd != 0, unbounded from every state) or an invariant (v'd = 0, no equilibrium is
    asymptotically stable). Dimension 1 with v'b > 0: v'd > 0 drifts up; v'd = 0 leaves v'eta
    non-decreasing (no equilibrium attracts a neighbourhood); v'd < 0 is not refuted (mu_e =
    -v'd/v'b > 0 balances it, see ``forced_input``).
    """
    N = _left_null_space(A, tol)
    if N.shape[1] == 0:
        return None
    c, e = N.T @ b, N.T @ d
    if N.shape[1] >= 2 or np.linalg.norm(c) <= tol * max(1.0, float(np.linalg.norm(b))):
        W = np.eye(N.shape[1]) if np.linalg.norm(c) <= tol * max(1.0, float(np.linalg.norm(b))) \
            else scipy.linalg.null_space(c.reshape(1, -1))
        e_w = W @ (W.T @ e)
        w = e_w / np.linalg.norm(e_w) if np.linalg.norm(e_w) > tol * max(1.0, float(np.linalg.norm(d))) else W[:, 0]
        v = N @ w
        v = v / np.linalg.norm(v)
        vd = float(v @ d) if abs(float(v @ d)) > tol * max(1.0, float(np.linalg.norm(d))) else 0.0
        if vd != 0.0:
            statement = (f"A_eta has the eigenvalue 0 with left eigenvector v = {_vec(v)}, v'b = 0 and v'd = {vd:.6g}: "
                         f"d/dt(v'eta) = {vd:.6g} whatever mu is, so v'eta(t) = v'eta(0) + ({vd:.6g}) t grows without "
                         "bound from every initial state (the zero dynamics have no equilibrium)")
            scope = "every solution is unbounded, so the condition fails locally as well as globally"
        else:
            statement = (f"A_eta has the eigenvalue 0 with left eigenvector v = {_vec(v)}, v'b = 0 and v'd = 0: "
                         "d/dt(v'eta) = 0 whatever mu is, so v'eta keeps its initial value and no state with another "
                         "value of v'eta than an equilibrium's can converge to it")
            scope = ("no equilibrium is asymptotically stable (hence none exponentially), locally or globally; "
                     "boundedness is not refuted by this argument")
        return Refutation(0j, tuple(v), 0.0, vd, statement, scope)
    v = N[:, 0] / np.linalg.norm(N[:, 0])
    if v @ b < 0:
        v = -v
    vb, vd = float(v @ b), float(v @ d)
    if vd < -tol * max(1.0, float(np.linalg.norm(d))):
        return None
    if vd > tol * max(1.0, float(np.linalg.norm(d))):
        statement = (f"A_eta has the eigenvalue 0 with left eigenvector v = {_vec(v)}, v'b = {vb:.6g} > 0 and v'd = "
                     f"{vd:.6g} > 0: d/dt(v'eta) = {vb:.6g} mu + {vd:.6g} >= {vd:.6g} for every mu >= 0, so v'eta grows "
                     "at least linearly from every initial state (the zero dynamics have no equilibrium with mu >= 0)")
        scope = "every solution is unbounded, so the condition fails locally as well as globally"
        return Refutation(0j, tuple(v), vb, vd, statement, scope)
    statement = (f"A_eta has the eigenvalue 0 with left eigenvector v = {_vec(v)}, v'b = {vb:.6g} > 0 and v'd = 0: "
                 f"d/dt(v'eta) = {vb:.6g} mu >= 0 for every mu >= 0, so v'eta never decreases; an equilibrium needs "
                 "mu_e = 0, and the states near it with a larger v'eta can never return to it")
    scope = "no equilibrium is asymptotically stable (hence none exponentially), locally or globally"
    return Refutation(0j, tuple(v), vb, 0.0, statement, scope)


def forced_input(A: np.ndarray, b: np.ndarray, d: np.ndarray, tol: float = 1e-9) -> tuple[float, np.ndarray] | None:
    """For singular A (not refuted): the one mu_e > 0 with an equilibrium, mu_e = -v'd / v'b, and v.

    None when A is not singular (then every mu_e gives an equilibrium).
    """
    N = _left_null_space(A, tol)
    if N.shape[1] != 1:
        return None
    v = N[:, 0] / np.linalg.norm(N[:, 0])
    if v @ b < 0:
        v = -v
    if not (v @ b > 0 and v @ d < 0):
        return None
    return float(-(v @ d) / (v @ b)), v


def _left_null_space(A: np.ndarray, tol: float) -> np.ndarray:
    """An orthonormal basis (columns) of {v : v'A = 0}, from the SVD (singular values <= tol |A|)."""
    U, s, _ = np.linalg.svd(A)
    return U[:, s <= tol * max(1.0, float(np.linalg.norm(A, 2)))]


def _vec(v: np.ndarray) -> str:
    return "[" + ", ".join(f"{x + 0.0:.6g}" for x in v) + "]"  # + 0.0 turns -0.0 into 0.0


# ----------------------------------------------------------------------------------------
# fixed input (Def. 3)


def equilibrium(A: np.ndarray, b: np.ndarray, d: np.ndarray, mu_e: float,
                near: np.ndarray | None = None) -> np.ndarray:
    """A solution eta_e of A eta_e + b mu_e + d = 0 (zero dynamics at rest under mu = mu_e).

    Nonsingular A: -A^-1 (b mu_e + d). Singular A: the equilibria form an affine set; the point of
    it closest to ``near`` (default: the least-norm one). Raises ValueError when there is none.
    """
    rhs = -(b * mu_e + d)
    if np.linalg.matrix_rank(A) == A.shape[0]:
        return np.linalg.solve(A, rhs)
    particular = np.linalg.lstsq(A, rhs, rcond=None)[0]
    if np.abs(A @ particular - rhs).max() > 1e-9 * max(1.0, float(np.abs(rhs).max())):
        raise ValueError(f"no equilibrium of the zero dynamics for mu_e = {mu_e:g}")
    if near is not None:
        R = scipy.linalg.null_space(A)
        particular = particular + R @ (R.T @ (np.asarray(near, dtype=float) - particular))
    return particular


def lyapunov_lmi(A: np.ndarray, names: tuple[str, ...], condition_cap: float | None = None) -> QuadraticLyapunov | None:
    """V = d'Pd maximising alpha_4 in A'P + PA <= -alpha_4 I with I <= P <= c I (an LMI via certify.sos).

    c defaults to twice the condition number of the Lyapunov-equation solution (so the LMI is
    feasible whenever A is Hurwitz). Returns None unless the solve is feasible AND the result
    passes the exact rational check.
    """
    n = A.shape[0]
    P0 = scipy.linalg.solve_continuous_lyapunov(A.T, -np.eye(n))
    cap = condition_cap or 2.0 * float(np.linalg.cond(P0))
    prog = SOSProgram(names, name="fixed-input LMI", margin=GRAM_MARGIN)
    d = Polynomial.variables_of(names)
    linear = np.eye(n, dtype=np.int64)
    V, _ = prog.sos_poly(linear, margin=0.0)
    norm2 = sum((x * x for x in d), Polynomial.zero(names))
    prog.add_sos(V - norm2, basis=linear)  # P >= I
    prog.add_sos(cap * norm2 - V, basis=linear)  # P <= c I
    alpha4 = prog.scalar("alpha4", nonneg=True)
    flow = [sum((float(A[i, j]) * d[j] for j in range(n)), Polynomial.zero(names)) for i in range(n)]
    V_dot = sum((V.diff(names[i]) * flow[i] for i in range(n)), Polynomial.zero(names))
    prog.add_sos(-V_dot - alpha4 * norm2, basis=linear)
    prog.maximize(alpha4)
    result = prog.solve(time_limit=TIME_LIMIT)
    if not result.feasible:
        return None
    P = quadratic_matrix(result.value(V), names)
    return exact_lyapunov(P, A, np.zeros(n), safety=0.999 * result.value(alpha4))


def quadratic_matrix(poly: Polynomial, names: tuple[str, ...], strict: bool = False) -> np.ndarray:
    """The symmetric P of the quadratic part of ``poly`` (poly = x'Px + other terms).

    ``strict``: a polynomial with any other nonzero term is not a quadratic form: P is all NaN.
    """
    n = len(names)
    P = np.zeros((n, n))
    for exponent, c in zip(poly.exponents, poly.coefficients):
        idx = [i for i in range(n) for _ in range(exponent[i])]
        if len(idx) != 2:
            if strict and c != 0:
                return np.full((n, n), np.nan)
            continue
        i, j = idx
        if i == j:
            P[i, i] += c
        else:
            P[i, j] += c / 2
            P[j, i] += c / 2
    return P


def exact_lyapunov(P: np.ndarray, A: np.ndarray, center: np.ndarray, safety: float) -> QuadraticLyapunov | None:
    """Rationalise P and prove P > 0 and -(A'P + PA) - alpha4 I > 0 exactly; alpha from eigenvalues."""
    P_exact = rational_matrix((P + P.T) / 2)
    A_exact = rational_matrix(A)
    L = -(A_exact.T * P_exact + P_exact * A_exact)
    P_num = np.array(P_exact, dtype=float)
    L_num = np.array(L, dtype=float)
    alpha4 = min(float(np.linalg.eigvalsh(L_num).min()) * 0.999, safety)
    if alpha4 <= 0:
        return None
    if not exact_positive_definite(P_exact):
        return None
    if not exact_positive_definite(L - sympy.Rational(rational(alpha4)) * sympy.eye(P.shape[0])):
        return None
    eig = np.linalg.eigvalsh(P_num)
    return QuadraticLyapunov(P_num, center, float(eig.min()), float(eig.max()), 2.0 * float(eig.max()),
                             float(rational(alpha4)), tuple(tuple(str(v) for v in P_exact.row(i))
                                                            for i in range(P.shape[0])))


# ----------------------------------------------------------------------------------------
# positive feedback (Def. 4) for a linear zero dynamics that is not Hurwitz


def stabilising_gain(A: np.ndarray, b: np.ndarray, r_weight: float = 1.0) -> tuple[np.ndarray, np.ndarray] | None:
    """LQR gain K (A - b K Hurwitz) and Riccati solution X for Q = I, R = r_weight; None if not stabilisable."""
    n = A.shape[0]
    B = b.reshape(n, 1)
    try:
        X = scipy.linalg.solve_continuous_are(A, B, np.eye(n), r_weight * np.eye(1))
    except (np.linalg.LinAlgError, ValueError):
        return None
    K = (B.T @ X).ravel() / r_weight
    if np.max(np.linalg.eigvals(A - B @ K[None, :]).real) >= 0:
        return None
    return K, X


def best_saturated_feedback(A: np.ndarray, b: np.ndarray, d: np.ndarray, names: tuple[str, ...], mu_e: float,
                            progress=None, eta_e: np.ndarray | None = None) -> SaturatedFeedback | None:
    """The saturated feedback with the largest certified region over LQR weights R in 1e-2..1e4.

    Regions are compared by the radius of the largest ball around eta_e inside {V <= rho}.
    A high-gain K saturates close to eta_e; a low-gain one decays slowly: the sweep finds the balance.
    """
    best, best_radius = None, -1.0
    for r_weight in np.logspace(-2, 4, 7):
        candidate = saturated_feedback(A, b, d, names, mu_e, r_weight=float(r_weight), progress=progress,
                                       eta_e=eta_e)
        if candidate is None:
            continue
        radius = np.sqrt(candidate.rho / candidate.lyapunov.alpha2)
        if progress:
            progress(f"saturated feedback with R = {r_weight:.0e}: region radius {radius:.4g}")
        if radius > best_radius:
            best, best_radius = candidate, radius
    return best


def saturated_feedback(A: np.ndarray, b: np.ndarray, d: np.ndarray, names: tuple[str, ...], mu_e: float,
                       r_weight: float = 1.0, epsilon_ratio: float = 0.1, progress=None,
                       eta_e: np.ndarray | None = None) -> SaturatedFeedback | None:
    """kappa = max(0, mu_e - K(eta - eta_e)) and the largest certified rho (see the module docstring).

    Saturated piece {K e >= mu_e}: eta' = A e - b mu_e (e = eta - eta_e), and the S-procedure asks
    -V'(e) - eps |e|^2 - tau1 (K e - mu_e) - tau2 (rho - V(e)) to be SOS in the basis (1, e), with
    tau1, tau2 >= 0: an LMI for each rho; rho is bisected (the set of feasible rho is an interval).
    """
    gain = stabilising_gain(A, b, r_weight)
    if gain is None or mu_e <= 0:
        return None
    K, X = gain
    n = A.shape[0]
    closed = A - np.outer(b, K)
    # The Riccati solution X is a Lyapunov matrix of A - bK whose ellipsoids fit the saturation
    # well (A_cl'X + X A_cl = -(I + K'R K)); normalised so that alpha1 = 1.
    X = X / float(np.linalg.eigvalsh(X).min())
    lyapunov = exact_lyapunov(X, closed, np.zeros(n), safety=np.inf)
    if lyapunov is None:
        return None
    epsilon = epsilon_ratio * lyapunov.alpha4
    P = lyapunov.P
    eta_e = equilibrium(A, b, d, mu_e) if eta_e is None else np.asarray(eta_e, dtype=float)
    e = Polynomial.variables_of(names)
    zero = Polynomial.zero(names)
    V = sum((float(P[i, j]) * e[i] * e[j] for i in range(n) for j in range(n)), zero)
    flow = [sum((float(A[i, j]) * e[j] for j in range(n)), zero) - float(b[i]) * mu_e for i in range(n)]
    V_dot = sum((V.diff(names[i]) * flow[i] for i in range(n)), zero)
    Ke = sum((float(K[i]) * e[i] for i in range(n)), zero)
    norm2 = sum((x * x for x in e), zero)
    basis = np.vstack([np.zeros((1, n), dtype=np.int64), np.eye(n, dtype=np.int64)])

    prog = SOSProgram(names, name="saturated piece", margin=GRAM_MARGIN)
    rho = prog.parameter("rho", 1.0)
    tau1 = prog.scalar("tau1", nonneg=True)
    tau2 = prog.scalar("tau2", nonneg=True)
    handle = prog.add_sos(-V_dot - epsilon * norm2 - tau1 * (Ke - mu_e) - tau2 * rho + tau2 * V, basis=basis,
                          symmetry=False)

    def feasible(value: float):
        prog.set_parameters(rho=value)
        result = prog.solve(time_limit=TIME_LIMIT)
        if progress:
            progress(f"saturated piece, rho = {value:.4g}: {result.status}")
        return result if result.feasible else None

    # The unsaturated piece needs no region; the saturated one becomes reachable once
    # {V <= rho} crosses K e = mu_e, i.e. for rho > mu_e^2 / (K P^-1 K').
    touch = mu_e**2 / float(K @ np.linalg.solve(P, K))
    low, high, best = 0.0, touch, None
    first = feasible(touch * 0.999)
    if first is None:
        return SaturatedFeedback(K, mu_e, eta_e, lyapunov, touch * 0.999, epsilon, (0.0, 0.0),
                                 np.zeros((n + 1, n + 1)), not np.any(d), r_weight)
    best, low = (touch * 0.999, first), touch * 0.999
    high = touch * 2.0
    while (result := feasible(high)) is not None and high < touch * 1e6:
        best, low, high = (high, result), high, high * 2.0
    for _ in range(30):
        if high / low < 1.01:
            break
        middle = np.sqrt(low * high)
        result = feasible(middle)
        if result is not None:
            best, low = (middle, result), middle
        else:
            high = middle
    rho_value, result = best
    gram = result.gram(handle)[0]
    return SaturatedFeedback(K, mu_e, eta_e, lyapunov, float(rho_value), epsilon,
                             (result.value(tau1), result.value(tau2)), gram, not np.any(d), r_weight)


def covering_scale(sat: SaturatedFeedback, eta0: np.ndarray, margin: float = 1.2) -> float:
    """For homogeneous zero dynamics (d = 0): the smallest s >= 1 with eta0 in the region for mu_e = s mu_e.

    eta_e and the region scale with s (eta_e(s) = s eta_e, rho(s) = s^2 rho), so eta0 is inside iff
    s^2 (c'Pc - rho) - 2 s c'P eta0 + eta0'P eta0 <= 0 with c = eta_e; returns inf if no s works.
    """
    P, c = sat.lyapunov.P, sat.eta_e
    a = float(c @ P @ c - sat.rho)
    b = -2.0 * float(c @ P @ eta0)
    q = float(eta0 @ P @ eta0)
    if q <= sat.rho:
        return 1.0
    if a >= 0:
        return float("inf")
    roots = np.roots([a, b, q])
    s = max((r.real for r in roots if abs(r.imag) < 1e-12 and r.real > 0), default=float("inf"))
    return max(1.0, margin * s)
