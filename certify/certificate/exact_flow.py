"""The SOS proof's flow rebuilt exactly from the problem, so the decrease is proved for the true zero dynamics.

A zero-dynamics SOS certificate (sos-fixed-input, sos-positive-feedback, recast or not) proves
-V'(w) . F(w) - eps |w|^2 - ... = SOS for its stored flow F, w = z(eta) - z_e. F is a float
copy; what the claims are about is the re-derived zero dynamics eta' = q(eta, mu). Here

    F_exact(w) = D(w) * (dz/deta q(eta, mu))  with  z(eta) = w + z_e

is rebuilt from the file's problem text in rational arithmetic: q re-derived from the problem,
mu = the exact mu_e of ``proof.equilibrium`` (fixed input) or the stored kappa expression parsed
with its exact rationals (a feedback), z_e = z(eta_e) at the exact equilibrium (sin and cos of
2 atan(t) are rationals), D the stored denominator read exactly. Every sin(eta_j), cos(eta_j) and
bare eta_j of dz/deta q is replaced by the stored coordinate it is (w_i + z_e_i); what is left must
be a polynomial in w after cancelling D (no variety relation is used, so the equation holds for
every eta, not only on the circle). Then w' = F_exact / D is exactly the true zero dynamics in w,
the exact SOS check proves the identities with F_exact in place of F (the tiny F - F_exact is
absorbed into the Gram matrices, exactly), and the stored F must be F_exact's float rounding.

Without ``proof.equilibrium`` (a user kappa's positive feedback) the stored floats eta_e, mu_e, read as
the exact rationals they are, are used when q(eta_e, mu) = 0 holds exactly there (eta_e = 0, say).
For a Krawczyk box (an irrational equilibrium e*, certify.certificate.equilibrium) the shift is the stored z_e
read as the exact rationals its floats are: the rewriting of D dz/deta q in the coordinates holds whatever the
shift, so F_exact(w) is still exactly the true flow in w, but F_exact(0) != 0 (z_e is not z(e*)). That offset
is kept apart (``ExactFlow.offset``), ``flow`` is F_exact - F_exact(0), and certify.certificate.robust_equilibrium
proves the identities about the true equilibrium for every point the box allows.
Else the proof's coordinates are still exact: w = z(eta) - z_e with z_e the stored V.z_e read exactly
(``stored_coordinates``). There kappa(w) is exact (kappa >= 0 on the region needs no rest point), and so is
the flow; where it vanishes exactly at w = 0 (sin(eta_e) = 1/2 read from z_e = (1/2, ...)) it is the flow
the identities are proved for (``shift`` "stored"), else (an irrational equilibrium: no exact shift exists,
and no identity with eps > 0 holds for a flow that vanishes at w* != 0) it is ``stored_flow``, which the
stored F must match per coefficient but for its dropped constant term, and the identities keep the stored F.
Where even that is impossible (a coordinate that is not sin/cos/the identity of an eta, an
irrational coefficient), ``ExactFlow.flow`` is None and ``reason`` says why; the check then compares F with
the zero dynamics at sampled points and says so.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import sympy

from certify.analysis.zero_dynamics import MU
from certify.certificate.equilibrium import exact_value
from certify.certificate.exact_rebuild import sympy_rational
from certify.model.expressions import parse_expression
from certify.sos import RationalPolynomial

ROUNDING_ULPS = 2.0 ** -52
"""A stored flow coefficient must be its exact coefficient's float rounding (relative 2^-52: one half-ulp
of rounding, doubled for safety; a 1e-12 relative edit is 4500 times larger)."""

STORED_SHIFT_ROUNDING = 1e-13
"""Relative gap allowed per coefficient of a polynomial the synthesis expanded in float arithmetic at the stored z_e
(a few ulps per product; kappa printed with 15 digits: 5e-15; a 1e-12 relative edit is ten times larger)."""


@dataclass(frozen=True)
class ExactFlow:
    """F_exact in the proof's variables w (None when it cannot be rebuilt exactly), and why / how."""

    flow: tuple[RationalPolynomial, ...] | None
    reason: str
    kappa: RationalPolynomial | None = None  # a feedback's kappa(eta) in w (proof.kappa_nonnegative's kappa(w))
    shift: str = "exact"  # "exact": at the exact equilibrium; "stored": at the stored z_e read exactly; "boxed"
    stored_flow: tuple[RationalPolynomial, ...] | None = None  # without flow: D dz/deta q at the stored z_e, exactly
    offset: tuple[Fraction, ...] | None = None  # an enclosure's F_exact(0) != 0, removed from ``flow``


