"""The two-part verdict line: what is proved about the CBF, and what was seen of the user's filter.

The two questions a user asks are kept apart (DESIGN.md, "Verdicts and claims"):

1. "Is this CBF minimum phase, and with which kappa and gamma?" -- answered from the certificate's
   claims only (certify.model.claims), which ``certify check`` re-proves:
   ``CBF minimum phase: certified (positive feedback; full state bounded at gamma = 3.536, from a region)``.
2. "Is *my* filter, with my reference and my gamma, safe for the whole state?" -- answered from the
   validation run of the declared filter from x0, labelled as simulation evidence, plus the certified
   alternative when the claims give one:
   ``your filter (reference + CBF filter, gamma = 5): NOT bounded from x0 in simulation: ...``.

A claim at one gamma is stated at that gamma ("at gamma = 3.536"), never as a range, since no proof
in the file covers the gammas between.
"""

from __future__ import annotations

from typing import Any

from certify.model.claims import derive_claims, full_state_claim

_CONDITION_WORDS = {"fixed-input": "fixed input", "positive-feedback": "positive feedback",
                    "closed-loop": "closed loop"}


_REFUTATION_WORDS = {"global": "global sense: no kappa >= 0 makes every internal state converge",
                     "local": "every equilibrium unstable", "unbounded": "every zero-dynamics solution unbounded",
                     "asymptotic": "no asymptotically stable equilibrium",
                     "unbounded-or-no-equilibrium": "no equilibrium for any mu >= 0"}
"""The refutation claim's sense (certify.model.claims.SENSES) in a few words."""


def _g(value: float) -> str:
    return f"{value:.4g}"


def _claims(data: dict[str, Any]) -> list[dict]:
    claims = data.get("claims")
    return derive_claims(data) if claims is None else claims


def full_state_scope(claim: dict | None) -> str:
    """The full-state claim's gammas and region in a few words ("" without one)."""
    if claim is None:
        return ""
    region = (claim.get("region") or {}).get("kind")
    where = "from every state" if region == "global" else "from a region of x"
    if claim["gamma"]["kind"] == "every":
        return f"full state bounded for every gamma > 0, {where}"
    return f"full state bounded at gamma = {', '.join(_g(v) for v in claim['gamma']['values'])}, {where}"


def cbf_part(data: dict[str, Any]) -> str:
    """Part 1: "CBF minimum phase: <verdict> (<condition>; <full-state scope>)", from the claims."""
    claims = _claims(data)
    verdict = data.get("verdict", "inconclusive")
    if verdict == "certified" and not claims:
        verdict = "no claim (certify check fails on this file)"
    condition = _CONDITION_WORDS.get(data.get("condition") or "", data.get("condition") or "")
    details = [condition] if condition else []
    if data.get("verdict") == "certified" and claims:
        scope = full_state_scope(full_state_claim(claims))
        zd = next((c for c in claims if c.get("kind") == "zero-dynamics"), None)
        zd_region = (zd or {}).get("region", {}).get("kind")
        details.append(scope or ("zero dynamics only, " + ("globally" if zd_region == "global" else "on a region")
                                 + "; no full-state claim"))
    refutation = next((c for c in claims if c.get("kind") == "not-minimum-phase"), None)
    if data.get("verdict") == "refuted" and refutation is not None:
        details.append(_REFUTATION_WORDS.get(refutation.get("sense"), f"{refutation.get('sense')} sense"))
    return f"CBF minimum phase: {verdict}" + (f" ({'; '.join(details)})" if details else "")


def x0_in_full_state_region(data: dict[str, Any]) -> bool | None:
    """Whether x0 lies in the full-state claim's region (as pipeline.run.x0_in_region, from the data alone)."""
    claim = full_state_claim(_claims(data))
    if claim is None:
        return None
    if claim["region"].get("kind") == "global" and claim["gamma"]["kind"] == "every":
        return True
    return (data.get("gamma") or {}).get("x0_in_region")


def _your_filter(run: dict[str, Any]) -> str:
    controller = run.get("controller", "filter")
    kind = {"filter": "reference + CBF filter", "plain": "reference + plain CBF filter",
            "clf-cbf-qp": "CLF-CBF-QP", "designed": "certify's designed CBF-QP"}.get(controller, controller)
    gamma = run.get("gamma_min", min(run.get("gamma") or [float("nan")]))
    return f"your filter ({kind}, gamma = {_g(float(gamma))})"


