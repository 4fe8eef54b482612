"""Minimum phase with a bounded barrier input: where the certified kappa(eta) is achievable with u in U.

The zero-dynamics certificate proves that eta' = q(eta, Gamma kappa(eta)) converges from {V <= rho}
(paper Defs. 3, 4). It assumes that the filter can apply mu = kappa(eta) on the boundary
phi = Gamma kappa(eta), whatever input that takes. Under input bounds the barrier input is limited
(paper, conclusion): at a state x the inputs u in U give exactly the mu in [mu_min(x), mu_max(x)],

    mu_max(x) = a(x) + max over u in U of b u,   mu_min(x) = a(x) + min over u in U of b u

(U the box and the polytope A u <= b; for a box sum_i max(b_i lo_i, b_i hi_i) and sum_i min(..), by the same
exact support function, certify/model/polytope.py)
(mu(x, u) = a(x) + b u, affine in u). The zero dynamics run with mu = kappa(eta) at the state
x(Gamma kappa(eta), eta) on the boundary, so the certificate holds under the bounds on every
sublevel set {V <= rho_b} of the region on which

    mu_min(x(Gamma kappa(eta), eta)) <= kappa(eta) <= mu_max(x(Gamma kappa(eta), eta))     (*)

(sublevel sets of V inside the region are invariant, so the zero dynamics never leave them; both
sides matter: mu = kappa has to be met exactly, not only mu >= kappa).

**Linear systems, exactly.** On the boundary xi = (kappa / k_1, 0, .., 0) (T^-1 Gamma = e_1 / k_1),
so x(Gamma kappa, eta) is affine in (kappa, eta), and on each piece of kappa (constant mu_e; for
kappa = max(0, mu_e - K (eta - eta_e)) the pieces 0 and mu_e - K (eta - eta_e)) both slacks of (*)
are affine in eta: s(eta) = c + g'(eta - eta_c), eta_c the centre of V. Their minimum over the
ellipsoid (eta - eta_c)' P (eta - eta_c) <= rho is c - sqrt(rho g' P^-1 g), so (*) holds on
{V <= rho} iff c >= 0 and rho <= c^2 / (g' P^-1 g): a closed form in exact rationals (P is the
certificate's exact P). A saturated kappa's pieces are taken on the whole ellipsoid (each
half-space dropped), which only shrinks rho_b. The section stores rho_b; certify check recomputes
every slack from the problem text (certify/certificate/bounded_minphase.py).

**Polynomial systems** (one input, a polynomial kappa): each slack of (*) is proved >= 0 on a sublevel
set of V by an S-procedure (certify/synthesis/bounded_polynomial.py). Other systems and kinds get
``status`` "not-attempted" with the reason.
"""

from __future__ import annotations

from fractions import Fraction
from typing import Any

import sympy

from certify.analysis.normal_form import NormalForm
from certify.model.certificate import Certificate
from certify.model.input_bounds import mu_range_terms
from certify.synthesis.bounded_polynomial import polynomial_bounded_zero_dynamics

KINDS = ("constant", "saturated-linear")
"""The kappa kinds whose bounded region is computed exactly (linear systems)."""


def exact(value: float | str) -> sympy.Rational:
    """A certificate number as the exact rational it denotes (a float's binary value, or a fraction string)."""
    if isinstance(value, str):
        return sympy.Rational(value)
    return sympy.Rational(Fraction(value))


def kappa_pieces(kappa: dict, eta: tuple[sympy.Symbol, ...]) -> list[tuple[str, sympy.Expr]]:
    """The affine pieces of kappa(eta) at the problem's gamma (exact, from the certificate's numbers)."""
    mu_e = exact(kappa["mu_e"])
    if kappa["kind"] == "constant":
        return [("mu = mu_e", mu_e)]
    K, eta_e = [exact(v) for v in kappa["K"]], [exact(v) for v in kappa["eta_e"]]
    linear = mu_e - sum((k * (s - c) for k, s, c in zip(K, eta, eta_e)), sympy.Integer(0))
    return [("kappa = 0 (saturated piece)", sympy.Integer(0)), ("kappa = mu_e - K (eta - eta_e)", sympy.expand(linear))]


def boundary_state(nf: NormalForm, kappa: sympy.Expr) -> dict[sympy.Symbol, sympy.Expr]:
    """x(Gamma kappa(eta), eta): the state on the zero-dynamics boundary, xi = (kappa / k_1, 0, .., 0)."""
    xi = nf.xi_symbols
    on_boundary = {xi[0]: kappa / nf.cascade.k[0], **{s: sympy.Integer(0) for s in xi[1:]}}
    return {x: sympy.expand(expr.subs(on_boundary)) for x, expr in nf.inversion.solved.items()}


def mu_range(nf: NormalForm) -> tuple[sympy.Expr, sympy.Expr]:
    """(mu_min(x), mu_max(x)) = a(x) + (min, max) over U of b u for constant b (linear systems; U the box and
    polytope, certify/model/polytope.py's exact support value); +-oo where U is open in b's direction."""
    inputs = nf.problem.inputs
    a = sympy.expand(nf.mu.subs({u: 0 for u in inputs}))
    least, largest = mu_range_terms([sympy.diff(nf.mu, u) for u in inputs], nf.problem)
    return a + least, a + largest