def rebuild_flow(data: dict[str, Any], derived) -> ExactFlow | None:
    """F_exact of the module docstring, or an ExactFlow without flow (and the reason); None when the proof has
    no flow to rebuild."""
    V, proof = data.get("V") or {}, data.get("proof") or {}
    if "flow" not in proof or "z_of_eta" not in V:
        return None
    zd = derived.zd
    if zd.leftover:
        return ExactFlow(None, "the zero dynamics keep manifold states")
    record = proof.get("equilibrium")
    boxed = record is not None and record.get("kind") == "enclosure"
    point = _box_point(record, len(zd.eta)) if boxed else \
        _exact_point(record, len(zd.eta)) if record is not None else _float_point(data, zd)
    if isinstance(point, str):
        return ExactFlow(None, point)
    eta_e, mu_e = point
    mu = _exact_mu(data, zd, mu_e)
    if mu is None:
        return ExactFlow(None, "kappa's expression has float coefficients")
    if record is None and any(qi.subs(MU, mu).subs(dict(zip(zd.eta, eta_e))) != 0 for qi in zd.q):
        return _at_stored_shift(data, zd, mu)
    at = dict(zip(zd.eta, eta_e))
    coordinates = stored_coordinates(data, zd) if boxed else \
        stored_coordinates(data, zd, lambda zi: exact_value(zi.subs(at)))
    if isinstance(coordinates, str):
        return ExactFlow(None, coordinates)
    D = _stored_polynomial(proof.get("denominator"), coordinates.w)
    flow = coordinates.flow([qi.subs(MU, mu) for qi in zd.q], D)
    if flow is None:
        return ExactFlow(None, "D dz/deta q(eta, mu) is not a rational polynomial in the stored coordinates")
    if boxed:  # the shift is not an equilibrium: F(0) = F_exact(0) is the offset, kept apart
        offset = tuple(F.terms.get((0,) * F.nvars, Fraction(0)) for F in flow)
        flow = tuple(RationalPolynomial(F.nvars, {m: c for m, c in F.terms.items() if any(m)}) for F in flow)
        size = max((float(abs(c)) for c in offset), default=0.0)
        kappa_w = coordinates.polynomial(mu) if _is_feedback(data) and "kappa_nonnegative" in proof else None
        of = "kappa's exact expression" if _is_feedback(data) else "its exact mu_e"
        return ExactFlow(flow, "the Krawczyk box's rational shift z_e (the stored floats read exactly) and "
                         f"{of}, the offset F(0) (max |.| = {size:.2g}) kept apart", kappa_w, shift="boxed",
                         offset=offset)
    how = "the exact equilibrium" if record is not None else \
        "the stored eta_e, an exact zero of q (floats read exactly)"
    how += " and kappa's exact expression" if _is_feedback(data) else " and its exact mu_e"
    kappa_w = None
    if _is_feedback(data) and "kappa_nonnegative" in proof:  # kappa(w) = kappa(eta) in the stored coordinates
        kappa_w = coordinates.polynomial(mu)
    return ExactFlow(flow, how, kappa_w)


