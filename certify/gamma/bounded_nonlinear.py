"""The full state under input bounds for polynomial systems: S-procedures on a sublevel set of the composite W.

The composite W = z'Pz of the nonlinear gamma stage (certify.gamma.composite) proves that the whole
CBF-constrained state converges under the law mu = kappa(eta) from a sublevel set of W (Theorem 2's
proof; z = (w, e) the loop's coordinates, eq. error-dynamics). With input bounds that law is applied as
it is only while its input

    u(z) = N(z) / b(z),   N = kappa_gamma(eta) - a(x(z)),  b = L_g L_f^(r-1) h (x(z))

(mu = a(x) + b(x) u; certify.gamma.bounded.law_in_z) lies in U = [lo, hi]. For a polynomial loop N and b are
polynomials in z; b > 0 is made the orientation (b and N negated when b(0) < 0). Then, on {W <= rho_u},

* u in U: the slacks hi b - N >= 0 and N - lo b >= 0 (each finite side of U), and, when b is not a number,
  b - b(0)/2 >= 0 (the denominator proved positive: u is the rational N / b there);
* invariance: for the outer-ellipsoid composite (a polynomial kappa, target x0) W decreases on
  {z'Mz <= 1}, which contains {W <= 1}, so rho_u <= 1 is required; for the box composite (a constant kappa,
  the decrease proved on the domain box) the slacks x_j(z) - lo_j >= 0 and hi_j - x_j(z) >= 0 of every
  domain bound put {W <= rho_u} inside the box, where W decreases;

each slack s proved by the S-procedure s - t (rho_u - W) SOS, t SOS (certify.synthesis.region_kappa's
s_procedure, all slacks in one program with rho_u a parameter). Then {W <= rho_u} is invariant and the law's
input stays in U on it: from there the bounded and the unbounded closed loops coincide, so the full state
stays bounded and converges with u in U. A gamma is **admissible** when its composite is certified and
W(z0) <= rho_u (z0 = z(x0), exact). rho_u is the largest of a short bisection between W(z0) and the
invariance bound (1, or the composite's box sublevel rho); the proof is the stored SOS data, re-proved in
rational arithmetic by certify check (certify/certificate/bounded_nonlinear.py) with the slacks rebuilt from
the problem by this module's ``law_slacks``. The composite searched at each grid gamma is the gamma stage's
program plus W(z0) <= 1 and, steering only (not part of the proof), W - (l'z)^2 / c^2 SOS for the linear part
l'z of the input and of every bounded state (c the distance of the equilibrium's value to the nearest side).
"""

from __future__ import annotations

from fractions import Fraction
from typing import Any

import numpy as np
import sympy

from certify.analysis.normal_form import NormalForm
from certify.errors import CertifyError
from certify.gamma.bounded_law import U_MARGIN, law_in_z
from certify.gamma.composite import CERTIFIED, build_program, solve_at
from certify.gamma.loop import ClosedLoop
from certify.gamma.search import _kappa_square, _zd_decay
from certify.model.bounded_claims import METHOD
from certify.model.certificate import Certificate
from certify.sos import Polynomial, SOSProgram
from certify.synthesis.bounded_polynomial import kappa_polynomial
from certify.synthesis.region_kappa import s_procedure

GRAM_MARGIN = 1e-7
TIME_LIMIT = 30.0
RHO_STEPS = 6
"""Bisection steps of rho_u between W(z0) and the invariance bound."""
KINDS = ("constant", "polynomial", "user")


def not_supported(nf: NormalForm, certificate: Certificate, loop: ClosedLoop | None = None) -> str | None:
    """Why the nonlinear bounded full state is not attempted (None: it is)."""
    kappa = certificate.kappa or {}
    if nf.multi_input or len(nf.problem.inputs) != 1:
        return "the bounded full state is implemented for one input (here several: the filter's policy decides u)"
    if kappa.get("kind") not in KINDS:
        return (f"kappa of kind {kappa.get('kind')!r}: the law's input is one polynomial (or rational) in z only for a "
                "constant or polynomial kappa (a saturation max(0, .) has two pieces)")
    if nf.problem.x0 is None:
        return "the admissible gammas are decided for the problem's x0, and the problem has none"
    if loop is not None and loop.is_recast:
        return ("the composite of this loop is in recast (sin, cos) coordinates: the law's input is not a polynomial "
                "in them")
    return None