def largest_rho(slack: sympy.Expr, eta, center, P_inv: sympy.Matrix) -> sympy.Expr:
    """The largest rho with slack >= 0 on {(eta - c)' P (eta - c) <= rho}; slack affine in eta (oo: all rho)."""
    if slack.has(sympy.oo):  # an open side of U that mu can use: that side never binds
        return sympy.oo
    g = sympy.Matrix([sympy.diff(slack, s) for s in eta])
    c = slack.subs(dict(zip(eta, center)))
    if c < 0:
        return sympy.Integer(0)
    spread = (g.T * P_inv * g)[0, 0]
    return sympy.oo if spread == 0 else c**2 / spread


def ellipsoid_center(method: str, V: dict, eta_e) -> list[sympy.Rational]:
    """The centre of the invariant ellipsoids: eta_e for a fixed input (A_eta Hurwitz, so every translate
    (eta - eta_e)' P (eta - eta_e) of a V centred at 0 decreases along eta' = A_eta (eta - eta_e)), else V's."""
    return [exact(v) for v in (eta_e if method == "lmi-fixed-input" else V["center"])]


def with_bounded_zero_dynamics(section: dict[str, Any] | None, nf: NormalForm,
                               certificate: Certificate) -> dict[str, Any] | None:
    """The ``input_bounds`` section with its ``zero_dynamics`` entry (None: no input bounds)."""
    if section is None:
        return None
    return {**section, "zero_dynamics": bounded_zero_dynamics(nf, certificate)}


def bounded_zero_dynamics(nf: NormalForm, certificate: Certificate) -> dict[str, Any]:
    """The ``zero_dynamics`` part of the ``bounded_minimum_phase`` section (module docstring)."""
    kappa, V = certificate.kappa or {}, certificate.V or {}
    if certificate.verdict == "certified" and not nf.problem.is_linear:
        return polynomial_bounded_zero_dynamics(nf, certificate)
    why = _not_attempted(nf, certificate)
    if why:
        return {"status": "not-attempted", "reason": why}
    eta = nf.eta_symbols
    P = sympy.Matrix([[sympy.Rational(v) for v in row] for row in V["P_exact"]])
    center = ellipsoid_center(certificate.method, V, certificate.eta_e)
    low, high = mu_range(nf)
    pieces = []
    for name, piece in kappa_pieces(kappa, eta):
        x = boundary_state(nf, piece)
        slacks = (sympy.expand(high.subs(x) - piece), sympy.expand(piece - low.subs(x)))
        rhos = [largest_rho(s, eta, center, P.inv()) for s in slacks]
        pieces.append({"piece": name, "rho_upper": sympy.sstr(rhos[0]), "rho_lower": sympy.sstr(rhos[1])})
    region = certificate.region or {}
    rho_region = exact(region["rho"]) if region.get("kind") == "sublevel" else sympy.oo
    rho_bound = min([rho_region] + [sympy.Rational(p[k]) if p[k] != "oo" else sympy.oo for p in pieces
                                    for k in ("rho_upper", "rho_lower")])
    return {"status": "computed", "method": "linear-ellipsoid", "pieces": pieces,
            "rho_region": sympy.sstr(rho_region), "rho": sympy.sstr(rho_bound),
            "reason": _reason(rho_bound, rho_region)}


def _not_attempted(nf: NormalForm, certificate: Certificate) -> str | None:
    """Why no bounded zero-dynamics region is computed (None: it is)."""
    kappa, V = certificate.kappa or {}, certificate.V or {}
    if certificate.verdict != "certified":
        return "no zero-dynamics certificate to restrict"
    if not nf.problem.is_linear or nf.multi_input or nf.inversion.leftover:
        return "the exact bounded region is implemented for linear single-input systems only"
    if kappa.get("kind") not in KINDS or V.get("kind") != "quadratic" or "P_exact" not in V:
        return f"kappa of kind {kappa.get('kind')!r} with V of kind {V.get('kind')!r}: the exact region needs a " \
               "constant or saturated-linear kappa and a quadratic V with an exact P"
    if (certificate.region or {}).get("kind") not in ("global", "sublevel"):
        return f"region of kind {(certificate.region or {}).get('kind')!r}"
    return None


def _reason(rho: sympy.Expr, rho_region: sympy.Expr) -> str:
    if rho == sympy.oo:
        return "kappa(eta) is achievable with u in U at every eta: the bound never restricts the zero dynamics"
    if rho == 0:
        return "the bound leaves no sublevel set of V on which kappa(eta) is achievable with u in U"
    if rho == rho_region:
        return f"the bound does not shrink the certified region {{V <= {float(rho):.6g}}}"
    return f"the bound shrinks the certified region from {{V <= {float(rho_region):.6g}}} to {{V <= {float(rho):.6g}}}"
