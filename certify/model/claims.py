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
* ``filter-feasibility``: under the problem's input bounds U, the CBF condition mu(x, u) >= 0 is
  satisfiable by some u in U at every state of the safe set within the domain box (an exact
  bound), or is not at a stated witness state (refuted). It is about the filter's barrier
  constraint at the problem's gamma, not about minimum phase (``input_bounds`` section).
"""

from __future__ import annotations

from fractions import Fraction

from typing import Any

from certify.model.bounded_claims import bounded_claims, input_set_text
from certify.model.readable import kappa_text, readable_polynomial

CLAIM_KINDS = ("zero-dynamics", "full-state", "not-minimum-phase", "filter-feasibility", "bounded-zero-dynamics",
               "bounded-full-state")

CLAIMS_BY_METHOD = {
    "lmi-fixed-input": ("certified", ("fixed-input", "closed-loop")),
    "lmi-saturated-feedback": ("certified", ("positive-feedback", "closed-loop")),
    "lmi-designed-policy": ("certified", ("closed-loop",)),
    "sos-fixed-input": ("certified", ("fixed-input",)),
    "sector-fixed-input": ("certified", ("fixed-input",)),
    "sos-positive-feedback": ("certified", ("positive-feedback",)),
    "sos-saturated-feedback": ("certified", ("positive-feedback",)),
    "eigenvector-refutation": ("refuted", ("fixed-input", "positive-feedback", "closed-loop")),
    "structure": ("refuted", ("fixed-input", "positive-feedback", "closed-loop")),
    "comparison-refutation": ("refuted", ("fixed-input", "positive-feedback", "closed-loop")),
    "unstable-equilibria-refutation": ("refuted", ("fixed-input", "positive-feedback", "closed-loop")),
}
"""method -> (the only verdict its proof can support, the conditions it can be about)."""


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    return str(value)


def _region_text(region: dict | None, what: str, set_text: str) -> str:
    """The region in words, from its numbers only (never from a stored description)."""
    region = region or {}
    if region.get("kind") == "global":
        return f"from every {what}"
    if region.get("kind") == "sublevel":
        rho = region.get("rho")
        bounded = " (inside the polynomial constraints the proof states)" if region.get("constraints") else ""
        return f"from every {what} in {set_text.format(rho=_fmt(float(rho)) if rho is not None else '?')}{bounded}"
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
        law = f"the nonnegative feedback mu = kappa(eta) {kappa_text(kappa.get('expression'))}" + (
            " (at the problem's gamma)" if "gamma" in str(kappa.get("expression")) else "")
        definition = "Def. 4, positive feedback" if condition != "closed-loop" else "Def. 6, closed loop"
    target = f"eta_e = {_fmt(eta_e)}"
    boxed = ((data.get("proof") or {}).get("equilibrium") or {}).get("kind") == "enclosure"
    if boxed:  # irrational: certify.certificate.robust_equilibrium proves V about the true one, over the box
        record = data["proof"]["equilibrium"]
        radius = float(Fraction(str(record["enclosure"]["radius"])))
        of = "the closed loop q(., kappa(.))" if record.get("closed_loop") else "q(., mu_e)"
        target = (f"the equilibrium e* ~ {_fmt(eta_e)} (the one zero of {of} in the proved box of radius "
                  f"{radius:.1e} about eta_e; V centred at e*)")
    statement = (f"The CBF zero dynamics{_policy(data)} converge to {target} under {law} "
                 f"{_region_text(region, 'internal state', '{{V(eta) <= {rho}}} (V of this certificate)')} ({definition}).")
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
    if gamma.get("cascade") and data.get("method") == "lmi-designed-policy":
        return [_cascade_claim(data, gamma["cascade"])]
    composite = gamma.get("composite")
    if not composite:
        return []
    region = gamma.get("region") or {}
    at = float(composite["gamma"])
    law = _law_at(data.get("kappa") or {}, composite, at)
    boxed = ((data.get("proof") or {}).get("equilibrium") or {}).get("kind") == "enclosure"
    # certify.certificate.robust_composite proves W about the loop's true rest point (recast or not)
    sublevel = "{{x : W(z(x) - z*) <= {rho}}} (W of the composite certificate, centred at the closed loop's one rest " \
        "point z* in a Krawczyk box about z = 0" + (
            "; z's angles measured from 2 atan(t), t the 64-bit rational nearest tan(eta_e / 2), where sin and cos "
            "are rational" if composite.get("recast") else "") + ")" if boxed else \
        "{{x : W(z(x)) <= {rho}}} (W of the composite certificate)"
    statement = (f"The whole state of the CBF-constrained system stays bounded under the min-phase law {law}"
                 f"{_policy(data)} at gamma = {at:.5g} (gamma_i = c_i gamma, c = {_fmt(composite.get('ratios'))}), "
                 f"{_region_text(region, 'initial state', sublevel)} "
                 "(the composite certificate of the full closed loop, "
                 "Theorem 2's proof; other gammas are not covered by this claim).")
    return [{"kind": "full-state", "condition": data.get("condition"), "statement": statement,
             "region": {k: region.get(k) for k in ("kind", "rho") if k in region},
             "gamma": {"kind": "at", "values": [at]}, "proof": ["gamma.composite"], "check": ["composite"]}]


def _cascade_claim(data: dict, cascade: dict) -> dict:
    """The designed cascade's bound (certify.gamma.cascade_bound): every gamma > 0, from a region of x."""
    theta, rate, H = cascade.get("angle"), cascade.get("rate"), cascade.get("H")
    arc = cascade.get("arc") or ["?", "?"]
    bound = float(sympy_free_ratio(cascade.get("rate_bound")))
    statement = (f"The whole state of the CBF-constrained system stays bounded under the barrier input mu = mu_e = "
                 f"{_fmt(data.get('mu_e'))}{_policy(data)}, for every gamma = (gamma_1, gamma_2) with gamma_1, "
                 f"gamma_2 > 0, from every initial state with {theta} in ({arc[0]}, {arc[1]}), 0 <= h <= {H} and "
                 f"0 <= L_f h + gamma_1 h <= gamma_1 {H} (any internal state): phi' = A_gamma phi keeps phi in the box "
                 f"0 <= phi <= ({H}, gamma_1 {H}), so {theta} stays in that arc, where the barrier and equality rows "
                 f"are independent, |{rate}| <= {bound:.4g} gamma_1 for all t, and eta' = A_des eta converges whatever "
                 "gamma is (a cascade argument; x -> (phi, eta) is not one-to-one, so no composite W is used).")
    return {"kind": "full-state", "condition": data.get("condition"), "statement": statement,
            "region": {"kind": "cascade-box"}, "gamma": {"kind": "every", "min": 0.0},
            "proof": ["gamma.cascade", "zero_dynamics.design", "V"], "check": ["designed-cascade"]}


