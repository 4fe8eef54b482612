"""The smallest certified gamma_min: a composite Lyapunov certificate of the full closed loop
(paper Theorem 2, proof in Appendix B: W = U + V, eq. lyapunov-total), found by bisection.

For a gamma profile gamma_i = c_i gamma (gamma = gamma_min) and the feedback kappa >= 0 of the
zero-dynamics certificate, with dphi = phi - Gamma kappa(eta) the closed loop under
mu = kappa(eta) is (eq. error-dynamics)

    dphi' = A_gamma dphi - Gamma (dkappa/deta) q(eta, Gamma kappa(eta) + dphi),
    eta'  = q(eta, Gamma kappa(eta) + dphi).

**Scaled coordinates.** With s = gamma / gamma_ref (gamma_ref the problem's gamma_min) and
D(s) = diag(1, s, ..., s^(r-1)), A_gamma = diag(-gamma_i) + superdiag(1) satisfies
D^-1 A_gamma D = s A_ref, and phi_1 = h is unchanged. With w = D^-1 dphi and e = eta - eta_e,
a kappa that follows gamma (kappa_gamma = s^r kappa, ``kappa["gamma_scaling"]``; it keeps
h_d = Gamma_1 kappa fixed) gives D^-1 Gamma kappa_gamma = Gamma_ref kappa: when q sees phi only
through h, the whole closed loop depends on gamma through the single term s A_ref w. Otherwise
(q sees phi_2.., or kappa does not follow gamma) the data are Laurent polynomials in s; every
power s^k is its own program parameter, so the compiled SOS program is re-used for every
bisection step (only ``set_parameters`` changes).

**Certificate.** W(z) = z'Pz, z = (w, e), P free (cross terms included: dphi'P dphi + V(eta) is
the special case the proof uses), with W' <= -lambda W:

* one piece for a constant kappa (fixed input, Def. 3): global LMI for linear systems, SOS with
  Putinar multipliers for the domain's bounds (expressed in z) for polynomial ones;
* one piece for a constant kappa on a RECAST closed loop (sin/cos of an eta coordinate, rational terms;
  ``_recast_closed_loop``, ``build_recast_program``): W = y'Py in the exact recast variables y (an angle
  e_j as (sin e_j, cos e_j - 1)), W' + lambda W <= 0 multiplied through by the common denominator D, which
  the same program proves positive, with S-procedure multipliers for the domain (arc constraints, bounds)
  and free multipliers for the circle equalities;
* two pieces for the saturated kappa = max(0, mu_e - K(eta - eta_e)): the unsaturated piece is
  linear through the origin (an LMI, global on that piece); the saturated half-space
  {K e >= mu_e} is certified on the region {W <= 1} by an S-procedure
  -W' - lambda W - tau1 (K e - mu_e) - tau2 (1 - W) SOS in the basis (1, z), tau1 >= 0 a decision,
  tau2 > 0 a parameter swept on a grid (tau2 * W would be bilinear). A quadratic W cannot work on
  a half-space through the equilibrium for unstable A (certify/lmi.py's docstring), hence the
  offset mu_e > 0 and the regional claim. W is continuous in x (dphi is a Lipschitz function of
  x) and the flow is continuous, so decrease on each closed piece gives decrease of W's Dini
  derivative along solutions. The region must contain the problem's x0 (W(z0) <= 1).

mu = kappa(eta) >= 0 holds by construction (max(0, .) or a constant mu_e >= 0), so the barrier
constraint holds along the certified closed loop; with W as CLF and the lambda found, the
CLF-CBF-QP (eq. clf-cbf-qp) is feasible on the region (its corollary): u with mu(x, u) = kappa
satisfies both constraints.

**Fixed input.** For a constant kappa, dkappa/deta = 0 and dphi' = A_gamma dphi decouples:
Theorem 1's proof gives boundedness for every gamma > 0, so gamma does not matter; the tool
says so, checks the composite certificate at several gammas and reports gamma_min as the
smallest gamma checked (``gamma_matters = False``).

A gamma is ``certified`` only if the SOS engine's sound verification passed AND an independent
check (dense sampling of W' + lambda W <= 0 on the region under the true kappa, and an ipopt
search per piece, certify.verification.falsify) found no violation. Solver trouble is
``unknown`` (re-solved once with tighter settings), never success.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg
import sympy

from certify import verification
from certify.certificate import Certificate
from certify.errors import CertifyError
from certify.normal_form import NormalForm, cascade
from certify.sos import Polynomial, SOSProgram, verify

Progress = Callable[[str], None]

TIME_LIMIT = 30.0
GRAM_MARGIN = 1e-7
TAU2_GRID = (0.3, 1.0, 0.1, 3.0, 0.03, 10.0, 0.01)
OUTER_GRID = (2.0, 1.25, 5.0)
"""polynomial kappa: outer ellipsoids B = {z'M z <= c} tried, M the linearisation's Lyapunov shape normalised to the
target (x0 on its unit level, or the zero-dynamics target inside its unit level)."""
ZD_TARGET_FRACTION = 0.25
"""polynomial kappa, x0 not certifiable: the region must contain {w = 0, V(e) <= f rho_V} with this f."""
X0_DOUBLINGS = 4
FIXED_INPUT_FACTORS = (0.125, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0)
"""gammas (times the problem's gamma_min) at which a fixed-input composite certificate is checked."""
TIGHT_OPTIONS = {"max_iter": 400, "tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}
CERTIFIED, NOT_CERTIFIED, UNKNOWN = "certified", "not certified", "unknown"
POLYNOMIAL_KINDS = ("polynomial", "user")
S = sympy.Symbol("s_gamma", positive=True)


# ----------------------------------------------------------------------------------------
# the closed loop in scaled coordinates, data as Laurent polynomials in s


Laurent = dict  # {power k: Polynomial in z}: sum_k s^k p_k


@dataclass(frozen=True)
class Piece:
    """One piece of the closed loop: z' = flow(z; s) on {halfspace_j(z) >= 0}."""

    name: str
    flow: tuple[Laurent, ...]
    halfspaces: tuple[Polynomial, ...]
    contains_origin: bool
    linear: bool


@dataclass(frozen=True)
class RecastData:
    """A closed loop recast exactly to polynomials (certify.recast), in y = the recast variables.

    ``coordinates`` are the original closed-loop coordinates (w, e); each angle e_j in ``angles``
    becomes (sin e_j, cos e_j - 1) (shifted so that the equilibrium is y = 0 and the circle
    equality sin^2 + (cos - 1)^2 + 2 (cos - 1) = 0 has no constant term), every other coordinate
    stays. The flow of each piece is F / denominator (F Laurent in s, the denominator s-free and
    proved positive on the region by the program). ``equalities`` (== 0) and the loop's ``box``
    (>= 0, with the arc constraints) hold at every true state of the domain.
    """

    coordinates: tuple[str, ...]
    angles: tuple[tuple[str, str, str], ...]  # (coordinate, sin variable, cos - 1 variable)
    coordinate_bounds: dict  # {coordinate: (lo, hi)} (angles: the domain bounds in e)
    equalities: tuple[Polynomial, ...]
    denominator: Polynomial
    true_flow: Callable | None  # (coords (N, n_c), s) -> d coords/dt (N, n_c), the TRUE closed loop (numpy)
    true_sympy: tuple | None  # (coordinate symbols, expressions with S) for ipopt on the true closed loop
    notes: tuple[str, ...] = ()


@dataclass(frozen=True)
class ClosedLoop:
    """The CBF-constrained closed loop under mu = kappa(eta), in z = (w, e) (see module docstring)."""

    variables: tuple[str, ...]
    r: int
    pieces: tuple[Piece, ...]
    box: tuple[Laurent, ...]  # domain bounds in z, g(z; s) >= 0 (polynomial problems)
    box_text: tuple[str, ...]
    gamma_ref: float
    ratios: tuple[float, ...]
    eta_e: np.ndarray
    kappa_kind: str
    kappa_power: int  # kappa_gamma = s^power kappa_ref
    mu_e: float
    K: np.ndarray | None
    sees_only_h: bool
    notes: tuple[str, ...]
    z_of_x: Callable[[np.ndarray, float], np.ndarray]
    powers: tuple[int, ...]
    domain: tuple = ()  # polynomial kappa: (x - lo, hi - x, text) per bound, Laurent in s (reported, not used)
    kappa_ref: Polynomial | None = None  # polynomial kappa at gamma_ref, in e = eta - eta_e
    recast: RecastData | None = None  # a recast (trig / rational) closed loop: z are the recast variables

    @property
    def is_recast(self) -> bool:
        return self.recast is not None

    @property
    def polynomial(self) -> bool:
        return self.kappa_kind in POLYNOMIAL_KINDS

    @property
    def fixed_input(self) -> bool:
        return self.kappa_kind == "constant"

    def flow_at(self, piece: Piece, s: float) -> list[Polynomial]:
        return [_laurent_value(f, s, self.variables) for f in piece.flow]

    def box_at(self, s: float) -> list[Polynomial]:
        return [_laurent_value(g, s, self.variables) for g in self.box]


def _laurent_value(data: Laurent, s: float, variables) -> Polynomial:
    return sum((float(s) ** k * p for k, p in data.items()), Polynomial.zero(variables))


def _laurent(expr: sympy.Expr, symbols: Sequence[sympy.Symbol], variables: tuple[str, ...]) -> Laurent:
    """Split a polynomial in z with coefficients Laurent in s into {k: p_k}."""
    groups: dict[int, list] = {}
    for term in sympy.Add.make_args(sympy.expand(expr)):
        coefficient, power = term.as_coeff_exponent(S)
        if S in coefficient.free_symbols:
            raise CertifyError(f"gamma enters the closed loop non-polynomially ({sympy.sstr(term)})")
        groups.setdefault(int(power), []).append(coefficient)
    out = {}
    for k, terms in groups.items():
        p = Polynomial.from_sympy(sympy.Add(*terms), list(symbols))
        keep = np.abs(p.coefficients) > 1e-12 * max(1.0, float(np.abs(p.coefficients).max(initial=0.0)))
        p = Polynomial.from_terms(p.exponents[keep], p.coefficients[keep], variables) if p.nterms else p
        if p.nterms:
            out[k] = p
    return out or {0: Polynomial.zero(variables)}


def _ratios(nf: NormalForm, profile: Sequence[float] | None) -> tuple[float, ...]:
    r = nf.relative_degree
    if profile is None:
        base = [float(g) for g in nf.cascade.gamma]
    else:
        base = [float(c) for c in profile]
        if len(base) != r or any(not (c > 0) for c in base):
            raise CertifyError(f"a gamma profile needs {r} positive ratios, got {list(profile)}")
    return tuple(c / min(base) for c in base)


def _policy_inputs(nf: NormalForm, mu: sympy.Expr) -> dict:
    """Several inputs: u of the declared min-norm filter with mu(x, u) = mu (and the [filter] equalities)."""
    from certify.filters import reference_expressions

    problem = nf.problem
    u_ref, _ = reference_expressions(problem)
    rows = [list(nf.LgLf)]
    targets = [mu - (nf.mu - sum(nf.LgLf[j] * u for j, u in enumerate(nf.inputs)))]
    for equality in problem.filter.equalities:
        rows.append([sympy.diff(equality, u) for u in nf.inputs])
        targets.append(-equality.subs({u: 0 for u in nf.inputs}))
    M, c, u_ref = sympy.Matrix(rows), sympy.Matrix(targets), sympy.Matrix(list(u_ref))
    u = u_ref + M.T * (M * M.T).inv() * (c - M * u_ref)
    return dict(zip(nf.inputs, u))


def polynomial_kappa(nf: NormalForm, certificate: Certificate) -> sympy.Expr:
    """The certificate's polynomial kappa(eta) at the problem's gamma (over eta1..), built from numbers.

    The designed square (``design`` "square of ...") is rebuilt from mu_e, K, eta_e as
    (2 mu_e - K (eta - eta_e))^2 / (4 mu_e), so kappa >= 0 holds exactly; a user kappa is the
    problem's [feedback] kappa at gamma = gamma_min. Both are compared with the stored expression.
    """
    from certify.expressions import parse_expression
    from certify.problem import GAMMA

    kappa = certificate.kappa or {}
    eta = list(nf.eta_symbols)
    stored = parse_expression(kappa["expression"], {str(s): s for s in eta}, key="kappa.expression")
    if kappa.get("kind") == "polynomial" and "square" in str(kappa.get("design", "")):
        mu_e = sympy.Float(kappa["mu_e"])
        deviation = sum((sympy.Float(k) * (s - sympy.Float(c)) for k, s, c in zip(kappa["K"], eta, kappa["eta_e"])),
                        sympy.Integer(0))
        built = (2 * mu_e - deviation) ** 2 / (4 * mu_e)
    elif kappa.get("kind") == "user" and nf.problem.kappa is not None:
        built = nf.problem.kappa.subs(GAMMA, sympy.nsimplify(min(nf.cascade.gamma)))
    else:
        built = stored
    gap = sympy.Poly(sympy.expand(built - stored), *eta) if eta else None
    scale = max([1.0] + [abs(float(c)) for c in sympy.Poly(sympy.expand(stored), *eta).coeffs()])
    if gap is not None and any(abs(float(c)) > 1e-9 * scale for c in gap.coeffs()):
        raise CertifyError("the certificate's kappa expression does not match the kappa rebuilt from its numbers")
    return built


def kappa_expression(certificate: Certificate, nf: NormalForm) -> sympy.Expr | None:
    """kappa(eta) over eta1.. and gamma for simulations, including polynomial kinds (following gamma as
    ``gamma_scaling`` says); other kinds as certify.validation.kappa_expression."""
    from certify.problem import GAMMA
    from certify.validation import kappa_expression as base_expression

    kappa = certificate.kappa or {}
    if kappa.get("kind") not in POLYNOMIAL_KINDS:
        return base_expression(certificate, nf)
    base = polynomial_kappa(nf, certificate)
    scaling = kappa.get("gamma_scaling")
    if scaling:
        base = (GAMMA / sympy.Float(scaling["gamma_min"])) ** scaling["power"] * base
    return base


def _z_of_x_map(nf: NormalForm, ratios, gamma_ref: float, eta_e: np.ndarray, power: int, kappa_of):
    """x -> z = (D^-1 (T xi - Gamma kappa_ref(eta) (gamma/gamma_ref)^power), eta - eta_e) at a given gamma.

    ``kappa_of(eta, eta - eta_e)`` is kappa at gamma_ref (a float).
    """
    r = nf.relative_degree
    xi_fn = sympy.lambdify(nf.states, list(nf.xi), modules="numpy")
    eta_fn = sympy.lambdify(nf.states, list(nf.eta), modules="numpy")

    def z_of_x(x: np.ndarray, gamma: float) -> np.ndarray:
        s = gamma / gamma_ref
        c = cascade([sympy.nsimplify(ci * gamma) for ci in ratios])
        T = np.array(c.T, dtype=float)
        Gamma = np.array(c.Gamma, dtype=float).ravel()
        xi = np.array(xi_fn(*x), dtype=float).ravel()
        eta0 = np.array(eta_fn(*x), dtype=float).ravel()
        ee = eta0 - eta_e
        dphi = T @ xi - Gamma * kappa_of(eta0, ee) * s**power
        return np.concatenate([dphi / s ** np.arange(r), ee])

    return z_of_x


def closed_loop(nf: NormalForm, certificate: Certificate, profile: Sequence[float] | None = None) -> ClosedLoop:
    """Build the closed loop of the module docstring from the zero-dynamics certificate."""
    kappa = certificate.kappa or {}
    kind = kappa.get("kind")
    if kind not in ("constant", "saturated-linear", *POLYNOMIAL_KINDS):
        raise CertifyError(f"no composite certificate for a kappa of kind {kind!r} (constant, saturated-linear, "
                           "polynomial and user are supported)")
    if nf.inversion.leftover:
        raise CertifyError("the closed loop keeps states that x -> (phi, eta) cannot express")
    r, N = nf.relative_degree, len(nf.eta)
    ratios = _ratios(nf, profile)
    gamma_ref = float(min(nf.cascade.gamma))
    eta_e = np.array(certificate.eta_e, dtype=float)
    mu_e = float(kappa.get("mu_e", certificate.mu_e or 0.0))
    K = np.array(kappa["K"], dtype=float) if kind == "saturated-linear" else None
    polynomial_kind = kind in POLYNOMIAL_KINDS
    kappa_eta = polynomial_kappa(nf, certificate) if polynomial_kind else None
    notes = []
    scaling = kappa.get("gamma_scaling")
    if scaling:
        power = int(scaling["power"])
        if abs(float(scaling["gamma_min"]) - gamma_ref) > 1e-12:
            raise CertifyError("kappa's gamma_scaling refers to another gamma_min")
    elif kind == "constant" and nf.internal_sees_only_h:
        power = r
        notes.append("the constant kappa = mu_e carries no gamma_scaling; it is taken to follow gamma as "
                     "mu_e (gamma/gamma_ref)^r, which keeps h_e = Gamma_1 mu_e and the zero dynamics fixed (a fixed "
                     "mu_e would move h_e = mu_e / (gamma_1...gamma_r) and with it the equilibrium)")
    else:
        power = 0
    names = tuple([f"w{i + 1}" for i in range(r)] + [f"e{j + 1}" for j in range(N)])
    w = [sympy.Symbol(n, real=True) for n in names[:r]]
    e = [sympy.Symbol(n, real=True) for n in names[r:]]
    symbols = w + e
    gammas = [sympy.nsimplify(c) * sympy.nsimplify(gamma_ref) * S for c in ratios]
    cas = cascade(gammas)
    D = sympy.diag(*[S**i for i in range(r)])
    eta = [sympy.Float(v) + ej for v, ej in zip(eta_e, e)]
    eta_sub = dict(zip(nf.eta_symbols, eta))
    sigma = S**power

    def raw_flows(kappa_ref: sympy.Expr, expand: bool = True) -> list[sympy.Expr]:
        mu = sigma * kappa_ref
        phi = cas.Gamma * mu + D * sympy.Matrix(w)
        xi_of_phi = dict(zip(nf.xi_symbols, cas.T.inv() * phi))
        tidy = sympy.expand if expand else (lambda x: x)
        if nf.multi_input:
            inputs = _policy_inputs(nf, nf_mu_symbol)
            q_x = [expr.subs(inputs) for expr in nf.internal_x]
            q_x = [expr.subs(nf_mu_symbol, mu) for expr in q_x]
            q = [tidy(expr.subs(nf.inversion.solved).subs(xi_of_phi).subs(eta_sub)) for expr in q_x]
        else:
            q = [tidy(expr.subs(xi_of_phi).subs(eta_sub)) for expr in nf.internal_xi]
        dkappa = [sympy.diff(sigma * kappa_ref, ej) for ej in e]
        kappa_dot = sum((dk * qj for dk, qj in zip(dkappa, q)), sympy.Integer(0))
        A_ref = cascade([sympy.nsimplify(c) * sympy.nsimplify(gamma_ref) for c in ratios]).A_gamma
        w_dot = S * (A_ref * sympy.Matrix(w)) - (D.inv() * cas.Gamma) * kappa_dot
        return [*list(w_dot), *q]

    def flows(kappa_ref: sympy.Expr, saturated: bool) -> tuple[Laurent, ...]:
        return tuple(_laurent(x, symbols, names) for x in raw_flows(kappa_ref))

    def state_in_z(state, mu: sympy.Expr) -> sympy.Expr:
        phi = cas.Gamma * mu + D * sympy.Matrix(w)
        xi_of_phi = dict(zip(nf.xi_symbols, cas.T.inv() * phi))
        return nf.inversion.solved[state].subs(xi_of_phi).subs(eta_sub)

    from certify.zero_dynamics import MU as nf_mu_symbol

    pieces = []
    if polynomial_kind:
        kappa_e = sympy.expand(kappa_eta.subs(eta_sub))
        try:
            sympy.Poly(kappa_e, *e)
        except sympy.PolynomialError as error:
            raise CertifyError(f"kappa(eta) = {sympy.sstr(kappa_eta)} is not a polynomial: the composite SOS "
                               "certificate needs a polynomial closed loop") from error
        try:
            flow = flows(kappa_e, False)
        except (CertifyError, sympy.PolynomialError, ValueError, TypeError) as error:
            raise CertifyError("the closed loop under the polynomial kappa is not polynomial in (dphi, eta) "
                               f"(sin/cos or rational terms need recasting, which the composite certificate does "
                               f"for a fixed-input (constant) kappa only): {error}") from error
        pieces.append(Piece("polynomial kappa", flow, (), True, all(p.degree <= 1 for f in flow for p in f.values())))
        notes.append("polynomial kappa: the closed loop is polynomial in z (no recasting), so the SOS identity holds "
                     "for every z and the certificate is the region {W <= 1}, not a subset of the domain box; "
                     "whether the region lies in the domain is sampled and reported")
    elif kind == "constant" and _needs_recast(nf):
        return _recast_closed_loop(nf, names, w, e, raw_flows(sympy.Float(mu_e), expand=False),
                                   {state: state_in_z(state, sigma * sympy.Float(mu_e)) for state in nf.problem.bounds},
                                   ratios=ratios, gamma_ref=gamma_ref, eta_e=eta_e, mu_e=mu_e, power=power,
                                   notes=notes)
    elif kind == "constant":
        flow = flows(sympy.Float(mu_e), False)
        linear = all(p.degree <= 1 for f in flow for p in f.values())
        pieces.append(Piece("fixed input", flow, (), True, linear))
    else:
        deviation = sum((sympy.Float(k) * ej for k, ej in zip(K, e)), sympy.Integer(0))
        unsat = flows(sympy.Float(mu_e) - deviation, False)
        sat = flows(sympy.Integer(0), True)
        Ke = Polynomial.from_sympy(deviation - sympy.Float(mu_e), symbols)
        pieces.append(Piece("unsaturated (kappa > 0)", unsat, (-1.0 * Ke,), True, True))
        pieces.append(Piece("saturated (kappa = 0)", sat, (Ke,), False, True))

    box, box_text = [], []
    domain = []
    if polynomial_kind:
        phi = cas.Gamma * (sigma * sympy.expand(kappa_eta.subs(eta_sub))) + D * sympy.Matrix(w)
        xi_of_phi = dict(zip(nf.xi_symbols, cas.T.inv() * phi))
        for state, (lo, hi) in nf.problem.bounds.items():
            x_expr = nf.inversion.solved[state].subs(xi_of_phi).subs(eta_sub)
            domain.append((_laurent(sympy.expand(x_expr - lo), symbols, names),
                           _laurent(sympy.expand(hi - x_expr), symbols, names), f"{sympy.sstr(lo)} <= {state} <= "
                           f"{sympy.sstr(hi)}"))
    elif nf.linear is None and nf.problem.bounds:
        mu = sigma * sympy.Float(mu_e)
        phi = cas.Gamma * mu + D * sympy.Matrix(w)
        xi_of_phi = dict(zip(nf.xi_symbols, cas.T.inv() * phi))
        for state, (lo, hi) in nf.problem.bounds.items():
            x_expr = nf.inversion.solved[state].subs(xi_of_phi).subs(eta_sub)
            g = sympy.expand((x_expr - lo) * (hi - x_expr))
            box.append(_laurent(g, symbols, names))
            box_text.append(f"{sympy.sstr(lo)} <= {state} <= {sympy.sstr(hi)}")
        if nf.problem.constraints:
            notes.append("the domain's extra constraints are not used by the composite certificate (bounds only)")
    elif nf.problem.bounds:
        notes.append("linear system: the composite certificate is global in x (the domain bounds are not needed)")

    kappa_num = sympy.lambdify(list(nf.eta_symbols), kappa_eta, modules="numpy") if polynomial_kind else None

    def kappa_of(eta0: np.ndarray, ee: np.ndarray) -> float:
        if kappa_num is not None:
            return float(kappa_num(*eta0))
        return mu_e if K is None else max(0.0, mu_e - float(K @ ee))

    z_of_x = _z_of_x_map(nf, ratios, gamma_ref, eta_e, power, kappa_of)

    powers = sorted({k for piece in pieces for f in piece.flow for k in f} | {k for g in box for k in g})
    return ClosedLoop(names, r, tuple(pieces), tuple(box), tuple(box_text), gamma_ref, ratios, eta_e, kind, power,
                      mu_e, K, nf.internal_sees_only_h, tuple(notes), z_of_x, tuple(powers), tuple(domain),
                      None if kappa_eta is None else _laurent(sympy.expand(kappa_eta.subs(eta_sub)), symbols, names)[0])


# ----------------------------------------------------------------------------------------
# recast closed loops (trig of a coordinate, rational terms): fixed-input kappa


RECAST_FLOW_RESIDUAL = 1e-9
"""largest constant term of the recast flow at the equilibrium accepted as rounding of eta_e (dropped, noted)."""


def _needs_recast(nf: NormalForm) -> bool:
    """Whether the internal dynamics are not polynomial in (xi, eta) (sin/cos, rational terms)."""
    exprs = nf.internal_x if nf.multi_input else nf.internal_xi
    symbols = [*nf.xi_symbols, *nf.eta_symbols] if not nf.multi_input else list(nf.states)
    for expr in exprs:
        expr = sympy.sympify(expr) if not isinstance(expr, sympy.Basic) else expr
        if expr.atoms(sympy.sin, sympy.cos, sympy.tan) or not expr.is_polynomial(*symbols):
            return True
    return False


def _split_powers(expr: sympy.Expr) -> dict[int, sympy.Expr]:
    groups: dict[int, list] = {}
    for term in sympy.Add.make_args(sympy.expand(expr)):
        coefficient, power = term.as_coeff_exponent(S)
        if S in coefficient.free_symbols:
            raise CertifyError(f"gamma enters the recast closed loop non-polynomially ({sympy.sstr(term)})")
        groups.setdefault(int(power), []).append(coefficient)
    return {k: sympy.Add(*v) for k, v in groups.items()}


def _recast_closed_loop(nf: NormalForm, names, w, e, raw: list, box_states: dict, *, ratios, gamma_ref, eta_e, mu_e,
                        power, notes) -> ClosedLoop:
    """The fixed-input closed loop recast exactly (certify.recast), in y (RecastData's docstring).

    w' = s A_ref w is linear; eta' = q(eta, Gamma mu_e + D w) carries the sin/cos and rational
    terms. Each component (with s kept as a symbol) is written N / D; the distinct denominators,
    normalised to 1 at the equilibrium, are multiplied into one common denominator, which the
    composite program proves positive on the region before multiplying W' + lambda W <= 0 by it.
    """
    import dataclasses

    from certify.recast import recast

    r = len(w)
    coords = [*w, *e]
    coord_names = tuple(str(c) for c in coords)
    bounds_e: dict = {}
    angle_states = {}
    for state, (lo, hi) in nf.problem.bounds.items():
        solved = nf.inversion.solved[state]
        if solved in nf.eta_symbols:
            j = list(nf.eta_symbols).index(solved)
            bounds_e[e[j]] = (float(lo) - float(eta_e[j]), float(hi) - float(eta_e[j]))
            angle_states[state] = e[j]
    box_exprs = []
    for state, x_expr in box_states.items():
        lo, hi = nf.problem.bounds[state]
        box_exprs.append((state, (x_expr - lo) * (hi - x_expr), f"{sympy.sstr(lo)} <= {state} <= {sympy.sstr(hi)}"))
    try:
        first = recast(list(raw), coords, bounds_e)  # which angles there are, and whether they also appear bare
        box_exprs = [(state, g, text) for state, g, text in box_exprs
                     if not (state in angle_states and angle_states[state] in first.angles
                             and angle_states[state] not in first.bare)]  # those are the arc constraints
        rc = recast(list(raw) + [g for _, g, _ in box_exprs], coords, bounds_e)
    except CertifyError as error:
        raise CertifyError(f"the fixed-input closed loop cannot be recast exactly: {error}") from error
    angle_of = {x: pair for x, pair in rc.angles.items()}
    # y variables: w, then per eta coordinate either (sin, cos - 1[, bare angle]) or the coordinate itself
    y_syms, y_names, shift = [], [], {}
    angles = []
    for v in rc.variables:
        name = str(v)
        if any(v == c for _, c in angle_of.values()):
            name = f"{name}m1"  # cos - 1
            u = sympy.Symbol(name, real=True)
            shift[v] = u + 1
            y_syms.append(u)
        else:
            y_syms.append(v)
        y_names.append(name)
    for x, (sv, cv) in angle_of.items():
        angles.append((str(x), str(sv), f"{cv}m1"))
    y_names = tuple(y_names)
    sym_of = dict(zip(rc.variables, y_syms))

    def to_y(expr: sympy.Expr) -> sympy.Expr:
        return sympy.expand(expr.xreplace(shift).xreplace({v: sym_of[v] for v in rc.variables if v not in shift}))

    rcS = dataclasses.replace(rc, variables=rc.variables + (S,))
    derivatives = rc.time_derivatives(dict(zip(coords, raw)))
    parts = []
    for v in rc.variables:
        num, den = rcS.rewrite(derivatives[v])
        den_poly = sympy.Poly(den, S)
        if den_poly.degree() > 0:
            if len(den_poly.terms()) != 1:
                raise CertifyError(f"gamma enters a denominator of the closed loop ({sympy.sstr(den)})")
            (k,), coefficient = den_poly.terms()[0]
            num, den = num * S ** (-k), coefficient
        num, den = to_y(num), to_y(den)
        at0 = float(den.subs({y: 0 for y in y_syms})) if not den.is_number else float(den)
        if at0 == 0:
            raise CertifyError(f"a denominator of the recast closed loop vanishes at the equilibrium ({sympy.sstr(den)})")
        parts.append((sympy.expand(num / at0), sympy.expand(den / at0)))
    denominators: list[sympy.Expr] = []
    for _, den in parts:
        if den.is_number:
            continue
        p = Polynomial.from_sympy(den, y_syms)
        if not any(p.nterms == q.nterms and float(np.abs((p - q).coefficients).max(initial=0.0)) <= 1e-12
                   for q in (Polynomial.from_sympy(d, y_syms) for d in denominators)):
            denominators.append(den)
    common = sympy.Mul(*denominators) if denominators else sympy.Integer(1)
    flow, offset = [], 0.0
    for num, den in parts:
        if den.is_number:
            F = num * common / den
        else:
            match = next(d for d in denominators if float(np.abs((Polynomial.from_sympy(d, y_syms) -
                                                                  Polynomial.from_sympy(den, y_syms)).coefficients)
                                                          .max(initial=0.0)) <= 1e-12)
            F = num * sympy.Mul(*[d for d in denominators if d is not match])
        laurent = _laurent(sympy.expand(F), y_syms, y_names)
        cleaned = {}
        for k, poly in laurent.items():
            constant = float(poly.evaluate(np.zeros(len(y_names))))
            scale = max(1.0, float(np.abs(poly.coefficients).max(initial=0.0)))
            if abs(constant) > RECAST_FLOW_RESIDUAL * scale:
                raise CertifyError(f"the recast closed loop does not vanish at the equilibrium ({constant:.3g}): "
                                   "eta_e is not accurate")
            offset = max(offset, abs(constant))
            cleaned[k] = poly - constant if constant else poly
        flow.append(cleaned)
    denominator = Polynomial.from_sympy(sympy.expand(common), y_syms)
    equalities = tuple(Polynomial.from_sympy(to_y(g), y_syms) for g in rc.equalities)
    for g in equalities:
        if abs(float(g.evaluate(np.zeros(len(y_names))))) > 0:
            raise CertifyError("internal: a recast equality has a constant term in y")
    box, texts = [], []
    for g in rc.inequalities:  # arc constraints (and Taylor enclosures of bare angles): s-free
        box.append({0: Polynomial.from_sympy(to_y(g), y_syms)})
    texts += [n for n in rc.notes]
    for state, g, text in box_exprs:
        num, den = rcS.rewrite(g)
        if not den.is_number:
            raise CertifyError(f"the domain bound {text} is not polynomial in the recast variables")
        box.append(_laurent(to_y(num / den), y_syms, y_names))
        texts.append(text)
    # the TRUE closed loop in the original coordinates (no recasting): for the independent check
    true_fn = sympy.lambdify([*coords, S], list(raw), modules="numpy")

    def true_flow(points: np.ndarray, s: float) -> np.ndarray:
        with np.errstate(all="ignore"):
            out = true_fn(*points.T, s)
        return np.column_stack([np.broadcast_to(np.asarray(v, dtype=float), (len(points),)) for v in out])

    recast_notes = tuple(rc.notes) + (
        (f"the recast flow's constant terms (max {offset:.1e}, the rounding of the numerically computed eta_e) were "
         "dropped: the certificate is for the equilibrium exactly at eta_e",) if offset else ()) + (
        f"exact recasting (certify.recast): y = ({', '.join(y_names)}), flow = F / D with D = "
        f"{sympy.sstr(sympy.expand(common))} proved positive on the region (no Taylor truncation"
        + (", except recast.py's sound enclosures of bare angles" if rc.bare else "") + ")",)
    data = RecastData(coord_names, tuple(angles), {str(k): v for k, v in bounds_e.items()}, equalities, denominator,
                      true_flow, (tuple(coords), tuple(raw)), recast_notes)
    z_plain = _z_of_x_map(nf, ratios, gamma_ref, eta_e, power, lambda eta0, ee: mu_e)

    def z_of_x(x: np.ndarray, gamma: float) -> np.ndarray:
        return recast_y(data, y_names, z_plain(x, gamma)[None, :])[0]

    pieces = (Piece("fixed input (recast)", tuple(flow), (), True, False),)
    powers = sorted({k for f in flow for k in f} | {k for g in box for k in g})
    notes = list(notes) + list(recast_notes) + ["fixed input, recast closed loop: W = y'Py in the recast variables y (sin/cos of the "
                           "angles on the circle), W' <= -lambda W multiplied by the positive denominator and "
                           "certified on the domain (arc constraints, bounds) and the circle by the S-procedure"]
    return ClosedLoop(y_names, r, pieces, tuple(box), tuple(texts), gamma_ref, ratios, eta_e, "constant", power, mu_e,
                      None, nf.internal_sees_only_h, tuple(notes), z_of_x, tuple(powers), (), None, data)


def recast_y(recast: RecastData | dict, y_names: Sequence[str], coords: np.ndarray) -> np.ndarray:
    """y (N, n_y) of original closed-loop coordinates (N, n_c): sin, cos - 1 of the angles, the rest as they are."""
    if isinstance(recast, dict):
        coordinates, angles = recast["coordinates"], [tuple(a) for a in recast["angles"]]
    else:
        coordinates, angles = recast.coordinates, recast.angles
    column = {name: coords[:, i] for i, name in enumerate(coordinates)}
    for x, sv, cv in angles:
        column[sv] = np.sin(column[x])
        column[cv] = np.cos(column[x]) - 1.0
    return np.column_stack([column[name] for name in y_names])


def recast_y_dot(recast: RecastData | dict, y_names: Sequence[str], coords: np.ndarray,
                 coords_dot: np.ndarray) -> np.ndarray:
    """d/dt y from the coordinates and their derivatives (chain rule through sin and cos)."""
    if isinstance(recast, dict):
        coordinates, angles = recast["coordinates"], [tuple(a) for a in recast["angles"]]
    else:
        coordinates, angles = recast.coordinates, recast.angles
    column = {name: coords_dot[:, i] for i, name in enumerate(coordinates)}
    value = {name: coords[:, i] for i, name in enumerate(coordinates)}
    for x, sv, cv in angles:
        column[sv] = np.cos(value[x]) * column[x]
        column[cv] = -np.sin(value[x]) * column[x]
    return np.column_stack([column[name] for name in y_names])


def build_recast_program(loop: ClosedLoop) -> CompositeProgram:
    """Fixed-input recast closed loop: W = y'Py with, in one program (gamma through parameters),

    * -(grad W . F) - lambda D W - sum_j sigma_j g_j - sum_k l_k e_k SOS, sigma_j SOS quadratic forms
      (vanishing at y = 0), l_k free polynomials without constant term, g_j >= 0 the domain in y (bounds,
      arc constraints), e_k = 0 the circle equalities: W' + lambda W <= 0 wherever D > 0, g >= 0, e = 0;
    * D - sum_j tau_j g_j - sum_k m_k e_k SOS with a Gram margin and the constant monomial in the basis,
      tau_j >= 0 constants, m_k free constants: D > 0 on the region (so multiplying through was sound);
    * the region is the largest {W <= rho} inside {g >= 0} (``_largest_sublevel_in_box``; ellipsoid in
      y, hence on the circle too).

    ``SOSProgram.add_nonneg_on`` is not used for the decrease claim: its multipliers always contain the
    constant monomial, which a claim vanishing at the equilibrium cannot carry.
    """
    names = loop.variables
    n = len(names)
    rd = loop.recast
    prog = SOSProgram(names, margin=GRAM_MARGIN, name="composite W (recast, fixed input)")
    theta = {k: (1.0 if k == 0 else prog.parameter(_param_name(k), 1.0)) for k in loop.powers}
    lam = prog.parameter("lambda", 0.01)
    linear_basis = np.eye(n, dtype=np.int64)
    W, W_handle = prog.sos_poly(linear_basis, name="W")
    zero = Polynomial.zero(names)
    Dn = rd.denominator
    (piece,) = loop.pieces
    W_dot = zero
    for i, f in enumerate(piece.flow):
        grad = W.diff(names[i])
        for k, p in f.items():
            W_dot = W_dot + (theta[k] * (grad * p) if k else grad * p)
    claim = -1.0 * W_dot - lam * (Dn * W)
    top = max([p.degree + 1 for f in piece.flow for p in f.values()] + [Dn.degree + 2, 2])
    top += top % 2
    multipliers, eq_multipliers = [], []
    for j, g in enumerate(loop.box):
        gdeg = max(p.degree for p in g.values())
        sigma, _ = prog.sos_poly(max(2, (top - gdeg) // 2 * 2), min_degree=2, name=f"sigma_0_{j}")
        for k, gk in g.items():
            claim = claim - (theta[k] * (sigma * gk) if k else sigma * gk)
        multipliers.append(f"sigma_0_{j}")
    free = {}
    for k, eq in enumerate(rd.equalities):
        l_k = prog.free_poly(max(top - eq.degree, 1), min_degree=1, name=f"l_0_{k}")
        free[f"l_0_{k}"] = l_k
        claim = claim - l_k * eq
        eq_multipliers.append(f"l_0_{k}")
    prog.add_sos(claim, name="piece0")
    # D > 0 on the region
    positive = Dn
    taus, d_free = [], {}
    for j, g in enumerate(loop.box):
        tau, _ = prog.sos_poly(0, name=f"tau_D_{j}")
        for k, gk in g.items():
            positive = positive - (theta[k] * (tau * gk) if k else tau * gk)
        taus.append(f"tau_D_{j}")
    for k, eq in enumerate(rd.equalities):
        m_k = prog.free_poly(0, name=f"m_D_{k}")
        d_free[f"m_D_{k}"] = m_k
        positive = positive - m_k * eq
    prog.add_sos(positive, name="denominator > 0")  # Newton basis: it contains 1 (D(0) = 1 > 0)
    identities = [{"piece": piece.name, "taus": [], "multipliers": multipliers, "tau2": False, "identity": "piece0",
                   "equality_multipliers": eq_multipliers, "free": free,
                   "denominator": {"identity": "denominator > 0", "multipliers": taus, "free": d_free}}]
    return CompositeProgram(loop, prog, W, W_handle, identities, False, False)


def _recast_certificate_data(cp: CompositeProgram, result) -> dict:
    loop, rd = cp.loop, cp.loop.recast
    names = loop.variables
    (record,) = cp.identities

    def value(p):
        v = result.value(p)
        return (v if isinstance(v, Polynomial) else Polynomial.constant(float(v), names)).to_dict()

    return {"coordinates": list(rd.coordinates), "angles": [list(a) for a in rd.angles],
            "coordinate_bounds": {k: list(v) for k, v in rd.coordinate_bounds.items()},
            "equalities": [e.to_dict() for e in rd.equalities], "denominator": rd.denominator.to_dict(),
            "equality_multipliers": {k: value(p) for k, p in record["free"].items()},
            "denominator_identity": record["denominator"]["identity"],
            "denominator_multipliers": record["denominator"]["multipliers"],
            "denominator_equality_multipliers": {k: value(p) for k, p in record["denominator"]["free"].items()},
            "notes": list(rd.notes),
            "meaning": "W = y'Py, y the recast variables of the coordinates (w, e) (sin e_j, cos e_j - 1 for the "
                       "angles); piece flow = F / denominator on the circle (equalities == 0); the decrease identity "
                       "is -(grad W . F) - lambda D W - sum sigma_j g_j - sum l_k e_k = SOS, and D - sum tau_j g_j - "
                       "sum m_k e_k = SOS (Gram margin) proves D > 0 on the region"}


def _rebuild_recast(data: dict, W: Polynomial, out: dict) -> None:
    """Recast composite: the decrease identity with lambda D W and the circle multipliers, and D > 0."""
    names = tuple(data["variables"])
    rc = data["recast"]
    grams = {g["name"]: g for g in data["sos"]["grams"]}
    zero = Polynomial.zero(names)
    box = [Polynomial.from_dict(g) for g in data.get("box", [])]
    D = Polynomial.from_dict(rc["denominator"])
    equalities = _circle_equalities(rc, names)  # rebuilt from the angles, not read
    lam = float(data["lambda"])
    for piece in data["pieces"]:
        flow = [Polynomial.from_dict(f) for f in piece["flow"]]
        p = -1.0 * sum((W.diff(names[i]) * f for i, f in enumerate(flow)), zero) - lam * (D * W)
        if len(piece["multipliers"]) != len(box):
            raise ValueError("one S-procedure multiplier per domain inequality is required")
        for name, g in zip(piece["multipliers"], box):
            p = p - _gram_poly(grams[name], names) * g
        multipliers = rc["equality_multipliers"]
        if len(piece.get("equality_multipliers", [])) != len(equalities):
            raise ValueError("one multiplier per recast equality is required")
        for name, eq in zip(piece["equality_multipliers"], equalities):
            p = p - Polynomial.from_dict(multipliers[name]) * eq
        out[piece["identity"]] = p
    positive = D
    if len(rc["denominator_multipliers"]) != len(box):
        raise ValueError("one multiplier per domain inequality is required for D > 0")
    for name, g in zip(rc["denominator_multipliers"], box):
        positive = positive - _gram_poly(grams[name], names) * g
    d_free = rc["denominator_equality_multipliers"]
    if len(d_free) != len(equalities):
        raise ValueError("one multiplier per recast equality is required for D > 0")
    for (name, m), eq in zip(d_free.items(), equalities):
        positive = positive - Polynomial.from_dict(m) * eq
    out[rc["denominator_identity"]] = positive


def _circle_equalities(rc: dict, names: tuple[str, ...]) -> list[Polynomial]:
    """sin^2 + (cos - 1)^2 + 2 (cos - 1) = 0 for every recast angle (exact, no constant term)."""
    y = dict(zip(names, Polynomial.variables_of(names)))
    return [y[sv] * y[sv] + y[cv] * y[cv] + 2.0 * y[cv] for _, sv, cv in rc["angles"]]


def _largest_recast_sublevel(P: np.ndarray, box: list[Polynomial], names) -> float:
    """Largest rho with {y'Py <= rho} inside every g >= 0: affine g exactly, products via _largest_sublevel_in_box."""
    best = np.inf
    P_inv = np.linalg.inv(P)
    quadratic = []
    for g in box:
        if g.degree <= 1:
            n = len(names)
            a = np.array([float(g.diff(v).evaluate(np.zeros(n))) for v in names])
            b = float(g.evaluate(np.zeros(n)))
            if b <= 0:
                return 0.0
            reach = float(a @ P_inv @ a)
            if reach > 0:
                best = min(best, b * b / reach * (1 - 1e-6))
        elif g.degree == 2:
            quadratic.append(g)
        # degree > 2: recast.py's Taylor ties of a bare angle; they hold at every true state whose angle is
        # within its bounds, and those bounds are themselves in the box (a quadratic product), so the
        # region inside the other inequalities satisfies them too
    if quadratic:
        best = min(best, _largest_sublevel_in_box(P, quadratic, names))
    return float(best)


def _recast_samples(data: dict, P: np.ndarray, rho: float, box: list[Polynomial], samples: int,
                    seed: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Points of the region in the ORIGINAL coordinates (w, e): (coords, y), W(y) <= rho and the box."""
    rc = data["recast"]
    names = tuple(data["variables"])
    coordinates = rc["coordinates"]
    n = len(names)
    rng = np.random.default_rng(seed)
    L = np.linalg.cholesky(P)
    d = rng.normal(size=(samples, n))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    Y = np.linalg.solve(L.T, (d * rng.uniform(0, 1, size=(samples, 1)) ** (1 / n) * np.sqrt(rho)).T).T
    col = {v: Y[:, i] for i, v in enumerate(names)}
    coords = np.zeros((samples, len(coordinates)))
    angle = {x: (sv, cv) for x, sv, cv in rc["angles"]}
    bounds = rc.get("coordinate_bounds", {})
    for i, x in enumerate(coordinates):
        if x in angle:  # the nearest point of the circle, and uniform angles on the domain arc
            sv, cv = angle[x]
            theta = np.arctan2(col[sv], 1.0 + col[cv])
            lo, hi = bounds.get(x, (-np.pi, np.pi))
            uniform = rng.uniform(lo, hi, size=samples)
            coords[:, i] = np.where(np.arange(samples) % 2 == 0, theta, uniform)
        else:
            coords[:, i] = col[x]
    y = recast_y(rc, names, coords)
    W = np.einsum("ij,jk,ik->i", y, P, y)
    inside = W <= rho
    for g in box:
        inside &= g.evaluate(y) >= 0
    return coords[inside], y[inside]


def _recast_check(data: dict, samples: int, falsify: bool, true_flow=None, true_sympy=None) -> dict:
    """Sampling (and ipopt) of W' + lambda W <= 0 on the region in the original coordinates.

    With ``true_flow`` (certification time): the TRUE closed loop (sin/cos, rational terms, no
    recasting), independent of the recast algebra. Without it (``certify check``, numbers only): the
    stored rational flow F / D evaluated at the true (sin e, cos e - 1) of each sampled state, which
    is the true closed loop on the circle.
    """
    names = tuple(data["variables"])
    rc = data["recast"]
    n = len(names)
    P = np.array(data["P"], dtype=float)
    z = Polynomial.variables_of(names)
    zero = Polynomial.zero(names)
    W = sum((float(P[i, j]) * z[i] * z[j] for i in range(n) for j in range(n)), zero)
    lam, s = float(data["lambda"]), float(data["s"])
    rho = float(data["rho"]) if data["rho"] is not None else 1.0
    box = [Polynomial.from_dict(g) for g in data.get("box", [])]
    D = Polynomial.from_dict(rc["denominator"])
    coords, y = _recast_samples(data, P, rho, box, samples)
    (piece,) = data["pieces"]
    flow = [Polynomial.from_dict(f) for f in piece["flow"]]
    grads = [W.diff(v) for v in names]
    failure, worst = None, -np.inf
    if len(coords):
        if true_flow is not None:
            y_dot = recast_y_dot(rc, names, coords, true_flow(coords, s))
        else:
            Dv = D.evaluate(y)
            if np.any(Dv <= 0):
                failure = f"the denominator is {Dv.min():.3g} <= 0 at a sampled state"
            y_dot = np.column_stack([f.evaluate(y) for f in flow]) / Dv[:, None]
        values = np.sum(np.column_stack([g.evaluate(y) for g in grads]) * y_dot, axis=1) + lam * W.evaluate(y)
        finite = np.isfinite(values)
        if not finite.all():
            failure = "non-finite flow at a sampled state"
        values = values[finite]
        worst = float(values.max(initial=-np.inf))
        scale = np.maximum(1.0, W.evaluate(y[finite]))
        if np.any(values > 1e-9 * scale):
            failure = f"W' + lambda W = {values.max():.3g} > 0 at a sampled state"
    falsified = None
    if falsify and true_sympy is not None:
        falsified, where = _recast_falsify(data, W, lam, rho, s, box, true_sympy)
        if falsified < -1e-7:
            failure = f"ipopt found W' + lambda W = {-falsified:.3g} > 0 on the true closed loop at {where}"
    source = "the true closed loop (sin/cos, rational terms, no recasting)" if true_flow is not None else \
        "the stored flow F / D at the true sin/cos of each state"
    return {"passed": failure is None, "failure": failure, "samples": int(len(coords)), "max_sampled": worst,
            "falsification_min": falsified, "falsification_converged": None if falsified is None else bool(
                np.isfinite(falsified)),
            "method": f"{len(coords)} samples of the region in the original coordinates (w, e) under {source}"
                      + (", ipopt multi-start on the true closed loop" if falsified is not None else "")}


def _recast_falsify(data, W, lam, rho, s, box, true_sympy) -> tuple[float, list | None]:
    import casadi

    from certify.filters import to_casadi as sympy_to_casadi
    from certify.verification import to_casadi

    names = tuple(data["variables"])
    rc = data["recast"]
    coords_sym, exprs = true_sympy
    m = len(coords_sym)
    x = casadi.SX.sym("x", m)
    mapping = {c: x[i] for i, c in enumerate(coords_sym)}
    mapping[S] = casadi.SX(s)
    f_sx = [sympy_to_casadi(expr, mapping) for expr in exprs]
    col = {str(c): x[i] for i, c in enumerate(coords_sym)}
    dcol = {str(c): f_sx[i] for i, c in enumerate(coords_sym)}
    for xa, sv, cv in rc["angles"]:
        col[sv], col[cv] = casadi.sin(col[xa]), casadi.cos(col[xa]) - 1.0
        dcol[sv], dcol[cv] = casadi.cos(col[xa]) * dcol[xa], -casadi.sin(col[xa]) * dcol[xa]
    y = casadi.vertcat(*[col[v] for v in names])
    y_dot = casadi.vertcat(*[dcol[v] for v in names])
    grad = casadi.vertcat(*[to_casadi(W.diff(v), y) for v in names])
    W_sx = to_casadi(W, y)
    objective = -(casadi.dot(grad, y_dot) + lam * W_sx)
    P = np.array(data["P"], dtype=float)
    radius = float(np.sqrt(rho / np.linalg.eigvalsh(P).min())) * 1.01
    ball = 1e-4 * radius
    constraints = [rho - W_sx, casadi.sumsqr(y) - ball**2] + [to_casadi(g, y) for g in box]
    bounds = rc.get("coordinate_bounds", {})
    lbx = [bounds[str(c)][0] if str(c) in bounds else -radius for c in coords_sym]
    ubx = [bounds[str(c)][1] if str(c) in bounds else radius for c in coords_sym]
    solver = casadi.nlpsol("falsify_recast", "ipopt", {"x": x, "f": objective, "g": casadi.vertcat(*constraints)},
                           {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.max_iter": 200})
    starts, _ = _recast_samples(data, P, rho, box, 400, seed=29)
    best, where = np.inf, None
    for start in starts[:10]:
        out = solver(x0=start, lbx=lbx, ubx=ubx, lbg=0, ubg=np.inf)
        if solver.stats().get("return_status") in ("Solve_Succeeded", "Solved_To_Acceptable_Level"):
            value = float(out["f"])
            if value < best:
                best, where = value, np.round(np.array(out["x"]).ravel(), 6).tolist()
    return best, where


# ----------------------------------------------------------------------------------------
# one compiled program for every gamma


@dataclass
class CompositeProgram:
    """The composite-certificate SOS program, compiled once; gamma enters only through parameters."""

    loop: ClosedLoop
    prog: SOSProgram
    W: Polynomial
    W_handle: Any
    identities: list[dict]
    has_region: bool
    x0_constraint: bool
    target_Y: np.ndarray | None = None
    target: str = "x0"  # polynomial kappa: "x0" (W(z0) <= 1) or "zero-dynamics" ({w = 0, V <= f rho_V} in {W <= 1})
    first_solver_time: float | None = None
    solves: int = 0
    timings: list[dict] = field(default_factory=list)


def _param_name(k: int) -> str:
    return f"s^{k}" if k >= 0 else f"s^m{-k}"


def build_program(loop: ClosedLoop, *, x0: bool, global_: bool, target: str | None = None) -> CompositeProgram:
    if loop.is_recast:
        return build_recast_program(loop)
    if loop.polynomial:
        return build_polynomial_program(loop, target or ("x0" if x0 else "zero-dynamics"))
    names = loop.variables
    n = len(names)
    prog = SOSProgram(names, margin=GRAM_MARGIN, name="composite W")
    theta = {k: (1.0 if k == 0 else prog.parameter(_param_name(k), 1.0)) for k in loop.powers}
    lam = prog.parameter("lambda", 0.01)
    linear_basis = np.eye(n, dtype=np.int64)
    W, W_handle = prog.sos_poly(linear_basis, name="W")
    z = Polynomial.variables_of(names)
    zero = Polynomial.zero(names)
    norm2 = sum((x * x for x in z), zero)
    if global_:
        prog.add_sos(W - norm2, basis=linear_basis, name="W >= |z|^2")
    identities = []
    has_region = any(not p.contains_origin for p in loop.pieces)
    tau2 = prog.parameter("tau2", 1.0) if has_region else None
    affine_basis = np.vstack([np.zeros((1, n), dtype=np.int64), linear_basis])
    for index, piece in enumerate(loop.pieces):
        W_dot = zero
        for i, f in enumerate(piece.flow):
            grad = W.diff(names[i])
            for k, p in f.items():
                W_dot = W_dot + (theta[k] * (grad * p) if k else grad * p)
        claim = -1.0 * W_dot - lam * W
        record = {"piece": piece.name, "taus": [], "multipliers": [], "tau2": False}
        if piece.contains_origin and not loop.box:
            handle_name = f"piece{index}"
            prog.add_sos(claim, basis=linear_basis, name=handle_name)
        else:
            p = claim
            for j, hs in enumerate(piece.halfspaces if not piece.contains_origin else ()):
                tau = prog.scalar(f"tau1_{index}_{j}", nonneg=True)
                p = p - tau * hs
                record["taus"].append(f"tau1_{index}_{j}")
            for j, g in enumerate(loop.box):
                sigma, _ = prog.sos_poly(2, min_degree=2, name=f"sigma_{index}_{j}")
                for k, gk in g.items():
                    p = p - (theta[k] * (sigma * gk) if k else sigma * gk)
                record["multipliers"].append(f"sigma_{index}_{j}")
            if not piece.contains_origin:
                p = p - tau2 + tau2 * W
                record["tau2"] = True
            handle_name = f"piece{index}"
            if p.degree <= 2:
                prog.add_sos(p, basis=affine_basis if not piece.contains_origin else linear_basis,
                             name=handle_name, symmetry=False)
            else:
                prog.add_sos(p, name=handle_name)
        record["identity"] = handle_name
        identities.append(record)
    if x0:
        pis = {}
        value = zero
        for i in range(n):
            for j in range(i, n):
                pis[(i, j)] = prog.parameter(f"z0_{i}_{j}", 0.0)
                coefficient = W.diff(names[i]).diff(names[j]) * (0.5 if i == j else 1.0)
                value = value + pis[(i, j)] * coefficient
        prog.add_nonneg(1.0 - value, name="x0 in {W <= 1}")
    return CompositeProgram(loop, prog, W, W_handle, identities, has_region, x0)


def _symmetric_parameters(prog: SOSProgram, prefix: str, indices: Sequence[int], names, z) -> Polynomial:
    """sum_ij X_ij z_i z_j with X symmetric, every X_ij (i <= j) a program parameter named prefix_i_j."""
    out = Polynomial.zero(names)
    for a, i in enumerate(indices):
        for j in indices[a:]:
            out = out + prog.parameter(f"{prefix}_{i}_{j}", 0.0) * ((z[i] * z[j]) * (1.0 if i == j else 2.0))
    return out


def build_polynomial_program(loop: ClosedLoop, target: str) -> CompositeProgram:
    """Polynomial kappa: W = z'Pz decreases on an outer ellipsoid B = {z'Mz <= 1} that contains {W <= 1}.

    With B fixed (M a parameter), every condition is linear in the decisions (P, sigma):

    * W - z'Mz SOS (P >= M, so {W <= 1} lies in B);
    * -W' - lambda W - sigma(z) (1 - z'Mz) SOS, sigma SOS with sigma(0) = 0 (decrease on B, hence on
      {W <= 1}, which is then forward invariant: W decays at rate lambda from every point of it);
    * target "x0": W(z0) <= 1; target "zero-dynamics": W(0, e) <= e'Ye (Y = P_V / (f rho_V)), i.e. the
      region contains the states on dphi = 0 with eta in the fraction f of the zero dynamics' region.

    M is set per gamma (the linearisation's Lyapunov shape, scaled over a grid) by ``solve_at``.
    """
    names = loop.variables
    n, r = len(names), loop.r
    prog = SOSProgram(names, margin=GRAM_MARGIN, name=f"composite W (polynomial kappa, target {target})")
    theta = {k: (1.0 if k == 0 else prog.parameter(_param_name(k), 1.0)) for k in loop.powers}
    lam = prog.parameter("lambda", 0.01)
    linear_basis = np.eye(n, dtype=np.int64)
    W, W_handle = prog.sos_poly(linear_basis, name="W")
    z = Polynomial.variables_of(names)
    zero = Polynomial.zero(names)
    zMz = _symmetric_parameters(prog, "M", range(n), names, z)
    prog.add_sos(W - zMz, basis=linear_basis, name="W >= z'Mz")
    (piece,) = loop.pieces
    W_dot = zero
    for i, f in enumerate(piece.flow):
        grad = W.diff(names[i])
        for k, p in f.items():
            W_dot = W_dot + (theta[k] * (grad * p) if k else grad * p)
    top = max(W_dot.degree, 2)
    sigma_degree = max(2, top + (top % 2) - 2)
    sigma, _ = prog.sos_poly(sigma_degree, min_degree=2, name="sigma")
    prog.add_sos(-1.0 * W_dot - lam * W - sigma + sigma * zMz, name="piece0")
    if target == "x0":
        value = zero
        for i in range(n):
            for j in range(i, n):
                coefficient = W.diff(names[i]).diff(names[j]) * (0.5 if i == j else 1.0)
                value = value + prog.parameter(f"z0_{i}_{j}", 0.0) * coefficient
        prog.add_nonneg(1.0 - value, name="x0 in {W <= 1}")
    else:
        W_e = W.subs({v: 0.0 for v in names[:r]})
        eYe = _symmetric_parameters(prog, "Y", range(r, n), names, z)
        prog.add_sos(eYe - W_e, basis=linear_basis[r:], name="target in {W <= 1}")
    identities = [{"piece": piece.name, "taus": [], "multipliers": [], "tau2": False, "identity": "piece0",
                   "outer_multiplier": "sigma"}]
    return CompositeProgram(loop, prog, W, W_handle, identities, False, target == "x0", target=target)


# ----------------------------------------------------------------------------------------
# one gamma


@dataclass(frozen=True)
class StepResult:
    gamma: float
    outcome: str
    detail: str
    solver_time: float
    wall_time: float
    solves: int
    certificate: dict | None = None

    def to_json(self) -> dict:
        return {"gamma": self.gamma, "outcome": self.outcome, "detail": self.detail,
                "solver_time": self.solver_time, "wall_time": self.wall_time, "solves": self.solves}


def decay_rate(loop: ClosedLoop, zd_decay: float, gamma: float) -> float:
    """lambda demanded at gamma: a fixed fraction of the slower of the zero dynamics and h's rates."""
    return 0.05 * min(zd_decay, gamma * min(loop.ratios))


def _linearisation(loop: ClosedLoop, s: float) -> np.ndarray:
    n = len(loop.variables)
    flow = loop.flow_at(loop.pieces[0], s)
    return np.array([[float(f.diff(v).evaluate(np.zeros(n))) for v in loop.variables] for f in flow])


def _polynomial_settings(cp: CompositeProgram, s: float, lam: float, z0) -> tuple[list[dict], str | None]:
    """The outer ellipsoids B = {z'Mz <= 1} tried at one gamma, or the reason none can work."""
    loop = cp.loop
    n, r = len(loop.variables), loop.r
    J = _linearisation(loop, s)
    shifted = J + 0.5 * lam * np.eye(n)
    worst = float(np.linalg.eigvals(shifted).real.max())
    if worst >= 0:
        return [], (f"the linearisation J at z = 0 has J + (lambda/2) I not Hurwitz (max real part {worst:.4g}): "
                    "no quadratic W has W' <= -lambda W near the equilibrium (a necessary condition), not solved")
    M0 = scipy.linalg.solve_continuous_lyapunov(shifted.T, -np.eye(n))
    M0 = 0.5 * (M0 + M0.T)
    if cp.target == "x0":
        M0 = M0 / float(z0 @ M0 @ z0)
    else:
        Y = cp.target_Y
        L = np.linalg.cholesky(np.linalg.inv(Y))
        M0 = M0 / float(np.linalg.eigvalsh(L.T @ M0[r:, r:] @ L).max())
    out = []
    for c in OUTER_GRID:
        M = M0 / c
        setting = {f"M_{i}_{j}": float(M[i, j]) for i in range(n) for j in range(i, n)}
        if cp.target != "x0":
            Y = cp.target_Y
            setting.update({f"Y_{i}_{j}": float(Y[i - r, j - r]) for i in range(r, n) for j in range(i, n)})
        out.append(setting | {"_label": f"outer B = {{z'M_lin z <= {c:g}}}", "_M": M, "_c": c})
    return out, None


def solve_at(cp: CompositeProgram, gamma: float, *, zd_decay: float, x0: np.ndarray | None,
             tau2_grid: Sequence[float] = TAU2_GRID, check: bool = True) -> StepResult:
    """Try to certify one gamma; three outcomes (certified / not certified / unknown)."""
    loop, prog = cp.loop, cp.prog
    s = gamma / loop.gamma_ref
    lam = decay_rate(loop, zd_decay, gamma)
    values = {_param_name(k): s**k for k in loop.powers if k}
    values["lambda"] = lam
    z0 = None
    if cp.x0_constraint:
        z0 = loop.z_of_x(x0, gamma)
        n = len(z0)
        values.update({f"z0_{i}_{j}": float(z0[i] * z0[j]) * (1.0 if i == j else 1.0)
                       for i in range(n) for j in range(i, n)})
    prog.set_parameters(**values)
    if loop.polynomial:
        grid, skip = _polynomial_settings(cp, s, lam, z0)
        if skip:
            return StepResult(gamma, NOT_CERTIFIED, skip, 0.0, 0.0, 0)
    elif cp.has_region:
        grid = [{"tau2": t, "_label": f"tau2 = {t}"} for t in tau2_grid]
    else:
        grid = [{"_label": None}]
    started = time.perf_counter()
    solver_time, solves, saw_unknown, details = 0.0, 0, False, []
    for setting in grid:
        parameters = {k: v for k, v in setting.items() if not k.startswith("_")}
        if parameters:
            prog.set_parameters(**parameters)
        label = setting["_label"]
        tau2 = setting.get("tau2")
        result = prog.solve(time_limit=TIME_LIMIT)
        solves += 1
        solver_time += result.solve_time
        cp.solves += 1
        cp.timings.append({"gamma": gamma, "solver": result.solve_time, "wall": result.timings.get("total", None),
                           "build": result.build_time})
        if cp.first_solver_time is None:
            cp.first_solver_time = result.solve_time
        if result.status == "unknown":
            result = prog.solve(time_limit=2 * TIME_LIMIT, **TIGHT_OPTIONS)
            solves += 1
            solver_time += result.solve_time
            if result.status == "unknown":
                saw_unknown = True
                details.append(f"{label}: unknown ({result.solver_status}: {result.message})")
                continue
        if not result.feasible:
            details.append(f"{label}: {result.status} ({result.solver_status})")
            continue
        data = _certificate_data(cp, result, gamma, lam, tau2, z0, setting)
        if check:
            independent = independent_check(loop, data)
            data["independent_check"] = independent
            if not independent["passed"]:
                saw_unknown = True
                details.append(f"{label}: the SOS certificate failed the independent check "
                               f"({independent['failure']})")
                continue
        return StepResult(gamma, CERTIFIED, label if label is not None else "feasible", solver_time,
                          time.perf_counter() - started, solves, data)
    outcome = UNKNOWN if saw_unknown else NOT_CERTIFIED
    return StepResult(gamma, outcome, "; ".join(details), solver_time, time.perf_counter() - started, solves)


def _certificate_data(cp: CompositeProgram, result, gamma: float, lam: float, tau2, z0, setting=None) -> dict:
    loop = cp.loop
    s = gamma / loop.gamma_ref
    names = loop.variables
    P = result.gram(cp.W_handle)[0]
    pieces = []
    for piece, record in zip(loop.pieces, cp.identities):
        pieces.append({"name": piece.name, "flow": [f.to_dict() for f in loop.flow_at(piece, s)],
                       "halfspaces": [h.to_dict() for h in piece.halfspaces], "contains_origin": piece.contains_origin,
                       "identity": record["identity"], "taus": record["taus"], "multipliers": record["multipliers"],
                       "tau2": record["tau2"], "outer_multiplier": record.get("outer_multiplier")})
    rho = 1.0 if cp.has_region or loop.polynomial else None
    box = [g.to_dict() for g in loop.box_at(s)]
    if loop.is_recast:
        rho = _largest_recast_sublevel(P, loop.box_at(s), names)
        rho = rho if np.isfinite(rho) else None  # no domain inequality bounds W: the identities are global
        for entry in pieces:
            entry["equality_multipliers"] = cp.identities[0]["equality_multipliers"]
            entry["denominator"] = True
    elif loop.box:
        rho = _largest_sublevel_in_box(P, loop.box_at(s), names)
    data = {"gamma": gamma, "s": s, "lambda": lam, "tau2": tau2, "variables": list(names), "P": P.tolist(),
            "rho": rho, "pieces": pieces, "box": box, "z0": None if z0 is None else z0.tolist(),
            "sos": result.certificate_data(),
            "sos_verification": result.verification.to_json() if result.verification else None}
    if loop.is_recast:
        data["recast"] = _recast_certificate_data(cp, result)
    if loop.polynomial:
        data["outer"] = {"M": setting["_M"].tolist(), "scale": setting["_c"], "identity": "W >= z'Mz",
                         "meaning": "B = {z'Mz <= 1}: W - z'Mz SOS puts {W <= 1} inside B; the decrease identity holds "
                                    "with the multiplier sigma (1 - z'Mz), so W' <= -lambda W on B"}
        data["target"] = {"kind": cp.target, "Y": None if cp.target_Y is None else cp.target_Y.tolist(),
                          "identity": None if cp.target == "x0" else "target in {W <= 1}"}
        data["kappa_ref"] = loop.kappa_ref.to_dict()
        data["kappa_power"] = loop.kappa_power
        data["domain"] = _domain_report(loop, P, s)
    return data


def _domain_report(loop: ClosedLoop, P: np.ndarray, s: float, samples: int = 4000) -> dict:
    """Sampled: the fraction of {W <= 1} inside the problem's domain bounds, and min kappa there."""
    n = len(loop.variables)
    rng = np.random.default_rng(5)
    L = np.linalg.cholesky(P)
    d = rng.normal(size=(samples, n))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    points = np.linalg.solve(L.T, (d * rng.uniform(0, 1, size=(samples, 1)) ** (1 / n)).T).T
    inside = np.ones(samples, dtype=bool)
    for lo, hi, _ in loop.domain:
        inside &= (_laurent_value(lo, s, loop.variables).evaluate(points) >= 0)
        inside &= (_laurent_value(hi, s, loop.variables).evaluate(points) >= 0)
    kappa_min = float(loop.kappa_ref.evaluate(points).min()) * s**loop.kappa_power
    return {"bounds": [text for _, _, text in loop.domain], "fraction_inside_sampled": float(inside.mean()),
            "kappa_min_sampled": kappa_min, "samples": samples}


def _largest_sublevel_in_box(P: np.ndarray, box: list[Polynomial], names) -> float:
    """Largest c with {z'Pz <= c} inside {g_i >= 0} for g_i = (l(z) - lo)(hi - l(z)), l affine (exact)."""
    best = np.inf
    P_inv = np.linalg.inv(P)
    n = len(names)
    for g in box:
        # g = -(a'z)^2 + ... : recover l(z) = a'z + b and the bounds from g's coefficients
        H = np.zeros((n, n))
        lin = np.zeros(n)
        const = 0.0
        for exponent, c in zip(g.exponents, g.coefficients):
            degree = int(exponent.sum())
            idx = [i for i in range(n) for _ in range(exponent[i])]
            if degree == 2:
                if idx[0] == idx[1]:
                    H[idx[0], idx[0]] += c
                else:
                    H[idx[0], idx[1]] += c / 2
                    H[idx[1], idx[0]] += c / 2
            elif degree == 1:
                lin[idx[0]] += c
            else:
                const += c
        eig, vec = np.linalg.eigh(-H)
        a = vec[:, -1] * np.sqrt(max(eig[-1], 0.0))
        if np.linalg.norm(a) < 1e-14:
            continue
        # g = -(a'z)^2 + lin'z + const = -(t - t1)(t - t2) with t = a'z when lin is parallel to a
        beta = float(lin @ a / (a @ a))
        roots = np.roots([-1.0, beta, const])
        t_lo, t_hi = float(min(roots.real)), float(max(roots.real))
        reach = float(a @ P_inv @ a)
        for t in (t_lo, t_hi):
            best = min(best, t * t / reach)
    return float(best) * (1 - 1e-6)


# ----------------------------------------------------------------------------------------
# independent re-check of one composite certificate (also used by certify check)


def rebuild_identities(data: dict) -> tuple[Polynomial, dict[str, Polynomial]]:
    """W and each piece's claimed SOS polynomial, recomputed from the stored numbers."""
    names = tuple(data["variables"])
    n = len(names)
    z = Polynomial.variables_of(names)
    zero = Polynomial.zero(names)
    P = np.array(data["P"], dtype=float)
    W = sum((float(P[i, j]) * z[i] * z[j] for i in range(n) for j in range(n)), zero)
    grams = {g["name"]: g for g in data["sos"]["grams"]}
    scalars = data["sos"].get("scalars", {})
    box = [Polynomial.from_dict(g) for g in data.get("box", [])]
    lam = float(data["lambda"])
    out = {}
    outer = data.get("outer")
    zMz = None
    if outer:
        M = np.array(outer["M"], dtype=float)
        zMz = sum((float(M[i, j]) * z[i] * z[j] for i in range(n) for j in range(n)), zero)
        out[outer["identity"]] = W - zMz
    target = data.get("target") or {}
    if target.get("identity"):
        Y = np.array(target["Y"], dtype=float)
        r = n - len(Y)
        eYe = sum((float(Y[i, j]) * z[r + i] * z[r + j] for i in range(len(Y)) for j in range(len(Y))), zero)
        out[target["identity"]] = eYe - W.subs({v: 0.0 for v in names[:r]})
    if data.get("recast"):
        _rebuild_recast(data, W, out)
        return W, out
    for piece in data["pieces"]:
        flow = [Polynomial.from_dict(f) for f in piece["flow"]]
        W_dot = sum((W.diff(names[i]) * f for i, f in enumerate(flow)), zero)
        p = -1.0 * W_dot - lam * W
        for name, hs in zip(piece["taus"], piece["halfspaces"]):
            p = p - float(scalars[name]) * Polynomial.from_dict(hs)
        for name, g in zip(piece["multipliers"], box):
            p = p - _gram_poly(grams[name], names) * g
        if piece["tau2"]:
            p = p - float(data["tau2"]) * (1.0 - W)
        if piece.get("outer_multiplier"):
            p = p - _gram_poly(grams[piece["outer_multiplier"]], names) * (1.0 - zMz)
        out[piece["identity"]] = p
    return W, out


def _gram_poly(block: dict, names: tuple[str, ...]) -> Polynomial:
    basis = np.array(block["basis"], dtype=np.int64).reshape(-1, len(names))
    Q = np.array(block["gram"], dtype=float)
    monomials = [Polynomial.from_terms(row[None, :], [1.0], names) for row in basis]
    return sum((float(Q[i, j]) * monomials[i] * monomials[j] for i in range(len(monomials))
                for j in range(len(monomials))), Polynomial.zero(names))


def check_composite(data: dict) -> list[tuple[str, bool, str]]:
    """Re-verify a stored composite certificate from its numbers alone (no solver)."""
    checks = []
    names = tuple(data["variables"])
    W, claims = rebuild_identities(data)
    W_gram = _gram_poly(next(g for g in data["sos"]["grams"] if g["name"] == "W"), names)
    gap = float(np.abs((W - W_gram).coefficients).max(initial=0.0))
    checks.append(("composite: W equals its Gram form", gap <= 1e-8 * max(1.0, np.abs(data["P"]).max()),
                   f"max gap {gap:.3g}"))
    sos = data["sos"]
    for identity in sos["identities"]:
        if identity["name"] in claims:
            p = claims[identity["name"]]
            identity["p"] = {"exponents": p.exponents.tolist(), "coefficients": [float(c) for c in p.coefficients]}
    outcome = verify(sos)
    checks.append(("composite: W' <= -lambda W identities rebuilt from W and the flow, PSD Gram matrices (sound)",
                   outcome.passed, "; ".join(outcome.failures) if outcome.failures else outcome.criterion))
    eig = float(np.linalg.eigvalsh(np.array(data["P"], dtype=float)).min())
    checks.append(("composite: W > 0", eig > 0, f"lambda_min(P) = {eig:.3g}"))
    if data.get("z0") is not None:
        z0 = np.array(data["z0"], dtype=float)
        value = float(W.evaluate(z0))
        checks.append(("composite: x0 in {W <= 1}", value <= 1 + 1e-9, f"W(z0) = {value:.6g}"))
    if data.get("outer"):
        rebuilt = {identity["name"] for identity in sos["identities"]} & set(claims)
        needed = {data["outer"]["identity"], *[p["identity"] for p in data["pieces"]]}
        if (data.get("target") or {}).get("identity"):
            needed.add(data["target"]["identity"])
        checks.append(("composite: outer-set, decrease and target identities all rebuilt from the stored numbers",
                       needed <= rebuilt, f"missing {sorted(needed - rebuilt)}" if needed - rebuilt else ""))
    if data.get("recast"):
        rebuilt = {identity["name"] for identity in sos["identities"]} & set(claims)
        needed = {data["recast"]["denominator_identity"], *[p["identity"] for p in data["pieces"]]}
        checks.append(("composite (recast): decrease and denominator > 0 identities all rebuilt from the stored "
                       "numbers (W, F, D, domain inequalities, circle equalities, multipliers)", needed <= rebuilt,
                       f"missing {sorted(needed - rebuilt)}" if needed - rebuilt else ""))
        stored = [Polynomial.from_dict(e) for e in data["recast"]["equalities"]]
        rebuilt_eq = _circle_equalities(data["recast"], names)
        same = len(stored) == len(rebuilt_eq) and all(
            float(np.abs((a - b).coefficients).max(initial=0.0)) == 0.0 for a, b in zip(stored, rebuilt_eq))
        checks.append(("composite (recast): the equalities are exactly the circles sin^2 + cos^2 = 1 of the recast "
                       "angles (rebuilt from the angle list; the identities use the rebuilt ones)", same,
                       ", ".join(f"{x}: ({sv}, {cv})" for x, sv, cv in data["recast"]["angles"])))
        box = [Polynomial.from_dict(g) for g in data.get("box", [])]
        bound = _largest_recast_sublevel(np.array(data["P"], dtype=float), box, names)
        rho = data.get("rho")
        checks.append(("composite (recast): the region {W <= rho} lies in the domain inequalities (exact for a "
                       "quadratic W)", (rho is None and not np.isfinite(bound)) or (rho is not None and
                                                                                   0 < rho <= bound * (1 + 1e-9)),
                       f"rho = {rho}, largest = {bound:.6g}"))
    if data.get("kappa_ref") is not None:
        checks.append(_check_kappa_nonnegative(data))
    independent = independent_check_data(data, samples=4000, falsify=False)
    checks.append(("composite: sampled W' + lambda W <= 0 on the region", independent["passed"],
                   f"{independent['samples']} samples, max {independent['max_sampled']:.3g}"))
    return checks


def _check_kappa_nonnegative(data: dict) -> tuple[str, bool, str]:
    """kappa >= 0 on the region: exactly for the designed square (rebuilt from mu_e, K), else sampled."""
    names = tuple(data["variables"])
    kappa = Polynomial.from_dict(data["kappa_ref"])
    square = data.get("kappa_square")
    if square:
        n, N = len(names), len(square["K"])
        z = Polynomial.variables_of(names)
        mu_e = float(square["mu_e"])
        affine = 2.0 * mu_e - sum((float(k) * z[n - N + j] for j, k in enumerate(square["K"])),
                                  Polynomial.zero(names))
        gap = float(np.abs((kappa - affine * affine / (4.0 * mu_e)).coefficients).max(initial=0.0))
        ok = gap <= 1e-9 * max(1.0, float(np.abs(kappa.coefficients).max())) and mu_e > 0
        return ("composite: kappa = (2 mu_e - K e)^2 / (4 mu_e) >= 0 everywhere", ok, f"max coefficient gap {gap:.3g}")
    P = np.array(data["P"], dtype=float)
    rng = np.random.default_rng(9)
    d = rng.normal(size=(20000, len(names)))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    points = np.linalg.solve(np.linalg.cholesky(P).T, (d * rng.uniform(0, 1, (20000, 1)) ** (1 / len(names))).T).T
    low = float(kappa.evaluate(points).min())
    return ("composite: kappa >= 0 on {W <= 1} (sampled, 20000 points; the zero-dynamics certificate proves it on the "
            "domain)", low >= 0, f"min sampled kappa {low:.3g}")


def independent_check(loop: ClosedLoop, data: dict) -> dict:
    if loop.is_recast:
        return _recast_check(data, 20000, True, loop.recast.true_flow, loop.recast.true_sympy)
    return independent_check_data(data)


def independent_check_data(data: dict, samples: int = 20000, falsify: bool = True) -> dict:
    """Sample {W <= rho} (and the box) for W' + lambda W <= 0 under the piece that is active, and
    search each piece with ipopt (certify.verification.falsify) for a violation.

    A recast certificate is sampled in the original coordinates (``_recast_check``; from the numbers
    alone, so with the stored flow F / D at the true sin/cos of each state, no ipopt)."""
    if data.get("recast"):
        return _recast_check(data, samples, False)
    names = tuple(data["variables"])
    n = len(names)
    P = np.array(data["P"], dtype=float)
    z = Polynomial.variables_of(names)
    zero = Polynomial.zero(names)
    W = sum((float(P[i, j]) * z[i] * z[j] for i in range(n) for j in range(n)), zero)
    lam = float(data["lambda"])
    rho = data["rho"] if data["rho"] is not None else 1.0
    box = [Polynomial.from_dict(g) for g in data.get("box", [])]
    rng = np.random.default_rng(3)
    L = np.linalg.cholesky(P)
    directions = rng.normal(size=(samples, n))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    radii = rng.uniform(0, 1, size=(samples, 1)) ** (1 / n)
    points = np.linalg.solve(L.T, (directions * radii * np.sqrt(rho)).T).T
    inside = np.ones(samples, dtype=bool)
    for g in box:
        inside &= g.evaluate(points) >= 0
    points = points[inside]
    worst, failure, worst_falsified = -np.inf, None, np.inf
    for piece in data["pieces"]:
        flow = [Polynomial.from_dict(f) for f in piece["flow"]]
        W_dot = sum((W.diff(names[i]) * f for i, f in enumerate(flow)), zero)
        claim = W_dot + lam * W
        halfspaces = [Polynomial.from_dict(h) for h in piece["halfspaces"]]
        mask = np.ones(len(points), dtype=bool)
        for h in halfspaces:
            mask &= h.evaluate(points) >= 0
        if mask.any():
            values = claim.evaluate(points[mask])
            scale = W.evaluate(points[mask])
            worst = max(worst, float(np.max(values)))
            if np.any(values > 1e-9 * np.maximum(1.0, scale)):
                failure = f"{piece['name']}: W' + lambda W = {values.max():.3g} > 0 at a sampled point"
        if falsify:
            radius = float(np.sqrt(rho / np.linalg.eigvalsh(P).min())) * 1.01
            # around the equilibrium the claim vanishes to second order: with a tiny excluded ball every ipopt run
            # ends inside it (infeasible, no value); pieces through the origin exclude 5% of the radius instead
            # (the neighbourhood of 0 is the linearisation's, covered by the samples and the SOS identity)
            ball = (0.05 if piece.get("contains_origin") and piece.get("outer_multiplier") else 1e-4) * radius
            value, where = verification.falsify(-1.0 * claim, names, [*halfspaces, *box], W, rho, radius,
                                                exclude_ball=ball)
            worst_falsified = min(worst_falsified, value)
            if value < -1e-7:
                failure = f"{piece['name']}: ipopt found W' + lambda W = {-value:.3g} > 0 at {np.round(where, 6).tolist()}"
    return {"passed": failure is None, "failure": failure, "samples": int(len(points)), "max_sampled": worst,
            "falsification_min": (worst_falsified if np.isfinite(worst_falsified) else None) if falsify else None,
            "falsification_converged": bool(np.isfinite(worst_falsified)) if falsify else None,
            "method": f"{len(points)} samples of the region" + (", ipopt multi-start per piece" if falsify else "")}


# ----------------------------------------------------------------------------------------
# the theorem's bound (Appendix B)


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
    P_V, rho_V = _zero_dynamics_V(loop, certificate)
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
    from certify.zero_dynamics import MU, zero_dynamics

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


# ----------------------------------------------------------------------------------------
# bisection


@dataclass(frozen=True)
class GammaResult:
    """The outcome of the gamma_min search (see module docstring); plain data via ``to_json``."""

    gamma_min: float | None
    gamma_min_theorem: float | None
    gamma_matters: bool
    bracket: tuple[float | None, float | None]
    steps: tuple[StepResult, ...]
    region: dict
    x0_in_region: bool | None
    certificate: dict | None
    theorem: dict
    clf_cbf_qp: dict
    reason: str
    profile: tuple[float, ...]
    tol: float
    notes: tuple[str, ...] = ()
    timing: dict = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        ratio = (self.gamma_min_theorem / self.gamma_min if self.gamma_min and self.gamma_min_theorem else None)
        return {"gamma_min": self.gamma_min, "gamma_min_theorem": self.gamma_min_theorem,
                "theorem_over_certified": ratio, "gamma_matters": self.gamma_matters,
                "bracket": list(self.bracket), "steps": [s.to_json() for s in self.steps], "region": self.region,
                "x0_in_region": self.x0_in_region, "composite": self.certificate, "theorem": self.theorem,
                "clf_cbf_qp": self.clf_cbf_qp, "reason": self.reason, "profile": list(self.profile), "tol": self.tol,
                "notes": list(self.notes), "timing": self.timing}


def _kappa_text(loop: ClosedLoop) -> str:
    if loop.polynomial:
        return f"polynomial kappa ({loop.kappa_kind}) of degree {loop.kappa_ref.degree}"
    return "kappa = max(0, mu_e - K(eta - eta_e))"


def _zero_dynamics_V(loop: ClosedLoop, certificate: Certificate) -> tuple[np.ndarray, float]:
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


def _zero_dynamics_program(loop: ClosedLoop, certificate: Certificate) -> CompositeProgram:
    P_V, rho_V = _zero_dynamics_V(loop, certificate)
    cp = build_polynomial_program(loop, "zero-dynamics")
    cp.target_Y = P_V / (ZD_TARGET_FRACTION * rho_V)
    return cp


def _zd_decay(certificate: Certificate, loop: ClosedLoop | None = None) -> float:
    if loop is not None and loop.polynomial:  # the zero dynamics' linearisation (w = 0), gamma-independent here
        r = loop.r
        J = _linearisation(loop, 1.0)[r:, r:]
        return float(max(-np.linalg.eigvals(J).real.max(), 1e-3))
    zd = certificate.zero_dynamics or {}
    if zd.get("kind") == "linear":
        A = np.array(zd["A"], dtype=float)
        b = np.array(zd["b"], dtype=float)
        if certificate.kappa and certificate.kappa.get("kind") == "saturated-linear":
            A = A - np.outer(b, np.array(certificate.kappa["K"], dtype=float))
        return float(-np.linalg.eigvals(A).real.max())
    alpha = certificate.constants or {}
    a2, a4 = alpha.get("alpha2"), alpha.get("alpha4")
    return float(a4 / a2) if a2 and a4 else 0.1


def find_gamma_min(nf: NormalForm, certificate: Certificate, *, profile: Sequence[float] | None = None,
                   tol: float = 0.02, progress: Progress | None = None, max_doublings: int = 12,
                   check: bool = True, x0_doublings: int = X0_DOUBLINGS,
                   time_budget: float | None = None) -> GammaResult:
    """The smallest gamma_min with a certified composite W (bisection; module docstring).

    ``time_budget`` (seconds): stop refining the bracket once it is spent; the result is still a
    certified gamma (the bracket's upper end), with the tolerance reached so far stated.
    """
    say = progress or (lambda message: None)
    name = nf.problem.name
    if certificate.verdict != "certified":
        raise CertifyError(f"{name}: no certified zero-dynamics condition ({certificate.verdict}): gamma_min needs a "
                           "kappa and V")
    loop = closed_loop(nf, certificate, profile)
    x0 = np.array(nf.problem.x0, dtype=float) if nf.problem.x0 is not None else None
    fixed = loop.fixed_input
    global_ = fixed and not loop.box
    cp = build_program(loop, x0=(x0 is not None and not fixed), global_=global_)
    decay = _zd_decay(certificate, loop)
    theorem = theorem_bound(nf, certificate, loop, fixed_gamma=loop.gamma_ref * FIXED_INPUT_FACTORS[0])
    steps: list[StepResult] = []
    started = time.perf_counter()

    def step(gamma: float) -> StepResult:
        result = solve_at(cp, gamma, zd_decay=decay, x0=x0, check=check)
        steps.append(result)
        say(f"{name}: gamma = {gamma:.5g}: {result.outcome} ({result.solves} solve(s), solver "
            f"{result.solver_time * 1e3:.1f} ms)")
        return result

    notes = list(loop.notes)
    if fixed:
        tried = [loop.gamma_ref * f for f in FIXED_INPUT_FACTORS]
        results = [step(g) for g in tried]
        good = [r for r in results if r.outcome == CERTIFIED]
        bad = [r for r in results if r.outcome != CERTIFIED]
        best = min(good, key=lambda r: r.gamma) if good else None
        reason = ("fixed input (kappa constant): dkappa/deta = 0, so dphi' = A_gamma dphi decouples from eta and "
                  "dphi -> 0 at rate gamma_min for every gamma > 0; the zero dynamics under the constant mu_e do the "
                  "rest (Theorem 1's cascade argument). gamma does not matter: gamma_min is reported as the smallest "
                  f"gamma checked ({tried[0]:.4g}); the composite W was certified at "
                  f"{len(good)} of {len(tried)} gammas from {tried[0]:.4g} to {tried[-1]:.4g}")
        if bad:
            reason += ("; not at " + ", ".join(f"{r.gamma:.4g} ({r.outcome})" for r in bad) +
                       " (a regional polynomial certificate: the coupling through phi is bounded only on the box)")
        bracket = (None, best.gamma if best else None)
        chosen = best
        gamma_min = best.gamma if best else None
    else:
        target_note = None
        if loop.polynomial:
            cp_zd = None
            if x0 is not None:
                g = loop.gamma_ref
                probe = []
                for _ in range(x0_doublings + 1):
                    r = step(g)
                    probe.append(r)
                    if r.outcome == CERTIFIED:
                        break
                    g *= 2
                if probe[-1].outcome != CERTIFIED:
                    target_note = (f"x0 is outside every certified region tried: no W with x0 in {{W <= 1}} at gamma = "
                                   + ", ".join(f"{r.gamma:.4g}" for r in probe) + "; the region is instead required to "
                                   f"contain the zero-dynamics target {{dphi = 0, V(eta - eta_e) <= {ZD_TARGET_FRACTION:g} "
                                   "rho_V} (V, rho_V of the zero-dynamics certificate)")
                    cp_zd = _zero_dynamics_program(loop, certificate)
            else:
                cp_zd = _zero_dynamics_program(loop, certificate)
                target_note = (f"no x0: the region is required to contain {{dphi = 0, V(eta - eta_e) <= "
                               f"{ZD_TARGET_FRACTION:g} rho_V}}")
            if cp_zd is not None:
                cp, x0_used = cp_zd, None
            else:
                x0_used = x0
            if target_note:
                notes.append(target_note)
        else:
            x0_used = x0
        def step_t(gamma: float) -> StepResult:
            result = solve_at(cp, gamma, zd_decay=decay, x0=x0_used, check=check)
            steps.append(result)
            say(f"{name}: gamma = {gamma:.5g} ({cp.target if loop.polynomial else 'region'}): {result.outcome} "
                f"({result.solves} solve(s), solver {result.solver_time * 1e3:.1f} ms)")
            return result

        def halve_down(g, chosen, hi):
            """Halve gamma from a certified g until a step fails: (certified step, its gamma, failed gamma or None)."""
            lo = None
            for _ in range(max_doublings):
                g = g / 2
                r = step_t(g)
                if r.outcome != CERTIFIED:
                    lo = g
                    break
                chosen, hi = r, g
            return chosen, hi, lo

        chosen, lo, hi = None, None, None
        g = loop.gamma_ref
        if loop.polynomial and cp.target == "x0":
            g = max(s.gamma for s in steps)  # the first gamma with x0 certified (doublings above)
            below = [s.gamma for s in steps if s.outcome != CERTIFIED]
            first = steps[-1]
            chosen, hi = first, g
            lo = max(below) if below else None
            if lo is None:
                chosen, hi, lo = halve_down(g, chosen, hi)
        else:
            first = step_t(g)
            if first.outcome == CERTIFIED:
                chosen, hi, lo = halve_down(g, first, g)
            else:
                lo = g
                for _ in range(max_doublings):
                    g = g * 2
                    r = step_t(g)
                    if r.outcome == CERTIFIED:
                        chosen, hi = r, g
                        break
                    lo = g
        if chosen is not None and lo is not None:
            while hi / lo - 1 > tol:
                if time_budget is not None and time.perf_counter() - started > time_budget:
                    say(f"{name}: time budget of {time_budget:g} s spent: bracket [{lo:.5g}, {hi:.5g}] kept")
                    break
                mid = float(np.sqrt(lo * hi))
                r = step_t(mid)
                if r.outcome == CERTIFIED:
                    chosen, hi = r, mid
                else:
                    lo = mid
        gamma_min = hi if chosen is not None else None
        bracket = (lo, hi)
        unknown = [r for r in steps if r.outcome == UNKNOWN]
        if chosen is None:
            reason = (f"no composite certificate up to gamma = {g:.4g} (started at the problem's gamma "
                      f"{loop.gamma_ref:g}, doubling {max_doublings} times)")
        else:
            low_step = next((s for s in reversed(steps) if abs(s.gamma - lo) < 1e-12), None) if lo else None
            reason = (f"positive feedback ({_kappa_text(loop)}, following gamma): the composite "
                      f"W = z'Pz (z = (D^-1 dphi, eta - eta_e)) decreases at rate lambda on "
                      f"{'the closed loop' if loop.polynomial else 'both pieces'} at gamma = "
                      f"{hi:.5g}; at gamma = {lo:.5g} it is {low_step.outcome if low_step else 'not certified'} "
                      f"(bracket [{lo:.5g}, {hi:.5g}], relative tolerance {tol:g})") if lo else (
                      f"certified down to gamma = {hi:.5g} (no failing gamma found while halving)")
        if loop.polynomial and chosen is not None:
            reason += ("; W' <= -lambda W is certified on an outer ellipsoid B containing {W <= 1}, which is therefore "
                       "forward invariant, and the region contains " + ("x0" if cp.target == "x0" else
                       f"the zero-dynamics target (x0 is outside, see notes)"))
        if unknown:
            reason += f"; {len(unknown)} step(s) came back unknown and were counted as not certified"
    region, x0_in = {"kind": "none", "description": "no composite certificate"}, None
    data = chosen.certificate if chosen else None
    if data is not None:
        P = np.array(data["P"])
        rho = data["rho"]
        if rho is None:
            region = {"kind": "global", "description": "all of x (W is a global Lyapunov function of the closed loop)"}
        else:
            zy = (f"y(x), W = y'Py, y = ({', '.join(loop.variables)}) the exact recast (sin, cos - 1 of the angles) "
                  "of z = (D^-1 (phi - Gamma kappa(eta)), eta - eta_e)") if loop.is_recast else \
                "z(x), W = z'Pz, z = (D^-1 (phi - Gamma kappa(eta)), eta - eta_e)"
            region = {"kind": "sublevel", "rho": rho,
                      "description": f"{{x : W({zy.split(',')[0]}) <= {rho:.6g}}}, {zy.split(', ', 1)[1]} at gamma = "
                                     f"{data['gamma']:.5g}" +
                                     (" within the domain " + "; ".join(loop.box_text) if loop.box_text else "")}
        if x0 is not None:
            z0 = loop.z_of_x(x0, data["gamma"])
            inside = rho is None or float(z0 @ P @ z0) <= rho * (1 + 1e-9)
            if loop.box:
                inside = inside and all(g.evaluate(z0) >= 0 for g in loop.box_at(data["s"]))
            x0_in = bool(inside)
        data = data | {"eta_e": loop.eta_e.tolist(), "ratios": list(loop.ratios), "gamma_ref": loop.gamma_ref,
                       "kappa_power": loop.kappa_power, "kappa_kind": loop.kappa_kind, "mu_e": loop.mu_e,
                       "K": None if loop.K is None else loop.K.tolist(),
                       "kappa_square": _kappa_square(certificate) if loop.polynomial else None,
                       "coordinates": "z = (w, e): w = D^-1 (phi - Gamma kappa_gamma(eta)), D = diag(1, s, .., s^(r-1)), "
                                      "s = gamma / gamma_ref, e = eta - eta_e"}
    clf = {"feasible_on_region": data is not None,
           "lambda": data["lambda"] if data else None,
           "statement": ("with W as the CLF and lambda as certified, u with mu(x, u) = kappa(eta(x)) satisfies "
                         "L_f W + L_g W u + lambda W <= 0 (the certificate) and the barrier constraint mu >= 0 "
                         "(kappa >= 0), so the CLF-CBF-QP (eq. clf-cbf-qp) is feasible on the region (corollary)")
           if data is not None else "no composite certificate, no feasibility claim"}
    if nf.multi_input:
        notes.append("several inputs: the closed loop is the declared filter's policy pi with mu = kappa (the "
                     "corollary of Theorem 2 for the closed-loop condition)")
    if theorem.get("notes"):
        notes.extend(theorem["notes"])
    solver_times = [t["solver"] for t in cp.timings]
    timing = {"solves": cp.solves, "first_solver_time": cp.first_solver_time, "total_wall": time.perf_counter() - started}
    return GammaResult(gamma_min, theorem["gamma_min_theorem"], not fixed, bracket, tuple(steps), region, x0_in, data,
                       theorem, clf, reason, loop.ratios, tol, tuple(notes), timing | {"solver_times": solver_times})


def _kappa_square(certificate: Certificate) -> dict | None:
    kappa = certificate.kappa or {}
    if kappa.get("kind") == "polynomial" and "square" in str(kappa.get("design", "")):
        return {"mu_e": float(kappa["mu_e"]), "K": [float(k) for k in kappa["K"]]}
    return None


def gamma_section(result: GammaResult) -> dict:
    """The ``Certificate.gamma`` section (JSON)."""
    return result.to_json()