def kappa_of_eta(nf: NormalForm, kappa: dict) -> sympy.Expr | None:
    """kappa(eta) at the problem's gamma, exact (None: the loop's constant mu_e)."""
    return None if kappa.get("kind") == "constant" else kappa_polynomial(kappa, nf.eta_symbols)


def law_slacks(nf: NormalForm, loop: ClosedLoop, kappa: dict, gamma: float):
    """([(side, slack(z))], z symbols, z0) exactly (module docstring); raises CertifyError when not polynomial."""
    (u,) = nf.problem.inputs
    numerator, b, z, z0, x = law_in_z(nf, loop, gamma, kappa_of_eta(nf, kappa))
    origin = {v: 0 for v in z}
    b0 = b.subs(origin)
    if b0 == 0:
        raise CertifyError("L_g L_f^(r-1) h vanishes at the equilibrium: the law's input is unbounded there")
    if b0 < 0:
        numerator, b = -numerator, -b
    lo, hi = nf.problem.input_bounds[u]
    slacks = [] if b.is_number else [("denominator", sympy.expand(b - abs(b0) / 2))]
    slacks += [("upper", sympy.expand(hi * b - numerator))] if hi.is_finite else []
    slacks += [("lower", sympy.expand(numerator - lo * b))] if lo.is_finite else []
    if loop.box and not loop.polynomial:  # the box composite: {W <= rho_u} inside the domain box
        for state, (low, high) in nf.problem.bounds.items():
            xz = sympy.expand(x[state])
            slacks += [(f"{state} >= {sympy.sstr(low)}", xz - low)] if low.is_finite else []
            slacks += [(f"{state} <= {sympy.sstr(high)}", high - xz)] if high.is_finite else []
    for side, slack in slacks:
        if slack.free_symbols - set(z) or not slack.is_polynomial(*z):
            raise CertifyError(f"the slack {side} = {sympy.sstr(slack)} is not a polynomial in z = "
                               f"({', '.join(loop.variables)})")
    return slacks, z, z0


def invariance_cap(loop: ClosedLoop, composite: dict) -> Fraction | None:
    """The largest rho_u with {W <= rho_u} invariant by the composite itself: 1 for the outer-ellipsoid program
    (polynomial kappa), None for the box composite (its invariance comes from the box slacks)."""
    return Fraction(1) if loop.polynomial else None


def _steering(cp, loop: ClosedLoop, slacks, z, z0) -> None:
    """W - (l'z)^2 / c^2 SOS per slack with a linear part (module docstring; steering only, no part of the proof)."""
    names = loop.variables
    variables = Polynomial.variables_of(names)
    for side, slack in slacks:
        value = float(slack.subs({v: 0 for v in z}))
        gradient = [float(sympy.diff(slack, v).subs({v2: 0 for v2 in z})) for v in z]
        if value <= 0 or not any(gradient):
            continue
        lz = sum((g * v for g, v in zip(gradient, variables)), Polynomial.zero(names))
        c = value * U_MARGIN
        cp.prog.add_sos(cp.W - (1.0 / c**2) * (lz * lz), basis=np.eye(len(names), dtype=np.int64),
                        name=f"steer {side}")


def _W(P: sympy.Matrix, names) -> Polynomial:
    z = Polynomial.variables_of(names)
    n = len(names)
    return sum((float(P[i, j]) * z[i] * z[j] for i in range(n) for j in range(n)), Polynomial.zero(names))


def sublevel_proof(slacks, z, names, P: sympy.Matrix, low: Fraction, high: Fraction | None) -> tuple[Fraction, dict] | None:
    """(rho_u, its proof record) with every slack >= 0 on {W <= rho_u}: high if provable, else the best of a
    bisection from low (W(z0), rounded up); None when even low fails."""
    W = _W(P, names)
    prog = SOSProgram(names, margin=GRAM_MARGIN, name="law's input in U on {W <= rho_u}")
    rho = prog.parameter("rho_u", 1.0)
    polynomials = {side: Polynomial.from_sympy(slack, z) for side, slack in slacks}
    for index, (side, _) in enumerate(slacks):
        s_procedure(prog, polynomials[side], W, rho, [], [], f"slack{index}", f"slack{index}")
    found: dict[Fraction, dict] = {}

    def feasible(value: Fraction) -> bool:
        prog.set_parameters(rho_u=float(value))
        result = prog.solve(time_limit=TIME_LIMIT)
        if result.feasible:
            found[value] = {"sos": result.certificate_data()}
        return result.feasible

    if high is not None and high >= low and feasible(high):
        best = high
    elif feasible(low):
        best, top = low, high if high is not None else 4 * low
        for _ in range(RHO_STEPS):
            middle = Fraction(float((best + top) / 2))
            if feasible(middle):
                best = middle
            else:
                top = middle
    else:
        return None
    record = {"slacks": [{"side": side, "identity": f"slack{i}", "multiplier": f"slack{i}_t",
                          "polynomial": polynomials[side].to_dict()} for i, (side, _) in enumerate(slacks)]}
    return best, record | found[best]