def sympy_free_ratio(text: str | None) -> float:
    """A stored rational "p/q" as a float (claims are rendered without sympy)."""
    if not text:
        return float("nan")
    num, _, den = str(text).partition("/")
    return int(num) / int(den or 1)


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
    shown, rounded = readable_polynomial(expression)
    if power and rounded:
        return f"mu = (gamma/{gamma_ref:g})^{power} kappa(eta) = {s**power:.6g} kappa(eta), kappa(eta) {kappa_text(expression)}"
    if power:
        return f"mu = (gamma/{gamma_ref:g})^{power} kappa(eta) = {s**power:.6g} ({expression})"
    return f"mu = kappa(eta) {kappa_text(expression)}"


REFUTATION_TOLERANCE = 1e-9

SENSES = {
    "global": "no kappa >= 0 makes every internal state converge (the global condition fails; convergence near an "
              "equilibrium with mu_e > 0 is not excluded)",
    "local": "every equilibrium is unstable whatever the filter does: the condition fails locally as well as globally",
    "unbounded": "every solution of the zero dynamics is unbounded, whatever the filter does",
    "asymptotic": "no equilibrium is asymptotically stable (hence none exponentially), locally or globally; "
                  "boundedness is not refuted by this argument",
}


def refutation_sense(lam: complex, vb: float, vd: float) -> str | None:
    """The sense in which a left eigenvector v (v'A = lam v') with v'b >= 0 refutes, from lam, v'b, v'd.

    Real lam > 0: v'b > 0 refutes the global condition (v'eta grows from large values), v'b = 0 makes
    every equilibrium unstable. lam = 0: d/dt v'eta = v'b mu + v'd, so v'b = 0 with v'd != 0, or v'b > 0
    with v'd > 0, drifts without bound; v'd = 0 leaves no asymptotically stable equilibrium; v'b > 0
    with v'd < 0 refutes nothing (mu_e = -v'd / v'b balances it): None. A mode off the real axis that mu
    cannot reach (v'b = 0): unstable equilibria for Re lam > 0, no asymptotic stability on the axis.
    """
    tol = REFUTATION_TOLERANCE
    reachable = vb > tol
    if abs(lam.imag) > tol:
        if reachable:
            return None
        return "local" if lam.real > tol else "asymptotic"
    if lam.real > tol:
        return "global" if reachable else "local"
    if lam.real < -tol:
        return None
    if not reachable:
        return "unbounded" if abs(vd) > tol else "asymptotic"
    if vd > tol:
        return "unbounded"
    return "asymptotic" if vd >= -tol else None