def _at_stored_shift(data: dict, zd, mu) -> ExactFlow:
    """The flow and kappa(w) in the stored coordinates (V.z_e read exactly) where eta_e is no exact zero of q.

    kappa >= 0 on the region is about kappa as a function, so kappa(w) needs no rest point. The flow is exact there
    but for its constant term F(0); where F(0) = 0 exactly (sin(eta_e) = 1/2 read from z_e = (1/2, ...), say) it is
    the exact flow the identities are proved for, else the stored flow (the float equilibrium's residual dropped)
    stays, compared per coefficient (``stored_flow``)."""
    reason = "the stored eta_e (no exact equilibrium stored) is not an exact zero of q, so the flow is shifted at a " \
             "float point"
    coordinates = stored_coordinates(data, zd)
    if isinstance(coordinates, str):
        return ExactFlow(None, reason)
    proof = data.get("proof") or {}
    flow = coordinates.flow([qi.subs(MU, mu) for qi in zd.q], _stored_polynomial(proof.get("denominator"),
                                                                                coordinates.w))
    kappa = coordinates.polynomial(mu) if _is_feedback(data) and "kappa_nonnegative" in proof else None
    if flow is not None and all((0,) * f.nvars not in f.terms or f.terms[(0,) * f.nvars] == 0 for f in flow):
        return ExactFlow(flow, "the stored z_e read exactly, where the flow vanishes exactly", kappa, "stored")
    return ExactFlow(None, reason, kappa, "stored", flow)


@dataclass(frozen=True)
class Coordinates:
    """The proof's coordinates w = z(eta) - z_e with z_e exact rationals (z: the stored z_of_eta)."""

    w: tuple[sympy.Symbol, ...]
    z: tuple[sympy.Expr, ...]
    eta: tuple[sympy.Symbol, ...]
    in_w: dict

    def polynomial(self, expr, D=sympy.Integer(1)) -> RationalPolynomial | None:
        """D(w) expr(eta) as a rational polynomial in w; None if it is not one (an irrational or float coefficient,
        an eta left over)."""
        return _polynomial_in_w(sympy.expand_trig(expr), self.in_w, D, list(self.w), list(self.eta))

    def flow(self, q, D=sympy.Integer(1)) -> tuple[RationalPolynomial, ...] | None:
        """D(w) dz/deta q(eta): the zero dynamics eta' = q written in w (w' = flow / D); None if not polynomial."""
        rhs = sympy.Matrix(self.z).jacobian(list(self.eta)) * sympy.Matrix(list(q))
        out = [self.polynomial(component, D) for component in rhs]
        return None if any(f is None for f in out) else tuple(out)


def stored_coordinates(data: dict[str, Any], zd, shift=None) -> Coordinates | str:
    """The proof's coordinates exactly: z_e_i = shift(z_i) (an exact equilibrium's z(eta_e)), or without ``shift``
    the stored V.z_e, each float read as the exact rational it is (the coordinates the float proof was built in,
    whether or not w = 0 is a rest point); a str says why they cannot be had."""
    V = data.get("V") or {}
    names = {str(s): s for s in zd.eta}
    w_names = list(V["z_of_eta"])
    if list((V.get("polynomial") or {}).get("variables") or w_names) != w_names:
        raise ValueError(f"V is in the variables {V['polynomial']['variables']}, not z_of_eta's {w_names}")
    z = [parse_expression(V["z_of_eta"][name], names, key="V.z_of_eta") for name in w_names]
    if shift is not None:
        z_e = [shift(zi) for zi in z]
        if any(v is None for v in z_e):
            return "z(eta_e) is not rational at the exact equilibrium"
    else:
        stored = V.get("z_e") or []
        if len(stored) != len(z):
            return "V.z_e does not have one number per coordinate"
        z_e = [sympy.Rational(*Fraction(float(c)).as_integer_ratio()) for c in stored]
    w = [sympy.Symbol(name, real=True) for name in w_names]
    in_w = _coordinates_in_w(z, w, z_e, zd.eta)
    if in_w is None:
        return "a coordinate of z(eta) is not an eta, sin(eta) or cos(eta)"
    return Coordinates(tuple(w), tuple(z), tuple(zd.eta), in_w)


