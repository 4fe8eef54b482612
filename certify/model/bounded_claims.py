"""Claims about minimum phase under input bounds (the ``input_bounds`` section's minimum-phase entries).

``bounded-zero-dynamics``: on the zero-dynamics boundary phi = Gamma kappa(eta), some u in U gives
mu(x, u) = kappa(eta) exactly for every eta of an invariant sublevel set of V, so the zero-dynamics
claim holds there with the bounds (``input_bounds.zero_dynamics``, certify/synthesis/bounded_minphase.py,
re-proved by certify/certificate/bounded_minphase.py). Rendered from the numbers only.
"""

from __future__ import annotations

from fractions import Fraction


def _box_text(section: dict) -> str:
    return ", ".join(f"{u} in [{lo}, {hi}]" for u, (lo, hi) in (section.get("box") or {}).items())


def bounded_claims(section: dict | None) -> list[dict]:
    """The claims of the bounded minimum-phase entries of an ``input_bounds`` section, in print order."""
    entry = (section or {}).get("zero_dynamics") or {}
    if entry.get("status") != "computed" or entry.get("rho") in (None, "0"):
        return []
    box = _box_text(section)
    if entry["rho"] == "oo":
        where = "at every eta: the bounds never restrict the zero dynamics"
    else:
        rho = float(Fraction(entry["rho"]))
        region = "all of eta" if entry.get("rho_region") == "oo" else f"V <= {float(Fraction(entry['rho_region'])):.6g}"
        where = (f"for every eta with V <= {rho:.6g} (V centred at the equilibrium; certified without the bounds: "
                 f"{region}), a sublevel set the zero dynamics never leave, so they converge from there with u in U")
    statement = (f"Under the input bounds {box}, the zero-dynamics certificate's barrier input is achievable: on the "
                 f"boundary phi = Gamma kappa(eta) some admissible u gives mu = kappa(eta) exactly, {where}.")
    return [{"kind": "bounded-zero-dynamics", "statement": statement, "proof": ["input_bounds.zero_dynamics", "V",
             "kappa", "region"], "check": ["linear-ellipsoid"]}]