def _refutation_claim(data: dict) -> dict | None:
    method, proof = data.get("method"), data.get("proof") or {}
    if method == "eigenvector-refutation":
        eig = proof.get("eigenvalue") or [0.0, 0.0]
        lam = complex(*eig) if isinstance(eig, list) else complex(eig)
        vb, vd = float(proof.get("v_b") or 0.0), float(proof.get("v_d") or 0.0)
        sense = refutation_sense(lam, vb, vd)
        if sense is None:
            return None
        statement = (f"Not minimum phase ({sense} sense): A_eta has the eigenvalue {_fmt(lam.real)}"
                     + (f" {lam.imag:+.4g}i" if abs(lam.imag) > REFUTATION_TOLERANCE else "")
                     + f" with left eigenvector v = {_fmt(proof.get('left_eigenvector'))}, v'b = {_fmt(vb)} and "
                     f"v'd = {_fmt(vd)}; along the zero dynamics d/dt v'eta = {_fmt(lam.real)} v'eta + v'b mu + v'd, "
                     f"so {SENSES[sense]}, whatever the filter does.")
        return {"kind": "not-minimum-phase", "condition": data.get("condition"), "statement": statement,
                "sense": sense, "proof": ["zero_dynamics", "proof"], "check": ["eigenvector-refutation"]}
    if method == "comparison-refutation":
        return _comparison_claim(data, proof)
    if method == "unstable-equilibria-refutation":
        count = len(proof.get("equilibria") or [])
        statement = (f"Not minimum phase (local sense): the CBF zero dynamics do not depend on mu and each of their "
                     f"{count} equilibria has a Jacobian eigenvalue with positive real part, so {SENSES['local']}.")
        return {"kind": "not-minimum-phase", "condition": data.get("condition"), "statement": statement,
                "sense": "local", "proof": ["zero_dynamics", "proof"], "check": ["unstable-equilibria-refutation"]}
    statement = ("Not minimum phase: the CBF zero dynamics have no equilibrium for any mu >= 0, so the internal "
                 "state cannot converge under any filter that keeps the barrier constraint.")
    return {"kind": "not-minimum-phase", "condition": data.get("condition"), "statement": statement,
            "sense": "unbounded-or-no-equilibrium", "proof": ["zero_dynamics", "proof"], "check": ["structure"]}


def _comparison_claim(data: dict, proof: dict) -> dict:
    """y = sigma eta_i with y' >= c0 + c2 y^2 for every state and mu >= 0 (certify.synthesis.refutation_nonlinear)."""
    eta = (data.get("zero_dynamics") or {}).get("eta") or []
    index = int(proof.get("index") or 0)
    y = ("-" if int(proof.get("sign") or 1) < 0 else "") + (eta[index] if index < len(eta) else "?")
    if proof.get("kind") == "no-equilibrium":
        sense = "unbounded"
        statement = (f"Not minimum phase ({sense} sense): d/dt ({y}) >= {_fmt(float(proof.get('c0') or 0.0))} > 0 along "
                     f"the zero dynamics for every state and every mu >= 0, so {SENSES[sense]} (no equilibrium exists).")
    else:
        sense = "global"
        statement = (f"Not minimum phase ({sense} sense): y = {y} satisfies y' >= {_fmt(float(proof.get('c2') or 0.0))} "
                     "y^2 along the zero dynamics for every state and every mu >= 0, so every solution with y(0) > 0 "
                     f"escapes in finite time: {SENSES[sense].split(' (')[0]}, whatever the filter does.")
    return {"kind": "not-minimum-phase", "condition": data.get("condition"), "statement": statement,
            "sense": sense, "proof": ["zero_dynamics", "proof"], "check": ["comparison-refutation"]}


