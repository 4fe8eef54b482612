"""Exact equilibria off the rationals: a rational point on the curve of equilibria, or a Krawczyk box.

The fixed-input condition (Def. 3) asks for SOME constant mu_e >= 0 whose equilibrium is stable; the
grid of mu values it is searched on is a heuristic. When q(eta, mu_e) = 0 has an irrational solution
(sqrt(2), a Cardano radical, asin(mu/8)) but the equilibria form a curve that is rational in one
coordinate p (q = 0 solves for the other coordinates and mu as rational functions of p), moving mu_e
by ~1e-10 along that curve gives an equilibrium that is exact: p rational, every other coordinate and
mu_e rational. An angle theta inside sin/cos is parametrised by t = tan(theta/2) (sin = 2t/(1+t^2),
cos = (1-t^2)/(1+t^2)): a rational t puts (sin theta, cos theta) exactly on the circle, so the recast
shift z_e is rational while theta = 2 atan(t) itself is transcendental. The flow is then shifted
exactly and no rounding constant enters the SOS identities.

Where no such curve exists (mu does not enter, or the curve is not rational), ``enclosure_of`` gives a
Krawczyk box (certify.analysis.enclosure) around the float equilibrium: a proof that the true
equilibrium is unique in that box, stored with the certificate and re-proved by ``certify check``.
"""

from __future__ import annotations

import functools

from dataclasses import dataclass
from fractions import Fraction

import numpy as np
import sympy

from certify.analysis.enclosure import Enclosure, enclose
from certify.analysis.symbolic import _SimplifyTimeout, _time_limit
from certify.analysis.zero_dynamics import MU, ZeroDynamics

SNAP_TOLERANCE = 1e-10
"""How far (relative) the rational parameter may move from the float equilibrium's."""


@dataclass(frozen=True)
class ExactEquilibrium:
    """q(eta, mu) = 0 exactly: mu rational, eta rational or 2 atan(t) (t rational) for an angle."""

    mu: sympy.Rational
    eta: tuple[sympy.Expr, ...]
    tangents: dict[str, sympy.Rational]  # angle coordinate -> t = tan(theta / 2)

    def to_dict(self, zd: ZeroDynamics) -> dict:
        """The JSON form: mu and each coordinate as "p/q", angles as their half-angle tangent."""
        return {"mu": str(self.mu), "eta": {str(s): (f"2*atan({self.tangents[str(s)]})" if str(s) in self.tangents
                                                     else str(v)) for s, v in zip(zd.eta, self.eta)},
                "tangents": {k: str(v) for k, v in self.tangents.items()}}


def _angles(q) -> list[sympy.Symbol] | None:
    """Coordinates that appear inside sin/cos, or None when a trig argument is not a bare coordinate."""
    found = set()
    for expr in q:
        for f in sympy.expand_trig(expr).atoms(sympy.sin, sympy.cos, sympy.tan):
            if not f.args[0].is_Symbol:
                return None
            found.add(f.args[0])
    return sorted(found, key=str)


def half_angle(expr: sympy.Expr, angle: sympy.Symbol, t: sympy.Symbol) -> sympy.Expr:
    """expr with sin/cos/tan of ``angle`` written in t = tan(angle / 2) (rational in t)."""
    s, c = 2 * t / (1 + t**2), (1 - t**2) / (1 + t**2)
    expanded = sympy.expand_trig(expr)
    return expanded.xreplace({sympy.sin(angle): s, sympy.cos(angle): c, sympy.tan(angle): s / c})


