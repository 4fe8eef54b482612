"""The composite certificate's flow rebuilt exactly from the problem (the gamma stage's flow link, issue 14).

The composite identities -W' - lambda W - ... = SOS are proved exactly for the flow they are given
(certify.gamma.exact_checks). The stored piece flows are float evaluations of the closed loop at s;
here the closed loop is rebuilt from the problem text (certify.gamma.closed_loop) with exact numbers
only: the exact shift of the zero dynamics (certify.gamma.exact_point), mu_e as the exact rational of
that point, or the stored kappa expression with its exact rationals, and the gains
gamma_i = ratio_i gamma_ref s at s = gamma_min / gamma_ref exactly (gamma_min the claimed number, read as
the exact rational it is). That flow, F_exact, replaces the stored one in the exact identities, so the
decrease is proved for the true closed loop at the claimed gamma_min; the stored flow must agree with it to
float rounding (ROUNDING relative per coefficient; a term below 1e-12 of its component's largest, which the
loop's float form drops, may be missing).

The pieces' half-spaces (a saturated kappa: mu_e - K e >= 0 and its complement, K read exactly; or p >= 0
for max(0, p)) are rebuilt the same way (certify.gamma.exact_loop) and replace the stored ones in the exact
identities. A loop with neither an exact equilibrium shift nor stored floats that are an exact rest point (an
irrational equilibrium, a kappa printed in decimals) is rebuilt all the same at its shift (``_at_stored_shift``):
its half-spaces and box need no rest point and replace the stored ones in the exact identities, its flows are
compared per coefficient (but for the constant term of the piece at z = 0, the rest point's residual) and the
identities keep the stored flows. A Krawczyk-boxed (irrational) equilibrium goes further: the loop is rebuilt
exactly at the stored floats read exactly (a recast loop: at a rational point on the circle near them,
certify.gamma.exact_point.circle_point, as sin/cos of a float are not rational), its offset F(0) != 0 kept apart
(``offsets``), and certify.certificate.robust_composite proves the identities about the loop's true rest point.
Not rebuilt exactly (the sampled comparison of certify.certificate.numbers stays, and says so): recast
(trigonometric or rational) loops with a float eta_e that is not boxed (sin and cos of a nonzero rational are
transcendental), and designed kappas whose expression has float coefficients. The domain's box
inequalities g(z) >= 0 of the S-procedure are rebuilt the same way (x's bounds through x(z) at gamma_min)
and replace the stored ones in the exact identities; the stored box must agree like the flow.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import sympy

from certify.certificate.exact_rebuild import sympy_rational
from certify.errors import CertifyError
from certify.gamma.loop import S
from certify.sos import RationalPolynomial

ROUNDING = 1e-13
"""Relative gap allowed per flow coefficient between the stored float loop and the exact one (the float form
sums s^k p_k in float64: a few ulps; a 1e-12 relative edit is ten times larger)."""
DROPPED = 1e-12
"""The float loop drops terms below this fraction of a component's largest coefficient (certify.gamma.loop.laurent)."""


@dataclass(frozen=True)
class ExactComposite:
    """Per piece, F_exact in the composite's variables (None when it cannot be rebuilt exactly), and why / how."""

    flows: tuple[tuple[RationalPolynomial, ...], ...] | None
    reason: str
    box: tuple[RationalPolynomial, ...] = ()  # the domain's box inequalities g(z) >= 0 at gamma_min, exactly
    halfspaces: tuple[tuple[RationalPolynomial, ...], ...] = ()  # per piece its half-spaces h(z) >= 0, exactly
    denominator: RationalPolynomial | None = None  # a recast loop's common denominator D, exactly
    box_gap: float = 0.0  # a recast arc constraint with a transcendental cos(w): the stored one's gap to it
    offsets: tuple[tuple[Fraction, ...], ...] | None = None  # a Krawczyk-boxed equilibrium: per piece F_exact(0) != 0,
    # removed from ``flows`` (certify.certificate.robust_composite proves the identities about the true rest point)
    stored_flows: tuple[tuple[RationalPolynomial, ...], ...] | None = None  # without flows: the loop at its float
    # rest point (no exact one), exact; compared per coefficient, the identities keep the stored flows