def derive_claims(data: dict) -> list[dict]:
    """The claims the proofs in a certificate (its JSON data) support, in the order they are printed:
    those about minimum phase, then those about minimum phase under input bounds and the filter-feasibility
    claim, if the problem has input bounds."""
    claims = _minimum_phase_claims(data)
    if data.get("input_bounds"):
        for claim in claims:
            claim["statement"] += (" This claim ignores the input bounds: the barrier input it uses may need inputs "
                                   "outside them.")
    boxed = ((data.get("proof") or {}).get("equilibrium") or {}).get("kind") == "enclosure"
    return claims + bounded_claims(data.get("input_bounds"), boxed) + _feasibility_claims(data.get("input_bounds"))


def _feasibility_claims(section: dict | None) -> list[dict]:
    """The filter-feasibility claim of an ``input_bounds`` section (certify/synthesis/filter_feasibility.py)."""
    if not section or section.get("verdict") not in ("certified", "refuted"):
        return []
    box = input_set_text(section)
    domain = ", ".join(f"{x} in [{lo}, {hi}]" for x, (lo, hi) in (section.get("domain") or {}).items())
    where = f"the safe set {{h >= 0}} within the domain ({domain})" if domain else "the safe set {h >= 0}"
    if section.get("set") == "cascade":
        where = ("the cascade's safe set S_phi = {phi_1 >= 0, .., phi_r >= 0} (phi_1 = h; the set the filter never "
                 f"leaves while it is feasible) within the domain ({domain})")
    at = f"at gamma = [{', '.join(section.get('gamma') or [])}]"
    if section["verdict"] == "certified" and section.get("method") == "interval-cover":
        statement = (f"Under the input bounds {box}, some admissible u meets the CBF condition mu(x, u) >= 0 at "
                     f"every state of {where}, {at}: mu_max(x) >= 0 on each of the {section.get('leaves')} cells of "
                     "an interval subdivision that covers that set (outward-rounded interval arithmetic), so a CBF "
                     "filter's QP with U (the barrier constraint and u in U only) never becomes infeasible "
                     "on that set.")
        proof, check = ["input_bounds.proof", "input_bounds.variables"], ["interval-cover"]
    elif section["verdict"] == "certified":
        statement = (f"Under the input bounds {box}, some admissible u meets the CBF condition mu(x, u) >= 0 at "
                     f"every state of {where}, {at}: mu_max(x) >= {section.get('lower_bound')} there (exact linear "
                     f"bound, multipliers y = ({', '.join(section.get('multipliers') or [])}) of phi_1 .. phi_r), "
                     "so a CBF filter's QP with U (the barrier constraint and u in U only) never becomes "
                     "infeasible on that set.")
        proof = ["input_bounds.multipliers", "input_bounds.lower_bound"] + (
            ["input_bounds.input_point"] if "input_point" in section else [])
        check = ["linear-lagrangian"]
    else:
        statement = (f"Under the input bounds {box}, the CBF condition cannot be met everywhere: at the state x = "
                     f"({', '.join(section.get('witness') or [])}) of {where}, every admissible u gives "
                     f"mu(x, u) <= {section.get('mu_max_at_witness')} < 0, {at}, so a filter that enforces "
                     "mu >= 0 within the bounds is infeasible there.")
        proof, check = ["input_bounds.witness", "input_bounds.mu_max_at_witness"], ["witness-state"]
    return [{"kind": "filter-feasibility", "statement": statement, "verdict": section["verdict"],
             "proof": proof, "check": check}]


def _minimum_phase_claims(data: dict) -> list[dict]:
    """The claims about minimum phase (zero dynamics, full state, refutation).

    The verdict and method must agree (``CLAIMS_BY_METHOD``): a certificate whose verdict its
    method's proof cannot support claims nothing, and ``certify check`` fails on it.
    """
    verdict, method = data.get("verdict"), (data.get("method") or "")
    supported = CLAIMS_BY_METHOD.get(method)
    if supported is None or supported[0] != verdict or data.get("condition") not in supported[1]:
        return []
    if verdict == "refuted":
        claim = _refutation_claim(data)
        return [claim] if claim is not None else []
    return [_zero_dynamics_claim(data), *_full_state_claims(data)]


def full_state_claim(claims: list[dict]) -> dict | None:
    """The full-state claim of a claims list, if there is one."""
    return next((c for c in claims if c.get("kind") == "full-state"), None)
