"""Full-state boundedness of a designed multi-input closed loop whose x -> (phi, eta) is not one-to-one.

The cart-pole with force and torque (problems/cartpole-mimo) has h = h(theta) (cos(theta) - 1/2) and
relative degree 2; certify's designed equality (certify.synthesis.mimo_policy) makes eta' = A_des eta
exactly, whatever u the filter picks. Under the min-phase law mu = kappa = mu_e = 0 the closed loop is
the cascade

    phi' = A_gamma phi          (phi_1 = h, phi_2 = L_f h + gamma_1 h)
    eta' = A_des eta            (gamma-independent, Hurwitz, V = eta'P eta decreasing)

but theta and thetadot are not functions of (phi, eta): h fixes theta only up to its branch and
L_f h = h'(theta) thetadot loses thetadot where h'(theta) = 0 (theta = 0, the singular set, where the
barrier row and the equality row of the QP are dependent). The composite W of certify/gamma/composite.py
needs x(phi, eta), so this module states what does hold, by a cascade argument:

1. A_gamma = [[-g1, 1], [0, -g2]] is Metzler, so for every g1, g2 > 0 the box
   B(H) = {0 <= phi_1 <= H, 0 <= phi_2 <= g1 H} is forward invariant (A_gamma (H, g1 H) = (0, -g1 g2 H) <= 0
   on the upper faces; phi_i' >= 0 on the lower faces).
2. An arc [lo, hi] of theta with h > H at one end and h < 0 at the other: while phi stays in B(H),
   h(theta(t)) is in [0, H], so the continuous theta(t) never reaches an end and stays in the arc.
3. On the arc |dh/dtheta| >= delta > 0 and det(M)^2 >= delta_J > 0 (M the 2x2 matrix of the barrier row and
   the equality row in u), both proved by an interval subdivision (certify.analysis.interval_cover). So the
   closed-loop input u(x) is a smooth function there (the loop is well posed, locally Lipschitz) and
   |thetadot| = |phi_2 - g1 phi_1| / |h'(theta)| <= g1 H / delta.
4. eta' = A_des eta with the zero-dynamics certificate's V: V(eta(t)) <= V(eta(0)).

So from every x with theta in the arc and phi(x) in B(H) the solution exists for all t >= 0, stays in a
compact set (theta in the arc, |thetadot| <= g1 H / delta, V(eta) <= V(eta(0))) and converges (phi -> 0, so
h -> 0 and thetadot -> 0; eta -> 0), for EVERY gamma_1, gamma_2 > 0. The region depends on gamma only
through phi_2 = L_f h + g1 h; x0 lies in it for every gamma exactly when L_f h(x0) = 0 and 0 <= h(x0) <= H.

``designed_cascade(nf, certificate)`` finds H, the arc, delta, delta_J and the two subdivision proofs;
certify.certificate.designed_cascade re-proves all of it from the problem text.
"""

from __future__ import annotations

import math

import numpy as np
import sympy

from certify.analysis.interval_cover import search
from certify.analysis.interval_eval import enclosure, number
from certify.analysis.normal_form import NormalForm
from certify.errors import CertifyError
from certify.model.certificate import Certificate

SCAN_STEP = 1e-3
"""Step (rad) of the scan for the arc's ends."""
SLACK = 0.9
"""delta and delta_J are this fraction of the sampled minimum (room for the interval proof)."""


def angle_structure(nf: NormalForm) -> tuple[sympy.Symbol, sympy.Symbol, sympy.Expr]:
    """(theta, thetadot, dh/dtheta) when h depends on one state theta with theta' = thetadot (no input), and the
    other states are the internal coordinates eta themselves; else CertifyError saying what differs."""
    problem = nf.problem
    states = list(problem.states)
    free = [s for s in states if s in problem.h.free_symbols]
    if len(free) != 1:
        raise CertifyError("h depends on more than one state")
    theta = free[0]
    i = states.index(theta)
    rate = problem.f[i]
    if rate not in states or any(sympy.simplify(problem.g[i, j]) != 0 for j in range(len(problem.inputs))):
        raise CertifyError(f"{theta}' is not a state with no input (theta' = thetadot)")
    if sorted(map(str, nf.eta)) != sorted(str(s) for s in states if s not in (theta, rate)):
        raise CertifyError("the internal coordinates are not the states other than the angle and its rate")
    slope = sympy.diff(problem.h, theta)
    if sympy.simplify(nf.xi[0] - problem.h) != 0 or sympy.simplify(nf.xi[1] - slope * rate) != 0:
        raise CertifyError("xi is not (h, h'(theta) thetadot)")
    return theta, rate, slope


