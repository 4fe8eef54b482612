"""Minimum phase with a bounded barrier input, for polynomial zero dynamics: one more S-procedure per bound.

On the zero-dynamics boundary phi = Gamma kappa(eta) the barrier input must equal kappa(eta) at the
state x(Gamma kappa(eta), eta) (certify/synthesis/bounded_minphase.py). With one input,
mu(x, u) = a(x) + b(x) u; where b is a nonzero number on the boundary the inputs u in U = [lo, hi]
give exactly the mu in [a + min(b lo, b hi), a + max(b lo, b hi)], so kappa is achievable with u in U
at eta iff both slacks

    s_upper(eta) = a(x) + max(b lo, b hi) - kappa(eta) >= 0,   s_lower(eta) = kappa(eta) - a(x) - min(b lo, b hi) >= 0

(x = x(Gamma kappa(eta), eta); an infinite side has no slack). For a polynomial system, a polynomial
kappa (constant, designed square, a user polynomial) and a polynomial inversion, each slack is a
polynomial in eta, hence in the proof's coordinates w = eta - eta_e. On {V <= rho} within the
domain inequalities g_i >= 0 (and the recast equalities e_k = 0) it is proved nonnegative by

    s(w) - t(w) (rho - V(w)) - sum_i s_i(w) g_i(w) - sum_k l_k(w) e_k(w)   SOS,  t, s_i SOS

(the S-procedure of certify/synthesis/region_kappa.py, with the slack in place of kappa). rho starts
at the certified region's rho (1e6 for a global certificate) and is bisected down over dyadic
rationals until the program is feasible: every sublevel set {V <= rho'} inside the certified region
is invariant (V decreases on it), so the zero dynamics never leave {V <= rho_b}, rho_b the least of
the slacks' rho and the region's, and there mu = kappa(eta) is met with u in U. Each slack's
proof (Gram data, exact section, free multipliers) is stored; certify check rebuilds the slack from
the problem text and proves the identity in rational arithmetic (certify/certificate/bounded_polynomial.py).
"""

from __future__ import annotations

from fractions import Fraction
from typing import Any

import sympy

from certify.analysis.normal_form import NormalForm
from certify.model.certificate import Certificate
from certify.model.expressions import parse_expression
from certify.sos import Polynomial, SOSProgram
from certify.synthesis.region_kappa import s_procedure

GRAM_MARGIN = 1e-6
TIME_LIMIT = 30.0
BISECTION_STEPS = 14
GLOBAL_START = Fraction(10**6)
"""Where a global certificate's bisection of rho starts."""

POLYNOMIAL_KINDS = ("constant", "polynomial", "user")
"""kappa kinds that are one polynomial in eta (a saturation max(0, .) has two pieces: not handled here)."""


def _exact(value: float | str) -> sympy.Rational:
    return sympy.Rational(value) if isinstance(value, str) else sympy.Rational(Fraction(value))


def kappa_polynomial(kappa: dict, eta: tuple[sympy.Symbol, ...]) -> sympy.Expr:
    """kappa(eta) at the problem's gamma from the certificate's kappa data, every float read as its exact value."""
    if kappa["kind"] == "constant":
        return _exact(kappa["mu_e"])
    if kappa["kind"] == "polynomial" and "K" in kappa:  # the designed square (2 mu_e - K (eta - eta_e))^2 / (4 mu_e)
        mu_e = _exact(kappa["mu_e"])
        deviation = sum((_exact(k) * (s - _exact(c)) for k, s, c in zip(kappa["K"], eta, kappa["eta_e"])),
                        sympy.Integer(0))
        return sympy.expand((2 * mu_e - deviation) ** 2 / (4 * mu_e))
    expr = parse_expression(kappa["expression"], {str(s): s for s in eta}, key="kappa.expression")
    return sympy.expand(expr.xreplace({f: _exact(float(f)) for f in expr.atoms(sympy.Float)}))


def boundary_slacks(nf: NormalForm, kappa: sympy.Expr) -> tuple[list[tuple[str, sympy.Expr]], str | None]:
    """The slacks (side, s(eta)) of mu = kappa(eta) with u in U on the boundary, or ([], why not)."""
    (u,) = nf.problem.inputs
    xi = nf.xi_symbols
    on_boundary = {xi[0]: kappa / nf.cascade.k[0], **{s: sympy.Integer(0) for s in xi[1:]}}
    x = {state: sympy.expand(expr.subs(on_boundary)) for state, expr in nf.inversion.solved.items()}
    mu = sympy.expand(nf.mu.subs(x))
    b, a = sympy.expand(sympy.diff(mu, u)), sympy.expand(mu.subs(u, 0))
    if not b.is_number or b == 0:
        return [], f"L_g L_f^(r-1) h = {sympy.sstr(b)} on the boundary is not a nonzero number"
    lo, hi = nf.problem.input_bounds.get(u, (-sympy.oo, sympy.oo))
    top, bottom = max(b * lo, b * hi), min(b * lo, b * hi)
    slacks = ([("upper", sympy.expand(a + top - kappa))] if top.is_finite else []) + \
             ([("lower", sympy.expand(kappa - a - bottom))] if bottom.is_finite else [])
    eta = nf.eta_symbols
    for side, slack in slacks:
        if slack.free_symbols - set(eta) or not slack.is_polynomial(*eta):
            return [], f"the {side} slack {sympy.sstr(slack)} is not a polynomial in eta"
    return slacks, None