def rounding_gap(stored: list[dict], exact: tuple[RationalPolynomial, ...]) -> float:
    """The largest |F - F_exact| of a coefficient over |F_exact| of it (inf on a monomial F_exact does not have)."""
    if len(stored) != len(exact):
        return float("inf")
    worst = 0.0
    for f, g in zip(stored, exact):
        F = RationalPolynomial.from_dict(f, g.nvars)
        for monomial in set(F.terms) | set(g.terms):
            a, b = F.terms.get(monomial, Fraction(0)), g.terms.get(monomial, Fraction(0))
            if a == b:
                continue
            worst = max(worst, float(abs(a - b) / abs(b)) if b else float("inf"))
    return worst


def stored_shift_gap(stored: list[dict], exact: tuple[RationalPolynomial, ...], drop_constant: bool = True,
                     forgive: float = 0.0, residual: bool = True) -> tuple[float, float]:
    """(gap, residual) of stored polynomials to the exact ones at a float shift (the zero dynamics' stored z_e, or a
    composite's float rest point). gap: the largest |F - F_exact| of a coefficient over its component's largest
    |F_exact| coefficient (the synthesis expanded the shift in floats, so a sum with cancellation carries the error of
    its largest term); inf on a monomial F_exact does not have.

    ``drop_constant``: a stored constant term may be missing (the float equilibrium's residual, dropped by
    certify.synthesis.lyapunov._drop_equilibrium_residual or the float loop); a stored one is compared.
    ``forgive``: a term missing from (or 0 in) the stored polynomial counts 0 when |F_exact| of it is at most
    ``forgive`` of the scale (the float loop drops terms below certify.certificate.exact_composite.DROPPED), else |F_exact| / scale.
    ``residual``: report the largest |F_exact(0)| over the same scale (the rest point's residual; False: 0, for a
    piece away from the rest point)."""
    if len(stored) != len(exact):
        return float("inf"), float("inf")
    gap = worst_residual = 0.0
    for f, g in zip(stored, exact):
        F = RationalPolynomial.from_dict(f, g.nvars)
        scale = max([abs(c) for c in g.terms.values()] + [Fraction(1, 10**300)])
        zero = (0,) * g.nvars
        if residual:
            worst_residual = max(worst_residual, float(abs(g.terms.get(zero, Fraction(0))) / scale))
        for monomial in set(F.terms) | set(g.terms):
            a, b = F.terms.get(monomial), g.terms.get(monomial, Fraction(0))
            if not a and (monomial == zero and drop_constant or abs(b) <= scale * Fraction(forgive)):  # (missing or 0)
                continue
            if b == 0 and a:
                gap = float("inf")
            else:
                gap = max(gap, float(abs((a or 0) - b) / scale))
    return gap, worst_residual


def _is_feedback(data: dict) -> bool:
    return data.get("method") == "sos-positive-feedback"


def _exact_point(record: dict | None, n: int) -> tuple[list[sympy.Expr], sympy.Rational] | str:
    """(eta_e, mu_e) exactly from ``proof.equilibrium`` (re-proved by certify.certificate.equilibrium), or why not."""
    if record is None:
        return "the certificate stores no exact equilibrium, so the flow is shifted at a float point"
    if record.get("kind") != "exact":
        return f"unknown equilibrium kind {record.get('kind')!r}"
    eta = [parse_expression(text, {}, key="proof.equilibrium.eta") for text in record["eta"]]
    if len(eta) != n:
        return "the exact equilibrium has the wrong number of coordinates"
    mu = Fraction(str(record["mu"]))
    return eta, sympy.Rational(mu.numerator, mu.denominator)


