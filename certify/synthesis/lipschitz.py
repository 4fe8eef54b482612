"""l_phi: how strongly the internal dynamics q(eta, phi) depend on phi (Theorem 2's Lipschitz constant)."""

from __future__ import annotations

import numpy as np
import sympy

from certify.analysis.normal_form import NormalForm


def lipschitz_phi(nf: NormalForm, eta_e, bounds, mu_e: float, samples: int = 4000) -> dict:
    """l_phi: max ||dq/dphi|| over the eta domain and 0 <= phi <= 2 Gamma max(mu_e, 1), by sampling + ipopt.

    Returned with the method and the sampled maximum; it is an estimate of a Lipschitz constant
    (no proof), which is all Theorem 2's test uses. Needs q in closed form in (eta, phi).
    """
    if nf.inversion.leftover:
        return {"l_phi": None, "l_phi_method": "not computed: q depends on states tied to phi by manifold equations"}
    jacobian = sympy.Matrix(nf.internal).jacobian(nf.phi_symbols)
    variables = list(nf.eta_symbols) + list(nf.phi_symbols)
    function = sympy.lambdify(variables, jacobian, modules="numpy")
    rng = np.random.default_rng(53)
    eta_e = np.asarray(eta_e, dtype=float)
    lows = np.array([bounds.get(s, (c - 3.0, c + 3.0))[0] for s, c in zip(nf.eta_symbols, eta_e)], dtype=float)
    highs = np.array([bounds.get(s, (c - 3.0, c + 3.0))[1] for s, c in zip(nf.eta_symbols, eta_e)], dtype=float)
    phi_high = 2.0 * np.array([float(g) for g in nf.cascade.Gamma]) * max(mu_e, 1.0)
    points = np.column_stack([rng.uniform(lows, highs, size=(samples, len(lows))),
                              rng.uniform(0, phi_high, size=(samples, len(phi_high)))])
    with np.errstate(all="ignore"):
        norms = [np.linalg.norm(np.array(function(*p), dtype=float), 2) for p in points]
    finite = [v for v in norms if np.isfinite(v)]
    return {"l_phi": float(max(finite)) if finite else None,
            "l_phi_method": f"sampled maximum of the spectral norm of dq/dphi over {samples} points of the eta domain "
                            f"x [0, 2 Gamma max(mu_e, 1)] (an estimate, not a bound)",
            "l_phi_depends_on_gamma": not nf.internal_sees_only_h}