def _float_above(value: sympy.Rational) -> Fraction:
    """The float just above value (1e-9 relative room), as the exact Fraction it is (>= value): the rho the
    program is solved at is then exactly the rho the proof states."""
    exact = Fraction(int(value.p), int(value.q))
    out = Fraction(float(exact * (1 + Fraction(1, 10**9))))
    while out < exact:
        out = Fraction(float(np.nextafter(float(out), np.inf)))
    return out


def nonlinear_step(nf: NormalForm, loop: ClosedLoop, certificate: Certificate, gamma: float) -> dict[str, Any]:
    """One grid gamma: the steered composite, then rho_u by the S-procedures and W(z0) <= rho_u exactly."""
    try:
        slacks, z, z0 = law_slacks(nf, loop, certificate.kappa, gamma)
    except CertifyError as error:
        return {"gamma": gamma, "outcome": "not admissible", "detail": str(error)}
    bad = [side for side, slack in slacks if slack.subs({v: 0 for v in z}) <= 0]
    if bad:
        return {"gamma": gamma, "outcome": "not admissible", "detail": f"the slack(s) {bad} are <= 0 at the "
                "equilibrium (its input is not inside U, or it is on the domain's edge)"}
    outside = [side for side, slack in slacks if slack.subs(dict(zip(z, z0))) <= 0]
    if outside:
        return {"gamma": gamma, "outcome": "not admissible", "detail": f"at x0 the slack(s) {outside} are <= 0 (x0 "
                "needs an input outside U, or lies on or beyond the edge of the domain box on which the composite's "
                "decrease is proved), so no sublevel set of W containing x0 keeps them > 0"}
    cp = build_program(loop, x0=True, global_=False)
    _steering(cp, loop, slacks, z, z0)
    result = solve_at(cp, gamma, zd_decay=_zd_decay(certificate, loop), x0=np.array(nf.problem.x0, dtype=float))
    if result.outcome != CERTIFIED or not result.certificate.get("P_exact"):
        return {"gamma": gamma, "outcome": "no certificate", "detail": result.detail}
    data = result.certificate
    P = sympy.Matrix([[sympy.Rational(v) for v in row] for row in data["P_exact"]])
    Z0 = sympy.Matrix(z0)
    W_x0 = (Z0.T * P * Z0)[0, 0]
    cap = invariance_cap(loop, data)
    low = _float_above(W_x0)
    if cap is not None and low > cap:
        return {"gamma": gamma, "outcome": "not admissible", "detail": f"W(z0) = {float(W_x0):.6g} > {float(cap):g}"}
    proof = sublevel_proof(slacks, z, loop.variables, P, low, cap)
    if proof is None:
        return {"gamma": gamma, "outcome": "not admissible", "detail": f"no proof that the law's input stays in U (and "
                f"the state in the domain) on {{W <= W(z0) = {float(W_x0):.6g}}}"}
    rho_u, record = proof
    composite = data | {"eta_e": loop.eta_e.tolist(), "ratios": list(loop.ratios), "gamma_ref": loop.gamma_ref,
                        "kappa_power": loop.kappa_power, "kappa_kind": loop.kappa_kind, "mu_e": loop.mu_e,
                        "K": None, "kappa_square": _kappa_square(certificate)}
    rho_text = sympy.sstr(sympy.Rational(rho_u.numerator, rho_u.denominator))
    return {"gamma": gamma, "outcome": "admissible", "rho_u": rho_text, "W_x0": sympy.sstr(W_x0),
            "detail": f"W(z(x0)) = {float(W_x0):.6g} <= rho_u = {float(rho_u):.6g} (S-procedure: "
                      f"{', '.join(side for side, _ in slacks)} >= 0 on {{W <= rho_u}})",
            "composite": composite, "input_proof": record}