def input_matrix(nf: NormalForm) -> sympy.Matrix:
    """M: the barrier row L_g L_f h and the designed equalities' rows in u (the QP's equality system)."""
    from certify.synthesis.mimo_policy import design_policy

    design = design_policy(nf)
    if isinstance(design, str):
        raise CertifyError(f"the designed policy does not apply: {design}")
    rows = [list(nf.LgLf)] + [[sympy.diff(E, u) for u in nf.inputs] for E in design.equalities]
    return sympy.Matrix(rows)


def invariant_box_gap(H: sympy.Rational) -> list[sympy.Expr]:
    """A_gamma (H, g1 H) + B mu_e with mu_e = 0 over symbolic g1, g2 > 0: both entries must be <= 0 (step 1)."""
    from certify.analysis.normal_form import cascade

    g1, g2 = sympy.symbols("gamma_1 gamma_2", positive=True)
    c = cascade([g1, g2])
    return [sympy.simplify(v) for v in c.A_gamma * sympy.Matrix([H, g1 * H])]


def _rational_below(x: float, digits: int = 6) -> sympy.Rational:
    scale = 10**digits
    return sympy.Rational(math.floor(x * scale), scale)


def _scan_end(h, theta0: float, direction: float, stop) -> float | None:
    """The first scanned theta from theta0 in ``direction`` at which stop(h(theta)) holds (within pi)."""
    for k in range(1, int(math.pi / SCAN_STEP) + 1):
        t = theta0 + direction * k * SCAN_STEP
        if stop(float(h(t))):
            return t
    return None


def _cover(expr: sympy.Expr, theta: sympy.Symbol, arc) -> str:
    proof = search(expr, [], [theta], [arc])
    if proof is None:
        raise CertifyError(f"no interval proof of {sympy.sstr(expr)} >= 0 on the arc")
    return proof


