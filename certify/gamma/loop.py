"""The closed loop in scaled coordinates and the composite program as data (shared by builders, checks, search).

Laurent data in s = gamma / gamma_ref, one piece per region of kappa, the map from x to z = (w, e), and
small helpers every builder uses (the largest sublevel set in a box, a Gram block as a polynomial).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import sympy

from certify.analysis.normal_form import NormalForm, cascade
from certify.errors import CertifyError
from certify.gamma.settings import POLYNOMIAL_KINDS
from certify.sos import Polynomial, SOSProgram

S = sympy.Symbol("s_gamma", positive=True)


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
    """A closed loop recast exactly to polynomials (certify.synthesis.recast), in y = the recast variables.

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
    kappa_square: dict | None = None  # why a feedback kappa_ref >= 0: {"form": "square", "c", "root" (in y)} or
    # {"form": "circle-affine", "angle": [coordinate, sin variable, cos - 1 variable]}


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
    exact_flows: Callable[[], tuple | str] | None = None  # (per piece its flow, the box, per piece its half-spaces,
    # how) as sympy expressions in (z, S) from exact numbers only (certify check's exact link,
    # certify.gamma.exact_loop), or why not (a str) where a float enters the loop; a recast loop adds its
    # denominator, arc records and exact shift (certify.gamma.recast_loop.exact_recast_loop)
    kappa_on_region: bool = False  # kappa >= 0 is proved on a region only: the composite proves it on its own region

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
        return [laurent_value(f, s, self.variables) for f in piece.flow]

    def box_at(self, s: float) -> list[Polynomial]:
        return [laurent_value(g, s, self.variables) for g in self.box]


def laurent_value(data: Laurent, s: float, variables) -> Polynomial:
    return sum((float(s) ** k * p for k, p in data.items()), Polynomial.zero(variables))


def laurent(expr: sympy.Expr, symbols: Sequence[sympy.Symbol], variables: tuple[str, ...]) -> Laurent:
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


def z_of_x_map(nf: NormalForm, ratios, gamma_ref: float, eta_e: np.ndarray, power: int, kappa_of):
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


def param_name(k: int) -> str:
    return f"s^{k}" if k >= 0 else f"s^m{-k}"


def lie_derivative(W: Polynomial, piece: Piece, names: Sequence[str], theta: dict) -> Polynomial:
    """W' = grad W . flow along one piece, flow = sum_k s^k p_k with s^k the program parameter theta[k]
    (k = 0 enters with no parameter)."""
    W_dot = Polynomial.zero(names)
    for i, f in enumerate(piece.flow):
        grad = W.diff(names[i])
        for k, p in f.items():
            W_dot = W_dot + (theta[k] * (grad * p) if k else grad * p)
    return W_dot


def largest_sublevel_in_box(P: np.ndarray, box: list[Polynomial], names) -> float:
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


def gram_polynomial(block: dict, names: tuple[str, ...]) -> Polynomial:
    basis = np.array(block["basis"], dtype=np.int64).reshape(-1, len(names))
    Q = np.array(block["gram"], dtype=float)
    monomials = [Polynomial.from_terms(row[None, :], [1.0], names) for row in basis]
    return sum((float(Q[i, j]) * monomials[i] * monomials[j] for i in range(len(monomials))
                for j in range(len(monomials))), Polynomial.zero(names))


IDENTITY_TOLERANCE = 1e-6


def replace_identity(identity: dict, rebuilt: Polynomial) -> float:
    """Put the rebuilt polynomial into a stored SOS identity; return its relative gap to the stored one.

    The check proves the rebuilt identity; the gap says whether the file's own copy was the same
    polynomial (a gap above ``IDENTITY_TOLERANCE`` means the stored identity was edited).
    """
    stored = identity.get("p") or {}
    variables = rebuilt.variables
    try:
        old = Polynomial.from_terms(np.array(stored["exponents"], dtype=np.int64).reshape(-1, len(variables)),
                                    np.array(stored["coefficients"], dtype=float), variables)
        gap = float(np.abs((old - rebuilt).coefficients).max(initial=0.0))
        scale = max(1.0, float(np.abs(rebuilt.coefficients).max(initial=0.0)))
        relative = gap / scale
    except (KeyError, TypeError, ValueError):
        relative = float("inf")
    identity["p"] = {"exponents": rebuilt.exponents.tolist(), "coefficients": [float(c) for c in rebuilt.coefficients]}
    return relative
