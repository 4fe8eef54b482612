"""What a certificate claims, derived from the proofs it holds (and only from them).

A claim is a small record: what is claimed (the zero dynamics converge from a region; the full
state stays bounded from a region of x at some gammas; the CBF is not minimum phase, in a stated
sense), the key paths of the proof objects it rests on, and the names of the re-checks that prove
it. ``derive_claims`` is a pure function of the certificate's data: the pipeline stores its output
in ``Certificate.claims``, every sentence the tool prints about the system is rendered from it, and
``certify check`` derives the claims again from the proofs in the file and refuses a file whose
stored claims, verdict or condition say more than its proofs support.

The levels are kept apart (DESIGN.md, "Verdicts and claims"):

* ``zero-dynamics``: the CBF zero dynamics converge under a nonnegative barrier input (Defs. 3,
  4, 6) from a region of eta; proved by the zero-dynamics certificate (LMI or SOS).
* ``full-state``: the whole CBF-constrained state stays bounded under the min-phase law
  mu = kappa(eta), from a region of x, at stated gammas. Only two proofs support it: a global
  linear cascade (A_eta Hurwitz with a global quadratic V and phi' = A_gamma (phi - Gamma mu_e):
  every gamma > 0, Theorem 1's argument, which is global and does not transfer to a regional V),
  or a composite certificate W of the full closed loop (Theorem 2's proof) at the one gamma whose
  W the file stores.
* ``not-minimum-phase``: a refutation proof (a left eigenvector of A_eta, or no equilibrium).
"""

from __future__ import annotations

from typing import Any

CLAIM_KINDS = ("zero-dynamics", "full-state", "not-minimum-phase")

CLAIMS_BY_METHOD = {
    "lmi-fixed-input": ("certified", ("fixed-input", "closed-loop")),
    "lmi-saturated-feedback": ("certified", ("positive-feedback", "closed-loop")),
    "sos-fixed-input": ("certified", ("fixed-input",)),
    "sos-positive-feedback": ("certified", ("positive-feedback",)),
    "eigenvector-refutation": ("refuted", ("fixed-input", "positive-feedback", "closed-loop")),
    "structure": ("refuted", ("fixed-input", "positive-feedback", "closed-loop")),
}
"""method -> (the only verdict its proof can support, the conditions it can be about)."""


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    return str(value)


def _region_text(region: dict | None, what: str) -> str:
    region = region or {}
    if region.get("kind") == "global":
        return f"from every {what}"
    if region.get("kind") == "sublevel":
        return f"from every {what} in the certified region {region.get('description', '')}".rstrip()
    return f"from no stated {what} (no region)"


def _policy(data: dict) -> str:
    policy = (data.get("zero_dynamics") or {}).get("policy")
    return f" under the policy '{policy}'" if policy and policy != "single input" else ""


def _zero_dynamics_claim(data: dict) -> dict:
    condition, kappa = data.get("condition"), data.get("kappa") or {}
    region = data.get("region") or {}
    eta_e, mu_e = data.get("eta_e"), data.get("mu_e")
    if kappa.get("kind") == "constant":
        law = f"the constant barrier input mu = mu_e = {_fmt(mu_e)}"
        definition = "Def. 3, fixed virtual input" if condition != "closed-loop" else "Def. 6, closed loop"
    else:
        law = f"the nonnegative feedback mu = kappa(eta) = {kappa.get('expression')}" + (
            " (at the problem's gamma)" if "gamma" in str(kappa.get("expression")) else "")
        definition = "Def. 4, positive feedback" if condition != "closed-loop" else "Def. 6, closed loop"
    statement = (f"The CBF zero dynamics{_policy(data)} converge to eta_e = {_fmt(eta_e)} under {law} "
                 f"{_region_text(region, 'internal state')} ({definition}).")
    return {"kind": "zero-dynamics", "condition": condition, "statement": statement,
            "region": {k: region.get(k) for k in ("kind", "rho") if k in region},
            "proof": ["zero_dynamics", "V", "kappa", "proof", "region"], "check": [data.get("method")]}


def _linear_global(data: dict) -> bool:
    return (data.get("method") == "lmi-fixed-input" and (data.get("zero_dynamics") or {}).get("kind") == "linear"
            and (data.get("region") or {}).get("kind") == "global")