def designed_cascade(nf: NormalForm, certificate: Certificate) -> dict:
    """The ``gamma.cascade`` section (module docstring), or CertifyError with the reason it does not apply.

    Long because it is one construction whose steps share theta, h, the arc and x0: preconditions, the level
    H, the arc's ends, the two interval proofs and x0's membership, in the order the docstring proves them.
    """
    kappa = certificate.kappa or {}
    if certificate.method != "lmi-designed-policy" or kappa.get("kind") != "constant":
        raise CertifyError("the cascade bound is for certify's designed policy with a constant kappa")
    if float(certificate.mu_e or 0.0) != 0.0:
        raise CertifyError("the cascade bound is implemented for mu_e = 0 only")
    if nf.relative_degree != 2:
        raise CertifyError("the cascade bound is implemented for relative degree 2 only")
    problem = nf.problem
    if problem.x0 is None:
        raise CertifyError("the cascade bound needs an x0 to choose its level H")
    theta, rate, slope = angle_structure(nf)
    states = list(problem.states)
    x0 = [sympy.Rational(float(v)) for v in problem.x0]
    at_x0 = dict(zip(states, x0))
    h_num = sympy.lambdify(theta, problem.h, "math")
    slope_num = sympy.lambdify(theta, slope, "math")
    theta0 = float(at_x0[theta])
    h0, s0 = float(h_num(theta0)), float(slope_num(theta0))
    if not (h0 >= 0 and abs(s0) > 1e-9):
        raise CertifyError("x0 is not in the safe set with dh/dtheta != 0")
    up = -1.0 if s0 < 0 else 1.0  # the direction in which h increases
    peak = theta0
    while abs(peak - theta0) < math.pi and slope_num(peak + up * SCAN_STEP) * up > 0:
        peak += up * SCAN_STEP
    h_peak = float(h_num(peak))
    if h_peak <= h0:
        raise CertifyError("h has no larger value beyond x0's angle")
    H = sympy.Rational(h0 + (h_peak - h0) / 2).limit_denominator(10**4)
    high = _scan_end(h_num, theta0, up, lambda v: v > float(H) + 1e-6)
    low = _scan_end(h_num, theta0, -up, lambda v: v < -1e-6)
    if high is None or low is None:
        raise CertifyError("no arc of theta with h > H at one end and h < 0 at the other")
    ends = sorted([sympy.Rational(high).limit_denominator(10**5), sympy.Rational(low).limit_denominator(10**5)])
    arc = (ends[0], ends[1])
    grid = np.linspace(float(arc[0]), float(arc[1]), 4001)
    M = input_matrix(nf)
    det2 = sympy.simplify(M.det() ** 2)
    if det2.free_symbols - {theta}:
        raise CertifyError("the barrier and equality rows' determinant depends on more than the angle")
    det2_num = sympy.lambdify(theta, det2, "numpy")
    delta = _rational_below(SLACK * float(np.min(np.abs([slope_num(t) for t in grid]))), 4)
    delta_J = _rational_below(SLACK * float(np.min(det2_num(grid))), 6)
    if delta <= 0 or delta_J <= 0:
        raise CertifyError("dh/dtheta or the rows' determinant vanishes on the arc")
    section = {"method": "designed-cascade", "angle": str(theta), "rate": str(rate), "H": str(H),
               "arc": [str(arc[0]), str(arc[1])],
               "slope": {"expression": sympy.sstr(slope), "delta": str(delta),
                         "proof": _cover(slope**2 - delta**2, theta, arc)},
               "joint": {"expression": sympy.sstr(det2), "delta": str(delta_J),
                         "proof": _cover(det2 - delta_J, theta, arc)},
               "rate_bound": str(H / delta)}
    check_ends(problem.h, theta, H, arc)
    return section


def check_ends(h: sympy.Expr, theta: sympy.Symbol, H: sympy.Rational, arc) -> None:
    """h > H at one end of the arc and h < 0 at the other, proved by interval enclosures (step 2)."""
    f = enclosure(h, [theta])
    values = [f(number(end)) for end in arc]
    if not ((values[0].a > number(H).b and values[1].b < 0) or (values[1].a > number(H).b and values[0].b < 0)):
        raise CertifyError("the arc's ends do not have h > H and h < 0")


def x0_in_box(nf: NormalForm, section: dict, x) -> bool:
    """Whether x lies in the region for EVERY gamma: theta in the arc, 0 <= h <= H, L_f h = 0 exactly
    (then 0 <= L_f h + g1 h <= g1 H for every g1 > 0), decided with exact rationals and interval enclosures."""
    problem = nf.problem
    states = list(problem.states)
    values = {s: sympy.Rational(float(v)) for s, v in zip(states, x)}
    theta = next(s for s in states if str(s) == section["angle"])
    rate = next(s for s in states if str(s) == section["rate"])
    lo, hi = (sympy.Rational(v) for v in section["arc"])
    H = sympy.Rational(section["H"])
    if not (lo < values[theta] < hi):
        return False
    h0 = enclosure(problem.h, [theta])(number(values[theta]))
    return bool(h0.a >= 0 and h0.b <= number(H).a and values[rate] == 0)


def cascade_region(section: dict) -> dict:
    """The ``gamma.region`` of a cascade bound: its kind and a description in words (prose)."""
    theta, rate = section["angle"], section["rate"]
    return {"kind": "cascade-box",
            "description": (f"{{x : {theta} in ({section['arc'][0]}, {section['arc'][1]}), 0 <= h <= {section['H']}, "
                            f"0 <= L_f h + gamma_1 h <= gamma_1 {section['H']}}} (any internal state), for every "
                            f"gamma_1, gamma_2 > 0; on it |{rate}| <= {float(sympy.Rational(section['rate_bound'])):.4g} gamma_1 "
                            "for all t")}