def rational_equilibrium(zd: ZeroDynamics, eta_e, mu_value: float, *, same_floats: bool = False
                         ) -> ExactEquilibrium | None:
    """An exact equilibrium within ~1e-10 of (eta_e, mu_value) on a rational curve of equilibria, or None.

    mu_e >= 0 is kept; mu_value = 0 stays 0 only if its equilibrium is already rational (then the
    snapped parameter is exact). ``same_floats``: only a point whose floats are exactly eta_e and
    mu_value (a later stage recovering the exact point from a certificate's floats). See the module
    docstring.
    """
    if zd.leftover or zd.manifold or zd.free_inputs or not any(qi.has(MU) for qi in zd.q):
        return None
    angles = _angles(zd.q)
    if angles is None:
        return None
    params = {a: sympy.Symbol(f"t_{a}", real=True) for a in angles}
    equations = []
    for qi in zd.q:
        for a, t in params.items():
            qi = half_angle(qi, a, t)
        if any(qi.has(a) for a in angles):
            return None  # an angle also appears bare: theta = 2 atan(t) is not rational
        equations.append(sympy.numer(sympy.together(qi)))
    unknowns = [params.get(s, s) for s in zd.eta]
    floats = [float(np.tan(float(v) / 2)) if s in params else float(v) for s, v in zip(zd.eta, eta_e)]
    def to_eta(values):
        return tuple(2 * sympy.atan(v) if s in params else v for s, v in zip(zd.eta, values))

    def accept(values, mu) -> bool:
        if not same_floats:
            return True
        return float(mu) == float(mu_value) and all(float(v) == float(x) for v, x in zip(to_eta(values), eta_e))

    for j, p in enumerate(unknowns):
        found = _on_curve(equations, unknowns, j, floats, mu_value, accept)
        if found is not None:
            values, mu = found
            tangents = {str(s): v for s, v in zip(zd.eta, values) if s in params}
            return ExactEquilibrium(mu, to_eta(values), tangents)
    return None


def _on_curve(equations, unknowns, j: int, floats: list[float], mu_value: float, accept):
    """(values, mu) rational with unknowns[j] snapped near floats[j] on a rational branch, or None."""
    p = unknowns[j]
    rest = [u for i, u in enumerate(unknowns) if i != j] + [MU]
    branches = _branches(tuple(equations), tuple(rest))
    if branches is None:
        return None
    scale = max(1.0, max(abs(v) for v in floats))
    for branch in branches:
        if set(branch) != set(rest) or not all(_rational_in(branch[u], p) for u in rest):
            continue
        for candidate in _snaps(floats[j], mu_value):
            at = {p: candidate}
            try:
                values = {u: sympy.simplify(branch[u].subs(at)) for u in rest}
            except (ZeroDivisionError, ValueError):
                continue
            if not all(v.is_Rational for v in values.values()):
                continue
            point = [candidate if u == p else values[u] for u in unknowns]
            mu = values[MU]
            close = all(abs(float(v) - x) <= 1e-7 * scale for v, x in zip(point, floats))
            if close and mu >= 0 and abs(float(mu) - mu_value) <= 1e-7 * max(1.0, abs(mu_value)) and accept(point, mu):
                return point, mu
    return None


@functools.lru_cache(maxsize=64)
def _branches(equations: tuple, rest: tuple) -> list[dict] | None:
    """The solution branches of equations for the unknowns rest (None if sympy gives up or times out).

    Cached: they depend on the zero dynamics only, not on the candidate equilibrium being snapped, and
    a search tries many candidates of one system (measured: 40 calls, 50 s, before the cache)."""
    try:
        with _time_limit(5.0):
            return sympy.solve(list(equations), list(rest), dict=True)
    except (_SimplifyTimeout, NotImplementedError, ValueError, TypeError):
        return None


def _rational_in(expr: sympy.Expr, p: sympy.Symbol) -> bool:
    """Whether expr is a rational function of p with rational coefficients (no radicals, no floats)."""
    if expr.has(sympy.Float) or expr.free_symbols - {p}:
        return False
    numerator, denominator = sympy.fraction(sympy.together(expr))
    try:
        return all(c.is_Rational for part in (numerator, denominator) for c in sympy.Poly(part, p).coeffs())
    except sympy.PolynomialError:
        return False


def _snaps(x: float, mu_value: float):
    """Rationals within SNAP_TOLERANCE of x, small denominators first (x itself when it is one)."""
    tolerance = SNAP_TOLERANCE * max(1.0, abs(x))
    exact = Fraction(x)
    seen = set()
    for bound in (10**3, 10**4, 10**5, 10**6, 10**7, 10**8, 10**9, 10**10):
        r = exact.limit_denominator(bound)
        for candidate in (r, r + Fraction(1, bound * bound), r - Fraction(1, bound * bound)):
            if abs(candidate - exact) <= tolerance and candidate not in seen:
                seen.add(candidate)
                yield sympy.Rational(candidate.numerator, candidate.denominator)
    del mu_value


