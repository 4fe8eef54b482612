"""The full state under input bounds: where the min-phase law's input stays in U, and the admissible gammas.

The composite certificate W (certify.gamma.composite) proves that the whole CBF-constrained state,
under the law mu = kappa(eta), converges from {W <= rho} (Theorem 2's proof). With input bounds that
law is applied as it is only while its input u(x) lies in U. For a linear system with a constant
kappa and one input, u is affine in the loop's coordinates z = (w, e):

    u(z) = (kappa_gamma - a(x(z))) / b = u_0 + g(gamma)' z,

so on the ellipsoid {z' P z <= rho} it ranges over u_0 +- sqrt(rho g' P^-1 g), and

    rho_u(gamma) = min over the finite sides of U of (side - u_0)^2 / (g' P^-1 g)   (lo < u_0 < hi)

is the largest sublevel set of W on which the law never needs more than U. {W <= rho_u} is
invariant (W decreases), so from there the bounded closed loop is the unbounded one: the full
state stays bounded and converges with u in U. g grows with gamma (k ~ gamma^r, the phi transient
is faster), so the bounds cap gamma: a gamma is **admissible** when its W is certified and the
problem's x0 lies in {W <= rho_u(gamma)}. The W searched here is the composite program of
certify.gamma.composite with two more constraints that steer it towards that: W(z(x0)) <= 1 and
W - (g'z)^2 / (c u_margin)^2 SOS ({W <= 1} inside the input slab, c the distance of u_0 to U's
nearest side). The proof is not that SOS constraint but the exact computation above, redone by
certify check from W's exact P (certify/certificate/bounded_full_state.py), with u(z) and z(x0)
rebuilt from the problem in rational arithmetic.

The admissible set is reported over a grid of gammas (``GRID`` times the loop's gamma_ref): the
interval [gamma_lo, gamma_hi] of the claim is the smallest and largest admissible grid gamma, with
every grid gamma between them admissible. The claim over whole gamma intervals, between those grid
gammas and beyond the largest, is certify/gamma/bounded_interval.py's (one W = z'Pz per piece of
gamma, proved for every gamma of the piece by exact root counts; stored under ``continuum``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import sympy

from certify.analysis.normal_form import NormalForm
from certify.errors import CertifyError
from certify.gamma.bounded_interval import continuum
from certify.gamma.bounded_law import U_MARGIN, law_in_z
from certify.gamma.bounded_nonlinear import METHOD, nonlinear_step, not_supported
from certify.gamma.closed_loop import closed_loop
from certify.gamma.composite import CERTIFIED, build_program, solve_at
from certify.gamma.loop import ClosedLoop
from certify.gamma.search import _kappa_square, _zd_decay
from certify.model.certificate import Certificate
from certify.sos import Polynomial

GRID = (0.0625, 0.125, 0.25, 0.5, 1.0, 2.0, 4.0)
"""Grid of gammas (times gamma_ref, the problem's smallest gamma) at which admissibility is decided."""


def input_map(nf: NormalForm, loop: ClosedLoop, gamma: float) -> tuple[sympy.Expr, list[sympy.Expr], list | None]:
    """(u_0, g, z(x0)) exactly: the law's input u(z) = u_0 + g'z at gamma (linear system, constant kappa; law_in_z)
    and x0's coordinates (None: no x0)."""
    numerator, denominator, z, z0, _ = law_in_z(nf, loop, gamma)
    law = sympy.expand(numerator / denominator)
    u0, g = law.subs({v: 0 for v in z}), [sympy.diff(law, v) for v in z]
    return u0, g, z0


def slab_rho(box: tuple[sympy.Expr, sympy.Expr], u0: sympy.Expr, g: list, P: sympy.Matrix) -> sympy.Expr:
    """rho_u: the largest rho with u_0 + g'z in [lo, hi] on {z' P z <= rho} (0: u_0 outside; oo: g = 0)."""
    low, high = box
    if not (low < u0 < high):
        return sympy.Integer(0)
    G = sympy.Matrix(g)
    spread = (G.T * P.inv() * G)[0, 0]
    if spread == 0:
        return sympy.oo
    return min((side - u0) ** 2 for side in (low, high) if side.is_finite) / spread


def _not_attempted(nf: NormalForm, certificate: Certificate) -> str | None:
    kappa = certificate.kappa or {}
    if certificate.verdict != "certified" or not nf.problem.input_bounds:
        return "no zero-dynamics certificate or no input bounds"
    if not nf.problem.is_linear:
        return not_supported(nf, certificate)
    if nf.multi_input or kappa.get("kind") != "constant":
        return ("the bounded full-state region of a linear system is implemented for one input and a constant "
                f"kappa (here: {len(nf.problem.inputs)} input(s), kappa {kappa.get('kind')!r})")
    if nf.problem.x0 is None:
        return "the admissible gammas are decided for the problem's x0, and the problem has none"
    return None


def bounded_full_state(nf: NormalForm, certificate: Certificate) -> dict[str, Any]:
    """The ``full_state`` entry of the ``input_bounds`` section (module docstring)."""
    why = _not_attempted(nf, certificate)
    if why:
        return {"status": "not-attempted", "reason": why}
    try:
        loop = closed_loop(nf, certificate)
    except CertifyError as error:
        return {"status": "not-attempted", "reason": f"no closed loop: {error}"}
    if not nf.problem.is_linear:
        return _nonlinear_full_state(nf, loop, certificate)
    (u,) = nf.problem.inputs
    box = nf.problem.input_bounds[u]
    steps = [_step(nf, loop, certificate, box, loop.gamma_ref * factor) for factor in GRID]
    run, interval = _claimed_run(steps)
    reason = (f"admissible at every grid gamma in [{interval[0]:.4g}, {interval[1]:.4g}]" if interval else
              "no grid gamma is admissible: x0 is never inside a certified {W <= rho_u}")
    whole = continuum(nf, loop, box, steps, run, search=lambda s: _searched_P(nf, loop, certificate, box, s)) \
        if run else None
    if whole:
        reason += f"; admissible at every gamma in [{float(sympy.Rational(whole['interval'][0])):.4g}, " \
                  f"{float(sympy.Rational(whole['interval'][1])):.4g}] (exact, certify/gamma/bounded_interval.py)"
    return {"status": "computed", "method": "composite-input-slab", "grid": [loop.gamma_ref * f for f in GRID],
            "steps": steps, "gamma_interval": interval, "reason": reason} | ({"continuum": whole} if whole else {})


def _claimed_run(steps: list[dict]) -> tuple[list[int], list[float] | None]:
    """The longest run of admissible grid gammas and its interval; the other steps lose their proofs."""
    run = _longest_run([i for i, step in enumerate(steps) if step["outcome"] == "admissible"])
    for i, step in enumerate(steps):
        if i not in run:
            for key in ("composite", "rho_u", "W_x0", "input_proof"):
                step.pop(key, None)  # only the claimed gammas keep their proof
    return run, ([steps[run[0]]["gamma"], steps[run[-1]]["gamma"]] if run else None)


def _nonlinear_full_state(nf: NormalForm, loop: ClosedLoop, certificate: Certificate) -> dict[str, Any]:
    """A polynomial system's admissible grid gammas (certify/gamma/bounded_nonlinear.py; no continuum)."""
    why = not_supported(nf, certificate, loop)
    if why:
        return {"status": "not-attempted", "reason": why}
    steps = [nonlinear_step(nf, loop, certificate, loop.gamma_ref * factor) for factor in GRID]
    run, interval = _claimed_run(steps)
    reason = (f"admissible at every grid gamma in [{interval[0]:.4g}, {interval[1]:.4g}] (S-procedure on "
              "{W <= rho_u}; nothing is claimed between grid gammas)" if interval else
              "no grid gamma is admissible: " + _details(steps))
    return {"status": "computed", "method": METHOD, "grid": [loop.gamma_ref * f for f in GRID], "steps": steps,
            "gamma_interval": interval, "reason": reason}


def _details(steps: list[dict]) -> str:
    """The steps' details, once when every grid gamma failed for the same reason."""
    details = {step["detail"] for step in steps}
    if len(details) == 1:
        return f"at every grid gamma, {details.pop()}"
    return "; ".join(f"gamma = {step['gamma']:.4g}: {step['detail']}" for step in steps)


def _searched_P(nf: NormalForm, loop: ClosedLoop, certificate: Certificate, box, s) -> tuple[float, sympy.Matrix] | None:
    """(gamma, exact P) of the steered composite W searched at gamma = gamma_ref s (a candidate for a piece of
    the continuum, whose proof is certify/gamma/bounded_interval.py's, not this search's); None: none found."""
    gamma = float(s) * loop.gamma_ref
    step = _step(nf, loop, certificate, box, gamma)
    if "composite" not in step:
        return None
    return gamma, sympy.Matrix([[sympy.Rational(v) for v in row] for row in step["composite"]["P_exact"]])


def _longest_run(indices: list[int]) -> list[int]:
    """The longest run of consecutive indices (the first one on a tie)."""
    best: list[int] = []
    current: list[int] = []
    for i in indices:
        current = current + [i] if current and i == current[-1] + 1 else [i]
        if len(current) > len(best):
            best = current
    return best


def _step(nf: NormalForm, loop: ClosedLoop, certificate: Certificate, box, gamma: float) -> dict[str, Any]:
    """One grid gamma: search W with the steering constraints, then decide admissibility exactly."""
    u0, g, z0 = input_map(nf, loop, gamma)
    if not (box[0] < u0 < box[1]):
        return {"gamma": gamma, "outcome": "not admissible", "detail": f"the equilibrium input u_0 = {u0} is not "
                "inside U"}
    cp = build_program(loop, x0=True, global_=False)
    names = loop.variables
    z = Polynomial.variables_of(names)
    gz = sum((float(gi) * zi for gi, zi in zip(g, z)), Polynomial.zero(names))
    c = float(min(abs(side - u0) for side in box if side.is_finite)) * U_MARGIN
    cp.prog.add_sos(cp.W - (1.0 / c**2) * (gz * gz), basis=np.eye(len(names), dtype=np.int64), name="input slab")
    result = solve_at(cp, gamma, zd_decay=_zd_decay(certificate, loop), x0=np.array(nf.problem.x0, dtype=float),
                      check=False)
    if result.outcome != CERTIFIED or not result.certificate.get("P_exact"):
        return {"gamma": gamma, "outcome": "no certificate", "detail": result.detail}
    data = result.certificate
    P = sympy.Matrix([[sympy.Rational(v) for v in row] for row in data["P_exact"]])
    rho_u = slab_rho(box, u0, g, P)
    Z0 = sympy.Matrix(z0)
    W_x0 = (Z0.T * P * Z0)[0, 0]
    outcome = "admissible" if W_x0 <= rho_u else "not admissible"
    composite = data | {"eta_e": loop.eta_e.tolist(), "ratios": list(loop.ratios), "gamma_ref": loop.gamma_ref,
                        "kappa_power": loop.kappa_power, "kappa_kind": loop.kappa_kind, "mu_e": loop.mu_e,
                        "K": None, "kappa_square": _kappa_square(certificate)}
    return {"gamma": gamma, "outcome": outcome, "rho_u": sympy.sstr(rho_u), "W_x0": sympy.sstr(W_x0),
            "detail": f"W(z(x0)) = {float(W_x0):.6g} {'<=' if outcome == 'admissible' else '>'} rho_u = "
                      f"{float(rho_u):.6g}", "composite": composite}


def with_bounded_full_state(nf: NormalForm, certificate: Certificate) -> Certificate:
    """The certificate with ``input_bounds.full_state`` filled in (unchanged without input bounds)."""
    if certificate.input_bounds is None:
        return certificate
    return certificate.with_(input_bounds={**certificate.input_bounds,
                                           "full_state": bounded_full_state(nf, certificate)})