def filter_part(data: dict[str, Any]) -> dict[str, Any]:
    """Part 2 as data: {verdict, reason, evidence, text} for the declared filter run from x0.

    ``verdict`` is "bounded in simulation", "NOT bounded in simulation", "UNSAFE in simulation" or
    "not simulated"; ``evidence`` is "simulation" (never a proof); ``reason`` says what was seen and,
    when the filter was not bounded, what the certificate offers instead.
    """
    run = (data.get("validation") or {}).get("filter_from_x0")
    if not run:
        return {"verdict": "not simulated", "reason": "no simulation from x0 (no [simulation] x0, or validation off)",
                "evidence": None, "text": "your filter: not simulated (no x0, or validation off)"}
    who = _your_filter(run)
    safe = run.get("safe", (run.get("min_h") or 0) >= -1e-6)
    bounded = bool(run.get("bounded"))
    min_h = _g(run.get("min_h") or 0)
    h_seen = "h stayed >= 0" if safe else \
        f"h went below 0 (min h = {min_h}, the input held over each dt = {_g(float(run.get('dt') or 0))})"
    state_seen = ("the whole state stayed bounded" + (" (converged)" if run.get("converged") else "")) if bounded \
        else f"the state did not stay bounded ({run.get('bounded_reason', '')})"
    seen = f"from x0 {h_seen} and {state_seen}"
    verdict = ("bounded in simulation" if bounded else "NOT bounded in simulation") if safe else \
        "UNSAFE in simulation"
    reason = seen if bounded else f"{seen}; {certified_alternative(data)}"
    short = {"bounded in simulation": "bounded from x0 in simulation",
             "NOT bounded in simulation": f"NOT bounded from x0 in simulation ({run.get('bounded_reason', '')})",
             "UNSAFE in simulation": f"UNSAFE from x0 in simulation (min h = {min_h} with the input held over each "
                                     f"dt; the state {'stayed' if bounded else 'did NOT stay'} bounded)"}[verdict]
    text = f"{who}: {short}" + ("" if bounded else f": {certified_alternative(data)}")
    return {"verdict": verdict, "reason": reason, "evidence": "simulation", "text": text}


def certified_alternative(data: dict[str, Any]) -> str:
    """What the claims offer instead of the user's filter: the min-phase law at the certified gammas, if any."""
    claim = full_state_claim(_claims(data))
    if claim is None:
        return "no certified alternative (no full-state claim)"
    if data.get("input_bounds"):  # the full-state claim ignores the bounds: only the bounded claim offers one
        bounded = next((c for c in _claims(data) if c.get("kind") == "bounded-full-state"), None)
        if bounded is None:
            return "no certified alternative under the input bounds (the full-state claim ignores them)"
        low, high = bounded["gamma_interval"]
        return (f"under the input bounds the minimum-phase law mu = kappa(eta) is certified bounded from x0 with "
                f"u in U at the grid gammas from {_g(low)} to {_g(high)} (bounded-full-state claim)")
    every = claim["gamma"]["kind"] == "every"
    if every and (data.get("kappa") or {}).get("kind") == "constant" and data.get("mu_e") is not None:
        law = f"mu = mu_e = {_g(float(data['mu_e']))}"  # the global linear cascade: the same mu_e at every gamma
    else:  # kappa is scaled with gamma (kappa.gamma_scaling): the claim states the law at its gamma
        law = "mu = kappa(eta), as the full-state claim states it"
    gammas = "any gamma > 0" if claim["gamma"]["kind"] == "every" else \
        "gamma = " + ", ".join(_g(v) for v in claim["gamma"]["values"])
    inside = x0_in_full_state_region(data)
    if inside:
        return (f"use the minimum-phase filter {law}, at {gammas} (certified bounded from x0; "
                "certify simulate --certificate runs it)")
    if inside is False:
        return (f"the certified minimum-phase filter ({law}, at {gammas}) is bounded only from its "
                "region, which does not contain x0")
    return f"the certified minimum-phase filter is {law}, at {gammas}"


def verdict_lines(data: dict[str, Any]) -> tuple[str, str]:
    """(part 1, part 2) as printed by ``certify run`` and at the top of every report."""
    return cbf_part(data), filter_part(data)["text"]