def enclosure_of(zd: ZeroDynamics, eta_e, mu_value: sympy.Expr) -> Enclosure | None:
    """A Krawczyk box proved to hold exactly one zero of q(., mu_value), around the float eta_e (mu_value may be
    an expression in eta: kappa(eta), the closed loop's rest point)."""
    if zd.leftover or zd.manifold or zd.free_inputs or not len(zd.eta):
        return None
    q = [qi.subs(MU, mu_value) for qi in zd.q]
    floats = [float(v) for v in eta_e]
    for radius in (1e-15, 1e-12, 1e-9):  # the narrowest box that holds the floats (a root solver's ~1e-15 miss)
        try:
            box = enclose(q, zd.eta, floats, radii=(radius,))
        except (ValueError, TypeError, ZeroDivisionError):
            return None
        if box is not None and box.contains(floats):
            return box
    return None


def equilibrium_record(zd: ZeroDynamics, point, mu_exact, eta_e, mu_e: float, kappa: sympy.Expr | None = None
                       ) -> dict | None:
    """The certificate's ``proof.equilibrium``: the exact point, or a Krawczyk box around the float one.

    "exact": mu and every coordinate as text ("p/q", or "2*atan(p/q)" for an angle), with q(eta, mu) = 0
    exactly (``kappa``: mu is kappa(eta), the positive-feedback case). "enclosure": mu read as the
    rational its float is, and a box proved to hold exactly one zero of q(., mu) (the float point's
    shift is then not an equilibrium; certify.certificate.robust_equilibrium re-proves the SOS identities
    about the true zero for every point of the box). None when neither exists.
    """
    def readable(v) -> bool:
        return v.is_Rational or (v.func == sympy.Mul and len(v.args) == 2 and v.args[0] == 2
                                 and v.args[1].func == sympy.atan and v.args[1].args[0].is_Rational)

    if point is not None and all(isinstance(v, sympy.Basic) and readable(v) for v in point):
        mu = kappa.subs(dict(zip(zd.eta, point))) if kappa is not None else mu_exact
        mu = sympy.simplify(sympy.expand_trig(mu)) if mu is not None else None
        if mu is not None and mu.is_Rational:
            return {"kind": "exact", "mu": str(mu), "eta": [sympy.sstr(v) for v in point]}
    if kappa is not None:  # the closed loop's one rest point q(., kappa(.)) = 0, boxed (None if kappa has floats)
        return closed_loop_record(zd, kappa, eta_e, of="kappa")
    mu = sympy.Rational(float(mu_e))
    box = enclosure_of(zd, eta_e, mu)
    return None if box is None else {"kind": "enclosure", "mu": str(mu), "enclosure": box.to_dict()}


def closed_loop_record(zd: ZeroDynamics, p: sympy.Expr, eta_e, of: str = "p") -> dict | None:
    """``proof.equilibrium`` of the saturated feedback max(0, p) (paper Def. 4) when the float eta_e is no exact rest
    point of its on piece eta' = q(eta, p(eta)) (an irrational root; the user's p read as exact rationals): a box
    proved to hold exactly one zero of q(., p(.)), with p > 0 on it (checked again by certify check), so that
    certify.certificate.robust_equilibrium proves the two-piece identities about that true rest point e*. None when
    the floats are an exact rest point (the exact flow link needs no box), p has float coefficients, or no box is
    proved. ``of`` "kappa": the same box for a feedback kappa itself (sos-positive-feedback: p is kappa, no max), whose
    identities and kappa >= 0 proof are then proved about e* (certify.certificate.robust_equilibrium)."""
    if p.has(sympy.Float) or zd.leftover or zd.manifold or zd.free_inputs:
        return None
    at = {s: sympy.Rational(*Fraction(float(v)).as_integer_ratio()) for s, v in zip(zd.eta, eta_e)}
    if all(sympy.expand(qi.subs(MU, p).subs(at)) == 0 for qi in zd.q):
        return None
    box = enclosure_of(zd, eta_e, p)
    return None if box is None else {"kind": "enclosure", "closed_loop": of, "enclosure": box.to_dict()}