def _full_state_claims(data: dict) -> list[dict]:
    if _linear_global(data):
        statement = ("The whole state of the CBF-constrained system stays bounded under the barrier input "
                     f"mu = mu_e = {_fmt(data.get('mu_e'))}{_policy(data)}, for every gamma > 0 and from every "
                     "initial state (Theorem 1: the linear cascade of phi' = A_gamma (phi - Gamma "
                     "mu_e) and the Hurwitz zero dynamics is globally exponentially stable).")
        return [{"kind": "full-state", "condition": data.get("condition"), "statement": statement,
                 "region": {"kind": "global"}, "gamma": {"kind": "every", "min": 0.0},
                 "proof": ["zero_dynamics", "V"], "check": ["lmi-fixed-input", "linear-cascade"]}]
    gamma = data.get("gamma") or {}
    composite = gamma.get("composite")
    if not composite:
        return []
    region = gamma.get("region") or {}
    at = float(composite["gamma"])
    law = _law_at(data.get("kappa") or {}, composite, at)
    statement = (f"The whole state of the CBF-constrained system stays bounded under the min-phase law {law}"
                 f"{_policy(data)} at gamma = {at:.5g} (gamma_i = c_i gamma, c = {_fmt(composite.get('ratios'))}), "
                 f"{_region_text(region, 'initial state')} (composite certificate W of the full closed loop, "
                 "Theorem 2's proof; other gammas are not covered by this claim).")
    return [{"kind": "full-state", "condition": data.get("condition"), "statement": statement,
             "region": {k: region.get(k) for k in ("kind", "rho") if k in region},
             "gamma": {"kind": "at", "values": [at]}, "proof": ["gamma.composite"], "check": ["composite"]}]


def _law_at(kappa: dict, composite: dict, gamma: float) -> str:
    """The barrier input the composite certificate is about, at its gamma (kappa follows gamma as s^power)."""
    power, gamma_ref = int(composite.get("kappa_power") or 0), float(composite.get("gamma_ref") or gamma)
    s = gamma / gamma_ref
    expression = kappa.get("expression")
    if kappa.get("kind") == "constant":
        mu_e = float(kappa.get("mu_e", 0.0))
        return (f"mu = mu_e (gamma/{gamma_ref:g})^{power} = {mu_e * s**power:.6g}" if power else f"mu = mu_e = {mu_e:.6g}")
    if expression and "gamma" in expression:
        return f"mu = kappa(eta) = {expression} (gamma = {gamma:.5g})"
    if power:
        return f"mu = (gamma/{gamma_ref:g})^{power} kappa(eta) = {s**power:.6g} ({expression})"
    return f"mu = kappa(eta) = {expression}"


def _refutation_claim(data: dict) -> dict:
    method, proof = data.get("method"), data.get("proof") or {}
    if method == "eigenvector-refutation":
        eig = proof.get("eigenvalue") or [None, 0.0]
        lam = eig[0] if isinstance(eig, list) else eig
        v = proof.get("left_eigenvector")
        vb = proof.get("v_b")
        if lam is not None and lam > 0:
            sense = "global"
            consequence = (f"v'eta grows without bound (d/dt v'eta >= {_fmt(lam)} v'eta + v'd for every mu >= 0) from "
                           "every internal state with v'eta large enough, whatever the filter does")
        else:
            sense = "exponential"
            consequence = ("v'eta cannot decay exponentially under any mu >= 0 (d/dt v'eta >= v'd along the zero "
                           "dynamics), so no filter makes the internal state converge exponentially")
        statement = (f"Not minimum phase ({sense} sense): A_eta has the real eigenvalue {_fmt(lam)} >= 0 with left "
                     f"eigenvector v = {_fmt(v)} and v'b = {_fmt(vb)} >= 0, so {consequence}.")
        return {"kind": "not-minimum-phase", "condition": data.get("condition"), "statement": statement,
                "sense": sense, "proof": ["zero_dynamics", "proof"], "check": ["eigenvector-refutation"]}
    statement = ("Not minimum phase: the CBF zero dynamics have no equilibrium for any mu >= 0, so the internal "
                 "state cannot converge under any filter that keeps the barrier constraint.")
    return {"kind": "not-minimum-phase", "condition": data.get("condition"), "statement": statement,
            "sense": "global", "proof": ["zero_dynamics", "proof"], "check": ["structure"]}


def derive_claims(data: dict) -> list[dict]:
    """The claims the proofs in a certificate (its JSON data) support, in the order they are printed.

    The verdict and method must agree (``CLAIMS_BY_METHOD``): a certificate whose verdict its
    method's proof cannot support claims nothing, and ``certify check`` fails on it.
    """
    verdict, method = data.get("verdict"), (data.get("method") or "")
    supported = CLAIMS_BY_METHOD.get(method)
    if supported is None or supported[0] != verdict or data.get("condition") not in supported[1]:
        return []
    if verdict == "refuted":
        return [_refutation_claim(data)]
    return [_zero_dynamics_claim(data), *_full_state_claims(data)]


def full_state_claim(claims: list[dict]) -> dict | None:
    """The full-state claim of a claims list, if there is one."""
    return next((c for c in claims if c.get("kind") == "full-state"), None)