def in_proof_coordinates(slack: sympy.Expr, eta, V: dict) -> Polynomial:
    """s(eta) as a polynomial in the proof's w = eta - z_e (V's coordinates; z_of_eta must be the identity)."""
    names = tuple(V["variables"])
    w = [sympy.Symbol(n) for n in names]
    shift = {s: wi + _exact(c) for s, wi, c in zip(eta, w, V["z_e"])}
    return Polynomial.from_sympy(sympy.expand(slack.subs(shift)), w)


def _program(slack: Polynomial, V: Polynomial, inequalities, equalities) -> tuple[SOSProgram, dict]:
    """s - t (rho_b - V) - sum s_i g_i - sum l_k e_k SOS, with rho_b a parameter (re-used across the bisection)."""
    prog = SOSProgram(V.variables, margin=GRAM_MARGIN, name="bounded barrier input on the region")
    free = s_procedure(prog, slack, V, prog.parameter("rho_b", 1.0), inequalities, equalities, "slack", "bounded_slack")
    return prog, free


def slack_on_region(slack: Polynomial, V: Polynomial, rho: Fraction, inequalities, equalities) -> dict | None:
    """The largest dyadic rho' <= rho with slack >= 0 on {V <= rho'} proved, and its proof record (None: none)."""
    prog, free = _program(slack, V, inequalities, equalities)
    found: dict[Fraction, dict] = {}

    def feasible(value: Fraction) -> bool:
        prog.set_parameters(rho_b=float(value))
        result = prog.solve(time_limit=TIME_LIMIT)
        if result.feasible:
            values = {k: result.value(p) for k, p in free.items()}
            found[value] = {"sos": result.certificate_data(), "multipliers": {
                k: (v if isinstance(v, Polynomial) else Polynomial.constant(float(v), V.variables)).to_dict()
                for k, v in values.items()}}
        return result.feasible

    best = rho if feasible(rho) else None
    low, high = Fraction(0), rho
    for _ in range(BISECTION_STEPS if best is None else 0):
        middle = (low + high) / 2 if low > 0 else high / 4
        if feasible(middle):
            low, best = middle, middle
        else:
            high = middle
        if best is not None and high - low <= low / 50:
            break
    if best is None:
        return None
    return {"rho": sympy.sstr(sympy.Rational(best.numerator, best.denominator)), **found[best]}


def not_polynomial(nf: NormalForm, certificate: Certificate) -> str | None:
    """Why the S-procedure path does not apply (None: it does)."""
    kappa, V, region = certificate.kappa or {}, certificate.V or {}, certificate.region or {}
    if nf.multi_input or len(nf.problem.inputs) != 1 or nf.inversion.leftover:
        return "the bounded region of nonlinear systems is implemented for one input and an explicit inversion"
    if kappa.get("kind") not in POLYNOMIAL_KINDS:
        return f"kappa of kind {kappa.get('kind')!r}: the S-procedure needs one polynomial kappa"
    if V.get("kind") != "polynomial" or region.get("kind") not in ("global", "sublevel"):
        return f"V of kind {V.get('kind')!r}, region of kind {region.get('kind')!r}"
    if region.get("equalities") or [V["z_of_eta"].get(w) for w in V["variables"]] != [str(s) for s in nf.eta_symbols]:
        return "V is in recast coordinates (not eta itself): the slacks are not polynomials in them"
    return None


def polynomial_bounded_zero_dynamics(nf: NormalForm, certificate: Certificate) -> dict[str, Any]:
    """The ``zero_dynamics`` entry of the input_bounds section by SOS (module docstring)."""
    why = not_polynomial(nf, certificate)
    if why:
        return {"status": "not-attempted", "reason": why}
    eta = nf.eta_symbols
    kappa = kappa_polynomial(certificate.kappa, eta)
    slacks, why = boundary_slacks(nf, kappa)
    if why:
        return {"status": "not-attempted", "reason": why}
    V_data, region = certificate.V, certificate.region
    V = Polynomial.from_dict(V_data["polynomial"])
    inequalities = [Polynomial.from_dict(g) for g in region.get("constraints", [])]
    rho_region = Fraction(region["rho"]) if region["kind"] == "sublevel" else None
    records, rhos = [], [] if rho_region is None else [rho_region]
    for side, slack in slacks:
        s_w = in_proof_coordinates(slack, eta, V_data)
        proof = slack_on_region(s_w, V, rho_region or GLOBAL_START, inequalities, [])
        records.append({"side": side, "polynomial": s_w.to_dict(), **(proof or {"rho": "0"})})
        rhos.append(Fraction(records[-1]["rho"]))
    rho_b = min(rhos) if rhos else None
    rho_text = "oo" if rho_b is None else sympy.sstr(sympy.Rational(rho_b.numerator, rho_b.denominator))
    region_text = "oo" if rho_region is None else sympy.sstr(sympy.Rational(rho_region.numerator, rho_region.denominator))
    return {"status": "computed", "method": "sos-s-procedure", "slacks": records, "rho_region": region_text,
            "rho": rho_text, "reason": _reason(rho_b, rho_region)}


def _reason(rho: Fraction | None, rho_region: Fraction | None) -> str:
    if rho is None:
        return "kappa(eta) is achievable with u in U at every eta: the bound never restricts the zero dynamics"
    if rho == 0:
        return "no sublevel set of V was proved on which kappa(eta) is achievable with u in U"
    if rho == rho_region:
        return f"the bound does not shrink the certified region {{V <= {float(rho):.6g}}}"
    where = "all of eta" if rho_region is None else f"{{V <= {float(rho_region):.6g}}}"
    return f"the bound shrinks the certified region from {where} to {{V <= {float(rho):.6g}}} (S-procedure)"
