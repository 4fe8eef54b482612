"""kappa(eta) >= 0 where it has to be: on the certified region {V <= rho}, not on the whole domain.

The barrier constraint mu = kappa(eta) >= 0 is only needed along the trajectories the certificate
is about, and those stay in {V <= rho} (V decreases there). So a feedback that is negative far from
the equilibrium (the paper's cart-pole kappa = gamma^2 (cos theta_d - cos theta_max) outside its
saturation, or kappa = gamma^2 (theta_max - eta2)-style laws) is fine once

    kappa(w) - t(w) (rho - V(w)) - sum_i s_i(w) g_i(w) - sum_k l_k(w) e_k(w)   is SOS,

with t, s_i SOS and l_k free (the S-procedure: on {V <= rho} within the domain inequalities g_i >= 0
and the recast equalities e_k = 0, kappa >= the SOS part >= the Gram margin > 0). V, rho and the
polynomials are those of the Lyapunov certificate (certify.synthesis.lyapunov), so the region is the
one the decrease proof covers; when the program fails at the certified rho, a smaller rho is
bisected (the decrease proof still covers every smaller sublevel set of a domain-wide proof; a
region-of-attraction proof, whose identity contains rho, keeps its rho or fails).

The proof is stored under ``proof.kappa_nonnegative`` (the Gram data ``certify check`` re-verifies,
see certify.certificate.kappa_region).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from certify.sos import Polynomial, SOSProgram

GRAM_MARGIN = 1e-6
TIME_LIMIT = 30.0
BISECTION_STEPS = 14


def kappa_nonnegative_on_region(kappa: Polynomial, V: Polynomial, rho: float, inequalities: Sequence[Polynomial],
                                equalities: Sequence[Polynomial], *, shrink: bool, say, label: str) -> dict | None:
    """The largest rho' <= rho (rho' = rho when not ``shrink``) with kappa >= 0 on {V <= rho'}, and its proof.

    Returns the proof record {"rho", "polynomial", "sos", "multipliers", "statement"} or None.
    """
    names = V.variables
    prog, free = _program(kappa, V, inequalities, equalities, names)
    found: dict[float, dict] = {}

    def feasible(value: float) -> bool:
        prog.set_parameters(rho_kappa=value)
        result = prog.solve(time_limit=TIME_LIMIT)
        if result.feasible:
            found[value] = {"sos": result.certificate_data(),
                            "multipliers": {k: _numeric(result.value(p), names).to_dict() for k, p in free.items()}}
        return result.feasible

    if not np.isfinite(rho) or rho <= 0:
        return None
    best = rho if feasible(rho) else None
    if best is None and shrink:
        low, high = 0.0, rho
        for _ in range(BISECTION_STEPS):
            middle = (low + high) / 2 if low > 0 else high / 4
            if feasible(middle):
                low, best = middle, middle
            else:
                high = middle
            if best is not None and high - low <= 0.02 * low:
                break
    if best is None:
        say(f"{label}: kappa >= 0 could not be proved on any sublevel set V <= rho' <= {rho:.4g}")
        return None
    say(f"{label}: kappa >= 0 proved on V <= {best:.4g} (S-procedure)")
    return {"rho": float(best), "polynomial": kappa.to_dict(), **found[best],
            "statement": "kappa - t (rho - V) - sum s_i g_i - sum l_k e_k is SOS with t, s_i SOS: kappa >= 0 on "
                         "{V <= rho} within the domain inequalities and the recast equalities"}


def _program(kappa: Polynomial, V: Polynomial, inequalities, equalities, names):
    """The S-procedure program with rho as a parameter (re-used across the bisection)."""
    prog = SOSProgram(names, margin=GRAM_MARGIN, name="kappa >= 0 on the region")
    free = s_procedure(prog, kappa, V, prog.parameter("rho_kappa", 1.0), inequalities, equalities, "kappa",
                       "kappa_nonnegative")
    return prog, free


def s_procedure(prog: SOSProgram, p: Polynomial, V: Polynomial, rho, inequalities, equalities, prefix: str,
                name: str) -> dict[str, Polynomial]:
    """Adds ``p - t (rho - V) - sum s_i g_i - sum l_k e_k`` SOS to ``prog`` (p >= 0 on {V <= rho, g_i >= 0, e_k = 0}):
    t and s_i SOS, l_k free, every multiplier of the even degree that matches the highest term, named
    ``{prefix}_t``, ``{prefix}_s{i}``, ``{prefix}_l{k}`` (the names the certificates store). Returns the free l_k."""
    top = max([p.degree, V.degree] + [g.degree for g in inequalities] + [e.degree for e in equalities])
    top += top % 2
    t, _ = prog.sos_poly(max(top - V.degree, 0) // 2 * 2, name=f"{prefix}_t")
    expr = p - t * rho + t * V
    for i, g in enumerate(inequalities):
        s_i, _ = prog.sos_poly(max(top - g.degree, 0) // 2 * 2, name=f"{prefix}_s{i}")
        expr = expr - s_i * g
    free = {}
    for k, e in enumerate(equalities):
        free[f"{prefix}_l{k}"] = prog.free_poly(max(top - e.degree, 0), name=f"{prefix}_l{k}")
        expr = expr - free[f"{prefix}_l{k}"] * e
    prog.add_sos(expr, name=name)
    return free


def _numeric(value, names) -> Polynomial:
    return value if isinstance(value, Polynomial) else Polynomial.constant(float(value), names)


GLOBAL_START = 1e6
"""Where a global Lyapunov certificate's region starts when kappa >= 0 must be proved on a sublevel set."""


def kappa_on_region(found, say, label: str) -> dict | None:
    """kappa >= 0 on the region of a ``LyapunovCertificate`` whose ``extra[0]`` is kappa in w.

    A domain-wide decrease proof lets the region shrink (a global one becomes the sublevel set found);
    a region-of-attraction proof (``found.local``) keeps its rho.
    """
    rho = found.rho if np.isfinite(found.rho) else GLOBAL_START
    return kappa_nonnegative_on_region(found.extra[0], found.V, rho, found.inequalities, found.equalities,
                                       shrink=not found.local, say=say, label=label)