def rebuild_composite_flows(data: dict[str, Any], loop) -> ExactComposite:
    """F_exact of the module docstring for the stored composite, from the rebuilt closed ``loop``."""
    composite = data["gamma"]["composite"]
    boxed = ((data.get("proof") or {}).get("equilibrium") or {}).get("kind") == "enclosure"
    built = "the loop has no exact rebuild" if loop.exact_flows is None else \
        loop.exact_flows(require_rest=False) if boxed else loop.exact_flows()
    if isinstance(built, str) and loop.recast is None and built.endswith("(no exact rest point)"):
        shifted = _at_stored_shift(composite, loop, built)
        if shifted is not None:
            return shifted
    if isinstance(built, str):
        return ExactComposite(None, ("a recast loop: " if loop.recast is not None else "") + built)
    raw, raw_box, raw_halfspaces, how = built[:4]
    gamma_ref = sympy.nsimplify(loop.gamma_ref)  # as the loop's gains gamma_i = ratio_i gamma_ref s are built
    gamma = Fraction(float(composite["gamma"]))
    s = sympy.Rational(gamma.numerator, gamma.denominator) / gamma_ref
    symbols = [sympy.Symbol(name, real=True) for name in loop.variables]
    exact = [[_at(component, s, symbols) for component in piece] for piece in raw]
    box = [_at(g, s, symbols) for g in raw_box]
    box, box_gap = _transcendental_arcs(box, raw_box, composite.get("box") or [], symbols) if loop.recast is not None \
        else (box, 0.0)
    halfspaces = [[_at(h, s, symbols) for h in piece] for piece in raw_halfspaces]
    denominator = _at(built[4], s, symbols) if len(built) > 4 else None
    if any(p is None for piece in exact + halfspaces for p in piece) or any(g is None for g in box) or (
            len(built) > 4 and denominator is None):
        return ExactComposite(None, "the closed loop is not a polynomial with rational coefficients in z")
    offsets = None
    if boxed:  # the float shift is no rest point: F(0) of the piece at rest (piece 0) is the offset, kept apart as for
        # the zero dynamics' flow; another piece (max(0, p)'s p <= 0) keeps its constant (offset 0)
        origin = (0,) * len(symbols)
        offsets = tuple(tuple(F.terms.get(origin, Fraction(0)) if k == 0 else Fraction(0) for F in piece)
                        for k, piece in enumerate(exact))
        exact = [[RationalPolynomial(F.nvars, {m: c for m, c in F.terms.items() if any(m) or k != 0}) for F in piece]
                 for k, piece in enumerate(exact)]
        size = max((float(abs(c)) for piece in offsets for c in piece), default=0.0)
        how += f", the offset F(0) (max |.| = {size:.2g}) kept apart"
    return ExactComposite(tuple(tuple(piece) for piece in exact), f"{how} and gamma_min read exactly", tuple(box),
                          tuple(tuple(piece) for piece in halfspaces), denominator, box_gap, offsets)


def _at_stored_shift(composite: dict, loop, reason: str) -> ExactComposite | None:
    """The loop rebuilt exactly where z = 0 is no exact rest point (an irrational equilibrium, a kappa printed in
    decimals): its half-spaces and box need no rest point, so they replace the stored ones in the exact identities;
    its flows are exact but for their constant terms (the rest point's residual), compared per coefficient, and the
    identities keep the stored flows (none with lambda > 0 can hold for a flow that vanishes at z* != 0)."""
    built = loop.exact_flows(require_rest=False)
    if isinstance(built, str):
        return None
    gamma = Fraction(float(composite["gamma"]))
    s = sympy.Rational(gamma.numerator, gamma.denominator) / sympy.nsimplify(loop.gamma_ref)
    symbols = [sympy.Symbol(name, real=True) for name in loop.variables]
    flows = [[_at(f, s, symbols) for f in piece] for piece in built[0]]
    box = [_at(g, s, symbols) for g in built[1]]
    halfspaces = [[_at(h, s, symbols) for h in piece] for piece in built[2]]
    if any(p is None for piece in flows + halfspaces for p in piece) or any(g is None for g in box):
        return None
    return ExactComposite(None, reason, tuple(box), tuple(tuple(piece) for piece in halfspaces),
                          stored_flows=tuple(tuple(piece) for piece in flows))


def _transcendental_arcs(box, raw_box, stored, symbols):
    """A recast loop's box with each arc constraint whose cos(w) (or sin/cos of m) is transcendental replaced by the
    stored one read exactly, and the stored ones' largest relative gap to the true coefficients (40 digits).

    The S-procedure identity holds for whatever g it is given and the region {W <= rho} is proved to lie in the
    stored g >= 0 (exactly), so the stored arc is sound in the decrease proof; the gap ties it to the domain's arc."""
    out, worst = [], 0.0
    for k, (g, raw) in enumerate(zip(box, raw_box)):
        if g is not None:
            out.append(g)
            continue
        if k >= len(stored):
            return box, float("inf")
        exact = sympy.Poly(sympy.expand(sympy.sympify(raw)), *symbols)
        kept = {tuple(int(v) for v in e): float(c) for e, c in zip(stored[k]["exponents"], stored[k]["coefficients"])}
        true = {tuple(m): float(c.evalf(40)) for m, c in exact.terms()}
        for monomial in set(kept) | set(true):
            a, b = kept.get(monomial, 0.0), true.get(monomial, 0.0)
            worst = max(worst, abs(a - b) / abs(b) if b else (float("inf") if a else 0.0))
        out.append(RationalPolynomial.from_dict(stored[k], len(symbols)))
    return out, worst


def _at(expr, s, symbols) -> RationalPolynomial | None:
    """A loop expression in (z, S) at S = s (exact) as a rational polynomial in z; None if it is not one."""
    value = sympy.expand(sympy.sympify(expr).subs(S, s))
    if value.has(sympy.Float) or value.free_symbols - set(symbols):
        return None
    try:
        return sympy_rational(value, symbols)
    except (sympy.PolynomialError, CertifyError, ValueError):
        return None


def rounding_gap(stored: list[dict], exact: tuple[RationalPolynomial, ...]) -> float:
    """The largest relative gap of a stored coefficient to its exact one (a term missing from the stored flow
    counts only above DROPPED of its component's largest coefficient; inf for a term F_exact lacks)."""
    if len(stored) != len(exact):
        return float("inf")
    worst = 0.0
    for f, g in zip(stored, exact):
        F = RationalPolynomial.from_dict(f, g.nvars)
        largest = max((abs(c) for c in g.terms.values()), default=Fraction(0))
        for monomial in set(F.terms) | set(g.terms):
            a, b = F.terms.get(monomial), g.terms.get(monomial, Fraction(0))
            if a is None:
                if abs(b) > largest * Fraction(DROPPED):
                    worst = max(worst, 1.0)
                continue
            if a != b:
                worst = max(worst, float(abs(a - b) / abs(b)) if b else float("inf"))
    return worst
