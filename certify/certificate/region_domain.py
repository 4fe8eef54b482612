"""The region's inequality polynomials tied to the problem's domain, exactly (issue 14).

A zero-dynamics SOS certificate states its region as {V <= rho} inside region.constraints, g_i(w) >= 0, and
its identities (the S-procedure of the decrease and of {V <= rho} inside the domain) are proved for those g_i.
They are the domain's bounds lo <= x <= hi written as (x - lo)(hi - x) in the proof's coordinates
w = z(eta) - z_e (certify.synthesis.nonlinear._eta_domain, recast by certify.synthesis.lyapunov). Here each bound
whose state is a function of eta alone (it does not move with mu on the manifold phi = Gamma mu) is rebuilt in
rational arithmetic from the problem text, in the stored coordinates (z_e read exactly,
certify.certificate.exact_flow.stored_coordinates), and the stored g_i must be its float form (per coefficient,
STORED_SHIFT_ROUNDING of its largest). What is not rebuilt is said in the line: a recast angle's arc
cos(eta - m) >= cos(half-width) (transcendental), a bound on a state that moves with mu (placed at the
synthesis's mu_e), and the domain's extra constraints.
"""

from __future__ import annotations

from fractions import Fraction
from typing import Any

import sympy

from certify.certificate.check_report import CheckReport
from certify.certificate.exact_flow import STORED_SHIFT_ROUNDING, stored_coordinates, stored_shift_gap
from certify.certificate.provenance import Derived
from certify.model.expressions import parse_expression
from certify.sos import RationalPolynomial

_METHODS = ("sos-fixed-input", "sos-positive-feedback", "sos-saturated-feedback")


def domain_bounds_in_w(data: dict[str, Any], derived: Derived) -> tuple[list, int] | str:
    """The polynomial (x - lo)(hi - x) in w, exactly, of every bounded state that is a function of eta alone (and
    not constant), and how many bounds were left out (not polynomial in the stored coordinates, or moving with
    mu); a str says why none can be rebuilt."""
    coordinates = stored_coordinates(data, derived.zd)
    if isinstance(coordinates, str):
        return coordinates
    nf = derived.nf
    eta = set(derived.zd.eta)
    rebuilt, left_out = [], 0
    for state, (lo, hi) in nf.problem.bounds.items():
        expr = nf.inversion.solved.get(state)
        if expr is None or not expr.free_symbols:
            continue
        if not expr.free_symbols <= eta:  # it moves with mu on the manifold: placed at the synthesis's mu_e
            left_out += 1
            continue
        g = coordinates.polynomial((expr - lo) * (hi - expr))
        if g is None:
            left_out += 1
        else:
            rebuilt.append(g)
    return rebuilt, left_out


ARC_LINE = ("region: each recast angle's arc constraint g >= 0 (stored, the identities use it as stored) lies inside "
            "its domain bound on the circle (certify.certificate.recast_arcs: g < 0 at both ends, > 0 at the middle, "
            "outward-rounded intervals)")


def _proved_arcs(data: dict[str, Any], derived: Derived, stored: list, matched: set) -> tuple[list[str], list[str]]:
    """(bounds whose arc constraint, one of the stored g_i not ``matched``, is proved inside the bound, failures): a
    bound lo <= x <= hi (hi - lo < 2 pi) of an eta angle x the proof's coordinates hold as sin(x) and cos(x)."""
    import math

    from certify.certificate.recast_arcs import arc_within, from_stored_shift

    V = data.get("V") or {}
    names = list(V.get("z_of_eta") or [])
    z_e = V.get("z_e") or []
    if len(z_e) != len(names):
        return [], []
    symbols = {str(v): v for v in derived.zd.eta}
    z = [parse_expression(V["z_of_eta"][name], symbols, key="V.z_of_eta") for name in names]
    proved, failures = [], []
    for state, (lo, hi) in derived.nf.problem.bounds.items():
        x = derived.nf.inversion.solved.get(state)
        if x not in derived.zd.eta or float(hi) - float(lo) >= 2 * math.pi:
            continue
        where = {str(expr.func): i for i, expr in enumerate(z)
                 if expr.args == (x,) and expr.func in (sympy.sin, sympy.cos)}
        if set(where) != {"sin", "cos"}:
            continue
        i, j = where["sin"], where["cos"]
        shift = from_stored_shift(Fraction(float(z_e[i])), Fraction(float(z_e[j])))
        bound = (Fraction(str(sympy.Rational(lo))), Fraction(str(sympy.Rational(hi))))
        found = next((k for k, g in enumerate(stored) if k not in matched and not arc_within(
            RationalPolynomial.from_dict(g, len(names)), names, names[i], names[j], *bound, shift)), None)
        if found is None:
            failures.append(f"{state}: no stored constraint is proved inside [{lo}, {hi}]")
        else:
            matched = matched | {found}
            proved.append(f"{state} in [{lo}, {hi}]: g{found}")
    return proved, failures


def check_region_domain(data: dict[str, Any], derived: Derived, report: CheckReport) -> None:
    """Every rebuilt domain bound is one of the stored g_i, as its float form (module docstring)."""
    region = data.get("region") or {}
    if data.get("method") not in _METHODS or data.get("verdict") != "certified" or region.get("kind") != "sublevel":
        return
    stored = list(region.get("constraints") or [])
    built = domain_bounds_in_w(data, derived)
    if isinstance(built, str):
        report.add(f"region: the inequality polynomials are the domain's bounds (not rebuilt: {built})", True,
                   f"{len(stored)} stored")
        return
    rebuilt, left_out = built
    matched, worst = set(), 0.0
    for g in rebuilt:
        gaps = [(stored_shift_gap([s], (g,), drop_constant=False)[0], i) for i, s in enumerate(stored)
                if i not in matched]
        gap, i = min(gaps, default=(float("inf"), -1))
        worst = max(worst, gap)
        if gap <= STORED_SHIFT_ROUNDING:
            matched.add(i)
    arcs, arc_failures = _proved_arcs(data, derived, stored, matched)
    others = len(stored) - len(matched) - len(arcs)
    note = (f"; {len(arcs)} recast angle's arc(s) proved inside the bound instead (the arc line)" if arcs else "") + (
        "" if not others else (f"; the other {others} not rebuilt: a recast angle's arc (transcendental), a bound "
                               "on a state that moves with mu, or an extra domain constraint"))
    if arcs or arc_failures:
        report.add(ARC_LINE, not arc_failures, "; ".join(arc_failures) if arc_failures else ", ".join(arcs))
    left_out -= len(arcs)
    report.add("region: the domain's bounds on the internal states, rebuilt exactly in the proof's coordinates at the "
               f"stored z_e, are stored inequality polynomials as their float form (exact, {len(matched)} of "
               f"{len(stored)}{note})", worst <= STORED_SHIFT_ROUNDING and others <= left_out + len(
                   derived.nf.problem.constraints),
               f"max coefficient gap {worst:.3g} of its largest (allowed {STORED_SHIFT_ROUNDING:.2g}); {left_out} "
               "bound(s) not polynomial in the stored coordinates or moving with mu")