def _box_point(record: dict, n: int) -> tuple[list[sympy.Expr], sympy.Rational] | str:
    """(the box's rational midpoint, mu_e exactly) of an enclosure record (only mu_e is used: the shift is z_e; a
    feedback's closed-loop box has no mu, and its mu is kappa's expression, ``_exact_mu``)."""
    midpoint = record["enclosure"]["midpoint"]
    if len(midpoint) != n:
        return "the enclosure has the wrong number of coordinates"
    mu = Fraction(str(record["mu"] if record.get("closed_loop") is None else 0))
    return [sympy.Rational(str(Fraction(str(m)))) for m in midpoint], sympy.Rational(mu.numerator, mu.denominator)


def _float_point(data: dict, zd) -> tuple[list[sympy.Expr], sympy.Rational] | str:
    """(eta_e, mu_e) as the exact rationals their stored floats are (tested to be a zero of q by the caller)."""
    eta_e, mu_e = data.get("eta_e"), data.get("mu_e")
    if eta_e is None or len(eta_e) != len(zd.eta) or (mu_e is None and not _is_feedback(data)):
        return "the certificate stores no exact equilibrium, so the flow is shifted at a float point"
    as_rational = [sympy.Rational(*Fraction(float(x)).as_integer_ratio()) for x in eta_e]
    return as_rational, sympy.Rational(*Fraction(float(mu_e or 0.0)).as_integer_ratio())


def _exact_mu(data: dict, zd, mu_e: sympy.Rational) -> sympy.Expr | None:
    """mu in q(eta, mu): kappa's printed expression (exact rationals) for a feedback, else the exact mu_e."""
    if not _is_feedback(data):
        return mu_e
    kappa = data.get("kappa") or {}
    expr = parse_expression(kappa.get("expression", ""), {str(s): s for s in zd.eta}, key="kappa.expression")
    if expr.has(sympy.Float) or not expr.free_symbols <= set(zd.eta):
        return None  # (whether it is polynomial in the stored coordinates is decided by the substitution)
    return expr


def _coordinates_in_w(z, w, z_e, eta) -> dict | None:
    """{sin(eta_j) or cos(eta_j): w_i + z_e_i} and {eta_j: w_i + z_e_i} for the coordinates z_i that are those."""
    functions, bare = {}, {}
    for zi, wi, ci in zip(z, w, z_e):
        value = wi + ci
        if zi in eta:
            bare[zi] = value
        elif isinstance(zi, (sympy.sin, sympy.cos)) and zi.args[0] in eta:
            functions[zi] = value
        else:
            return None
    return {"functions": functions, "bare": bare}


def _polynomial_in_w(expr, in_w: dict, D, w, eta) -> RationalPolynomial | None:
    """D(w) times expr with every coordinate replaced by w + z_e, as a rational polynomial in w (None if not one)."""
    replaced = expr.xreplace(in_w["functions"]).xreplace(in_w["bare"])
    if replaced.free_symbols & set(eta) or replaced.has(sympy.Float):
        return None
    numerator, denominator = sympy.fraction(sympy.cancel(sympy.together(D * replaced)))
    if denominator.free_symbols or denominator == 0:
        return None
    return sympy_rational(numerator / denominator, w)


def _stored_polynomial(d: dict | None, w) -> sympy.Expr:
    """A stored polynomial (each float read as the exact rational it is) as a sympy expression in w; 1 if absent."""
    if not d:
        return sympy.Integer(1)
    if d.get("variables") is not None and [str(v) for v in d["variables"]] != [str(v) for v in w]:
        raise ValueError(f"the denominator is in the variables {d['variables']}, not {[str(v) for v in w]}")
    total = sympy.Integer(0)
    for exponents, c in zip(d["exponents"], d["coefficients"]):
        value = Fraction(c)  # a float is the exact dyadic rational it holds; "p/q" is read as written
        term = sympy.Rational(value.numerator, value.denominator)
        for wi, e in zip(w, exponents):
            term *= wi ** int(e)
        total += term
    return total
