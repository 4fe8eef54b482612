"""Claims about minimum phase under input bounds (the ``input_bounds`` section's minimum-phase entries).

``bounded-zero-dynamics``: on the zero-dynamics boundary phi = Gamma kappa(eta), some u in U gives
mu(x, u) = kappa(eta) exactly for every eta of an invariant sublevel set of V, so the zero-dynamics
claim holds there with the bounds (``input_bounds.zero_dynamics``, certify/synthesis/bounded_minphase.py,
re-proved by certify/certificate/bounded_minphase.py).

``bounded-full-state``: at each grid gamma of an interval [gamma_min, gamma_max] the composite W is
certified and x0 lies in the sublevel set of W on which the min-phase law's input stays in U, so the
full state stays bounded from x0 with u in U (``input_bounds.full_state``, certify/gamma/bounded.py,
re-proved by certify/certificate/bounded_full_state.py); with a ``continuum`` record also at every gamma
of a whole interval (certify/gamma/bounded_interval.py). For a polynomial system (method
composite-input-sprocedure, certify/gamma/bounded_nonlinear.py, re-proved by
certify/certificate/bounded_nonlinear.py) the sublevel set is proved by S-procedures. Rendered from the
numbers only.
"""

from __future__ import annotations

from fractions import Fraction

METHOD = "composite-input-sprocedure"
"""The polynomial systems' full-state method (certify/gamma/bounded_nonlinear.py; the model layer names it, it
does not import the gamma stage)."""


def input_set_text(section: dict) -> str:
    """U as the section stores it: the box per input, then the polytope's rows a'u <= b (e.g. "u1 + 2*u2 <= 3")."""
    parts = [f"{u} in [{lo}, {hi}]" for u, (lo, hi) in (section.get("box") or {}).items()]
    polytope = section.get("polytope") or {}
    for row, side in zip(polytope.get("A") or [], polytope.get("b") or []):
        terms = [(a, u) for a, u in zip(row, polytope.get("inputs") or []) if a != "0"]
        text = " + ".join(u if a == "1" else f"-{u}" if a == "-1" else f"{a}*{u}" for a, u in terms)
        parts.append(text.replace("+ -", "- ") + f" <= {side}")
    return ", ".join(parts)


def bounded_claims(section: dict | None, boxed: bool = False) -> list[dict]:
    """The claims of the bounded minimum-phase entries of an ``input_bounds`` section, in print order (``boxed``:
    the equilibrium is a Krawczyk box, so each W is centred at its loop's true rest point z*)."""
    return _zero_dynamics_claims(section) + _full_state_claims(section, boxed)


def _full_state_claims(section: dict | None, boxed: bool = False) -> list[dict]:
    """bounded-full-state: the grid gammas at which the min-phase law from x0 needs only inputs in U."""
    entry = (section or {}).get("full_state") or {}
    interval = entry.get("gamma_interval")
    if entry.get("status") != "computed" or not interval:
        return []
    gammas = [step["gamma"] for step in entry.get("steps") or [] if interval[0] <= step["gamma"] <= interval[1]]
    grid = entry.get("grid") or []
    low = f"{interval[0]:.4g}" + (" (the grid's smallest)" if grid and interval[0] == grid[0] else "")
    statement = (f"Under the input bounds {input_set_text(section)}, the whole state of the CBF-constrained system stays "
                 "bounded and converges from x0 under the barrier input mu = kappa(eta) with every input in U, at "
                 f"each of the gammas {', '.join(f'{g:.4g}' for g in gammas)} (the smallest gamma, times the "
                 f"problem's profile; admissible from {low} to gamma_max = {interval[1]:.4g} on the grid): there the "
                 "composite W is certified and x0 lies in {W <= rho_u}, " + (
                     "W(z - z*) centred at the closed loop's one rest point z* in a Krawczyk box about z = 0 "
                     "(proved for every z* in the box), " if boxed else "") + (
                     "a sublevel set of W that the state never leaves and on which that law's input stays in U (one "
                     "S-procedure per side of U, and per side of the domain box where the composite's decrease is "
                     "proved on that box; each proved in exact arithmetic)." if entry.get("method") == METHOD else
                     "the largest sublevel set of W on which that law's input stays in U (exact)."))
    whole = entry.get("continuum")
    if whole:
        low_c, high_c = (float(Fraction(v)) for v in whole["interval"])
        statement += (f" The same holds at every gamma in [{low_c:.4g}, {high_c:.4g}], not only at grid gammas: on each "
                      f"of {len(whole['pieces'])} piece(s) of that interval one W = z'Pz (its exact P stored) "
                      "decreases and contains x0 inside its input slab for every gamma of the piece (exact root "
                      "counts in gamma). Nothing is claimed at other gammas.")
    else:
        statement += " Nothing is claimed between the grid gammas, nor at the grid gammas outside that range."
    return [{"kind": "bounded-full-state", "statement": statement, "gamma_interval": list(interval),
             "proof": ["input_bounds.full_state"], "check": [entry.get("method") or "composite-input-slab"]}]


def _zero_dynamics_claims(section: dict | None) -> list[dict]:
    """bounded-zero-dynamics: the invariant sublevel set of V on which kappa is achievable with u in U."""
    entry = (section or {}).get("zero_dynamics") or {}
    if entry.get("status") != "computed" or entry.get("rho") in (None, "0"):
        return []
    box = input_set_text(section)
    if entry["rho"] == "oo":
        where = "at every eta: the bounds never restrict the zero dynamics"
    else:
        rho = float(Fraction(entry["rho"]))
        region = "all of eta" if entry.get("rho_region") == "oo" else f"V <= {float(Fraction(entry['rho_region'])):.6g}"
        inside = " inside the polynomial constraints the proof states" if entry.get("method") == "sos-s-procedure" else ""
        where = (f"for every eta with V <= {rho:.6g}{inside} (V centred at the equilibrium; certified without the "
                 f"bounds: {region}), a sublevel set the zero dynamics never leave, so they converge from there with "
                 "u in U")
    statement = (f"Under the input bounds {box}, the zero-dynamics certificate's barrier input is achievable: on the "
                 f"boundary phi = Gamma kappa(eta) some admissible u gives mu = kappa(eta) exactly, {where}.")
    return [{"kind": "bounded-zero-dynamics", "statement": statement, "proof": ["input_bounds.zero_dynamics", "V",
             "kappa", "region"], "check": [entry.get("method")]}]
