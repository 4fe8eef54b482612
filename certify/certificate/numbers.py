"""The numbers the claims use, recomputed: kappa from its data, the proof's flow from the system,
the refutation's v'b and v'd, gamma_min and the full-state region from the composite, x0's membership.
"""

from __future__ import annotations

import functools
import json
from typing import Any

import numpy as np
import sympy

from certify.analysis.zero_dynamics import MU
from certify.certificate.check_report import CheckReport
from certify.certificate.exact_composite import DROPPED, ROUNDING as COMPOSITE_ROUNDING
from certify.certificate.exact_composite import rounding_gap as composite_rounding_gap
from certify.certificate.exact_flow import (ROUNDING_ULPS, STORED_SHIFT_ROUNDING, ExactFlow, rounding_gap,
                                           stored_shift_gap)
from certify.certificate.provenance import Derived
from certify.certificate.x0_region import x0_membership
from certify.errors import CertifyError
from certify.model.expressions import parse_expression
from certify.model.problem import GAMMA
from certify.sos import Polynomial
from certify.synthesis.kappa import gamma_scaling

FLOW_SAMPLES = 64
FLOW_TOLERANCE = 1e-6
EQUILIBRIUM_RESIDUAL = 1e-10
"""|F(0)| allowed at a float equilibrium, of its component's largest coefficient (the synthesis's own bound,
certify.synthesis.lyapunov._drop_equilibrium_residual)."""


def _eta_names(derived: Derived) -> dict[str, sympy.Symbol]:
    return {str(s): s for s in derived.zd.eta}


def kappa_of(data: dict[str, Any], derived: Derived) -> sympy.Expr | None:
    """kappa(eta) at the problem's gamma, rebuilt from the certificate's kappa data (never from its text alone)."""
    kappa = data.get("kappa")
    if not kappa:
        return None
    eta = list(derived.zd.eta)
    kind = kappa["kind"]
    if kind == "constant":
        return sympy.Float(kappa["mu_e"])
    if kind == "saturated-linear":
        deviation = sum(sympy.Float(k) * (s - sympy.Float(e)) for k, s, e in zip(kappa["K"], eta, kappa["eta_e"]))
        return sympy.Max(0, sympy.Float(kappa["mu_e"]) - deviation)
    if kind == "polynomial" and "K" in kappa:  # the designed square (2 mu_e - K (eta - eta_e))^2 / (4 mu_e) >= 0
        mu_e = sympy.Float(kappa["mu_e"])
        deviation = sum(sympy.Float(k) * (s - sympy.Float(e)) for k, s, e in zip(kappa["K"], eta, kappa["eta_e"]))
        return (2 * mu_e - deviation) ** 2 / (4 * mu_e)
    return parse_expression(kappa["expression"], _eta_names(derived), key="kappa.expression")


def check_kappa(data: dict[str, Any], derived: Derived, report: CheckReport) -> None:
    """The printed kappa expression is the kappa its data define, and its mu_e / eta_e are the certificate's."""
    kappa = data.get("kappa")
    if not kappa:
        return
    rebuilt = kappa_of(data, derived)
    names = _eta_names(derived) | {"gamma": GAMMA}
    try:
        printed = parse_expression(kappa["expression"], names, key="kappa.expression")
    except CertifyError as error:
        report.add("kappa: the expression parses", False, str(error))
        return
    scaling = kappa.get("gamma_scaling")
    gamma_ref = float(min(derived.nf.cascade.gamma))
    power = int(scaling["power"]) if scaling else 0
    points = _sample_eta(data, derived, 24)
    gap, size = 0.0, 1.0
    follows_gamma = GAMMA in printed.free_symbols  # the expression shows its gamma scaling (saturated kind)
    for factor in ((1.0, 2.0) if follows_gamma else (1.0,)):
        for p in points:
            at = dict(zip(derived.zd.eta, p)) | {GAMMA: sympy.Float(gamma_ref * factor)}
            want = (factor**power if follows_gamma else 1.0) * float(rebuilt.subs(at))
            gap, size = max(gap, abs(float(printed.subs(at)) - want)), max(size, abs(want))
    report.add(f"kappa: the expression is the {kappa['kind']} kappa of its data" + (" (at gamma_min and 2 gamma_min)" if follows_gamma else " (at gamma_min)"),
               gap <= 1e-9 * size, f"max gap {gap:.3g}")
    if kappa["kind"] == "polynomial" and "K" in kappa:
        report.add("kappa: the designed square has mu_e > 0 (so kappa >= 0 everywhere)", float(kappa["mu_e"]) > 0,
                   f"mu_e = {kappa['mu_e']}")
    if "mu_e" in kappa and kappa["kind"] != "polynomial":
        report.add("kappa: mu_e is the certificate's mu_e", data.get("mu_e") is not None and
                   abs(float(kappa["mu_e"]) - float(data["mu_e"])) <= 1e-12 * max(1.0, abs(float(data["mu_e"]))), "")
    if "eta_e" in kappa:
        report.add("kappa: eta_e is the certificate's eta_e", data.get("eta_e") is not None and
                   np.allclose(kappa["eta_e"], data["eta_e"], rtol=1e-12, atol=1e-12), "")
    if "origin" in kappa or derived.problem.kappa is not None:
        user_given = derived.problem.kappa is not None
        noted = [key for key in ("user_kappa_refused", "user_kappa_not_tried") if key in kappa]
        ok = kappa.get("origin") == ("user" if kappa["kind"] == "user" else "designed") and (
            len(noted) == (1 if user_given and kappa["kind"] != "user" else 0))
        report.add("kappa: its origin (the problem's [feedback] kappa, or designed), and a word when the given one "
                   "was not used", ok, f"origin {kappa.get('origin')}, kind {kappa['kind']}, noted: {noted}")
    if "holds_for_every_mu_e" in kappa:
        report.add("kappa: 'every mu_e >= 0 works' only where the proof is A_eta Hurwitz (independent of mu_e)",
                   kappa["holds_for_every_mu_e"] is (data.get("method") in ("lmi-fixed-input", "lmi-designed-policy")),
                   "")
    scaling = kappa.get("gamma_scaling")
    if scaling is not None:
        expected = gamma_scaling(derived.nf)  # None unless the internal dynamics see phi only through h
        ok = (expected is not None and int(scaling["power"]) == expected["power"] and
              abs(float(scaling["gamma_min"]) - expected["gamma_min"]) <= 1e-12)
        report.add("kappa: its gamma scaling (gamma/gamma_min)^r holds for these coordinates", ok,
                   f"power {scaling.get('power')}, internal dynamics see phi only through h: {expected is not None}")


def _sample_eta(data: dict[str, Any], derived: Derived, count: int) -> np.ndarray:
    """Points around eta_e (within the domain bounds of the eta coordinates where they are states)."""
    rng = np.random.default_rng(7)
    center = np.array(data.get("eta_e") or [0.0] * len(derived.zd.eta), dtype=float)
    return center + rng.uniform(-0.5, 0.5, size=(count, len(center)))


def check_flow(data: dict[str, Any], derived: Derived, report: CheckReport, link: ExactFlow | None = None) -> None:
    """The SOS proof's flow F(w) is the system's: F(w(eta)) = D(w(eta)) dz/deta q(eta, kappa(eta)).

    w = z(eta) - z_e with z the stored (recast) coordinates; the proof is about F, so F must be the
    re-derived zero dynamics under the certificate's kappa (or mu_e) written in w. Exact where ``link``
    (certify.certificate.exact_flow) holds the flow rebuilt exactly from the problem: the SOS identities
    were proved for that flow, and the stored F must be its float rounding. Else sampled at
    FLOW_SAMPLES points (relative FLOW_TOLERANCE), and the line says why it is not exact.
    """
    V, proof = data.get("V") or {}, data.get("proof") or {}
    if "flow" not in proof or "z_of_eta" not in V:
        return
    expanded = link is not None and (link.shift == "stored" or link.shift == "boxed" and
                                     data.get("method") == "sos-positive-feedback")  # kappa expanded in floats at z_e
    if link is not None and link.flow is not None and expanded:
        gap, residual = stored_shift_gap(proof["flow"], link.flow)
        report.add("proof.flow is the float form of the re-derived zero dynamics under kappa, rebuilt exactly in the "
                   f"proof's coordinates from {link.reason} (exact)", gap <= STORED_SHIFT_ROUNDING and residual == 0,
                   f"max coefficient gap {gap:.3g} of its component's largest (allowed {STORED_SHIFT_ROUNDING:.2g})")
        return
    if link is not None and link.flow is not None:
        gap = rounding_gap(proof["flow"], link.flow)
        report.add("proof.flow is the float rounding of the re-derived zero dynamics under kappa, rebuilt exactly in "
                   f"the proof's coordinates from {link.reason} (exact)", gap <= ROUNDING_ULPS,
                   f"max relative coefficient gap {gap:.3g} (allowed {ROUNDING_ULPS:.2g})")
        return
    if link is not None and link.stored_flow is not None:
        gap, residual = stored_shift_gap(proof["flow"], link.stored_flow)
        report.add("proof.flow is the re-derived zero dynamics under kappa, rebuilt exactly in the proof's coordinates at "
                   "the stored z_e read exactly (exact, per coefficient; its constant term, the float equilibrium's "
                   "residual, is dropped, so the SOS identities are proved for the stored flow: not exact: "
                   f"{link.reason})", gap <= STORED_SHIFT_ROUNDING and residual <= EQUILIBRIUM_RESIDUAL,
                   f"max coefficient gap {gap:.3g} of its component's largest (allowed {STORED_SHIFT_ROUNDING:.2g}), "
                   f"residual {residual:.3g} (allowed {EQUILIBRIUM_RESIDUAL:.2g})")
        return
    zd = derived.zd
    if zd.leftover:
        report.add("proof.flow is the system's zero dynamics", False, "the zero dynamics keep manifold states")
        return
    names = _eta_names(derived)
    w_names = list(V["z_of_eta"])
    z_exprs = [parse_expression(V["z_of_eta"][w], names, key="V.z_of_eta") for w in w_names]
    z_e = np.array(V["z_e"], dtype=float)
    kappa = kappa_of(data, derived)
    mu = kappa if kappa is not None else sympy.Float(data.get("mu_e") or 0.0)
    q = [qi.subs(MU, mu) for qi in zd.q]
    eta = list(zd.eta)
    jac = sympy.Matrix(z_exprs).jacobian(eta)
    rhs = sympy.lambdify(eta, list(jac * sympy.Matrix(q)), modules="numpy")
    z_fun = sympy.lambdify(eta, z_exprs, modules="numpy")
    flow = [Polynomial.from_dict(f) for f in proof["flow"]]
    D = Polynomial.from_dict(proof["denominator"]) if proof.get("denominator") else None
    worst = 0.0
    for point in _sample_eta(data, derived, FLOW_SAMPLES):
        w = np.array(z_fun(*point), dtype=float) - z_e
        expected = np.array(rhs(*point), dtype=float).ravel() * (float(D.evaluate(w)) if D is not None else 1.0)
        got = np.array([f.evaluate(w) for f in flow], dtype=float)
        worst = max(worst, float(np.max(np.abs(got - expected) / np.maximum(1.0, np.abs(expected)))))
    why = f"; not exact: {link.reason}" if link is not None else ""
    report.add("proof.flow is the re-derived zero dynamics under kappa, in the proof's coordinates "
               f"(sampled, {FLOW_SAMPLES} points{why})", len(flow) == len(z_exprs) and worst <= FLOW_TOLERANCE,
               f"max relative gap {worst:.3g}")


def check_refutation_numbers(data: dict[str, Any], report: CheckReport) -> None:
    """v'b and v'd as stated are v'b and v'd of the stored v and zero dynamics."""
    proof, zd = data.get("proof") or {}, data.get("zero_dynamics") or {}
    v = np.array(proof["left_eigenvector"], dtype=float)
    vb, vd = float(v @ np.array(zd["b"], dtype=float)), float(v @ np.array(zd["d"], dtype=float))
    report.add("refutation: v'b and v'd as stated", abs(vb - float(proof["v_b"])) <= 1e-9 * max(1.0, abs(vb)) and
               abs(vd - float(proof["v_d"])) <= 1e-9 * max(1.0, abs(vd)), f"v'b = {vb:.6g}, v'd = {vd:.6g}")


def check_gamma_numbers(data: dict[str, Any], derived: Derived | None, report: CheckReport, link=None) -> None:
    """gamma_min, the full-state region and x0's membership are the composite's (``link``: the composite's
    flows rebuilt exactly, certify.certificate.exact_composite)."""
    gamma = data.get("gamma")
    if not gamma:
        return
    if gamma.get("cascade"):  # the designed cascade's bound: certify.certificate.designed_cascade checks it
        return
    composite = gamma.get("composite")
    if not composite:
        report.add("gamma: no composite certificate, so no gamma_min and no full-state region",
                   gamma.get("gamma_min") is None and gamma.get("x0_in_region") is None and
                   not (gamma.get("region") or {}).get("rho"), f"gamma_min = {gamma.get('gamma_min')}")
        clf, profile = gamma.get("clf_cbf_qp") or {}, list(gamma.get("profile") or [])
        r = derived.nf.relative_degree if derived is not None else len(profile)
        region = gamma.get("region")
        report.add("gamma: without a composite the region is none, the CLF-CBF-QP corollary claims nothing, gamma "
                   "matters as kappa's kind says, and the profile is r positive ratios (the smallest 1); each where "
                   "stated (a composite not attempted states none of them)", (region is None or region.get("kind") == "none")
                   and not clf.get("feasible_on_region") and clf.get("lambda") is None
                   and gamma.get("gamma_matters", "absent") in ("absent", (data.get("kappa") or {}).get("kind")
                                                                  != "constant")
                   and (not profile or (len(profile) == r and all(float(c) > 0 for c in profile)
                                        and min(profile) == 1.0)),
                   f"region {(region or {}).get('kind')}, profile {profile}")
        return
    report.add("gamma: gamma_min is the composite certificate's gamma",
               gamma.get("gamma_min") is not None and float(gamma["gamma_min"]) == float(composite["gamma"]),
               f"gamma_min = {gamma.get('gamma_min')}, composite at {composite['gamma']}")
    region, rho = gamma.get("region") or {}, composite.get("rho")
    same = (region.get("kind") == "global" and rho is None) or (
        region.get("kind") == "sublevel" and rho is not None and region.get("rho") == rho)
    report.add("gamma: the full-state region is the composite's {W <= rho}", same,
               f"region {region.get('kind')} rho {region.get('rho')}, composite rho {rho}")
    report.add("gamma: gamma matters exactly when kappa is not constant",
               gamma.get("gamma_matters") == ((data.get("kappa") or {}).get("kind") != "constant"), "")
    clf = gamma.get("clf_cbf_qp") or {}
    if clf:
        report.add("gamma: the CLF-CBF-QP corollary uses the composite's lambda",
                   clf.get("feasible_on_region") is True and clf.get("lambda") == composite.get("lambda"), "")
    if derived is not None:
        check_composite_system(data, derived, report, link)
        _check_x0(data, derived, report, link)


def _check_x0(data: dict[str, Any], derived: Derived, report: CheckReport, link=None) -> None:
    """x0_in_region is x0's exact membership in the composite's region (certify.certificate.x0_region), in floats
    only where that is not available (the line says so); a stored True needs a proved membership."""
    gamma = data["gamma"]
    x0 = derived.problem.x0
    if x0 is None:
        report.add("gamma: no x0 in the problem, so no x0 membership", gamma.get("x0_in_region") is None, "")
        return
    try:
        loop = rebuilt_loop(data)
        inside, how = x0_membership(data, derived.nf, loop, link)
    except (CertifyError, KeyError, TypeError, ValueError) as error:
        inside, how = None, f"float: {type(error).__name__}: {error}"
    if how.startswith("float:"):
        inside = composite_contains(data, derived, np.array([float(v) for v in x0]))
        report.add(f"gamma: x0_in_region recomputed from the problem's x0 and the composite region (float; not exact: "
                   f"{how[7:]})", inside is not None and gamma.get("x0_in_region") == inside,
                   f"recomputed {inside}, stored {gamma.get('x0_in_region')}")
        return
    if loop.is_recast:
        line = ("gamma: x0_in_region decided by interval arithmetic from the problem's x0 and the composite region "
                "(y0 = y(x0) exactly, sin/cos enclosed; W and rho, the domain and arc inequalities)")
    else:
        line = ("gamma: x0_in_region decided exactly from the problem's x0 and the composite region (z0 = z(x0), W "
                "and rho, the domain box)")
    report.add(line, gamma.get("x0_in_region") == bool(inside),  # undecided (None): no membership
               f"recomputed {inside}, stored {gamma.get('x0_in_region')}; {how}")


@functools.lru_cache(maxsize=32)
def _loop(text: str, overrides: str, certificate_json: str, ratios: tuple[float, ...]):
    from certify.certificate.provenance import _derive
    from certify.gamma.closed_loop import closed_loop
    from certify.model.certificate import Certificate

    derived = _derive(text, tuple(tuple(p) for p in json.loads(overrides)))
    data = json.loads(certificate_json)
    certificate = Certificate.from_json(data)
    return closed_loop(derived.nf, certificate, list(ratios))


def rebuilt_loop(data: dict[str, Any]):
    """The composite's closed loop rebuilt from the certificate's problem text and zero-dynamics data (cached)."""
    meta = data.get("meta") or {}
    key = {k: data.get(k) for k in ("verdict", "condition", "method", "kappa", "eta_e", "mu_e", "V", "problem")} | {
        "reason": ""}
    if "design" in (data.get("zero_dynamics") or {}):  # the closed loop is under certify's designed policy
        key["zero_dynamics"] = data["zero_dynamics"]
    record = (data.get("proof") or {}).get("equilibrium")
    if isinstance(record, dict) and record.get("kind") == "exact":  # the loop's exact shift (re-proved by the check)
        key["proof"] = {"equilibrium": record}
    overrides = json.dumps(sorted([str(k), float(v)] for k, v in (meta.get("parameter_overrides") or {}).items()))
    return _loop(meta["problem_text"], overrides, json.dumps(key, sort_keys=True),
                 tuple(float(r) for r in data["gamma"]["composite"]["ratios"]))


def composite_contains(data: dict[str, Any], derived: Derived, x: np.ndarray) -> bool | None:
    """Whether the state x lies in the composite's full-state region {W(z(x)) <= rho} (and its domain)."""
    composite = data["gamma"]["composite"]
    try:
        loop = rebuilt_loop(data)
    except (CertifyError, KeyError, TypeError, ValueError):
        return None
    z = loop.z_of_x(x, float(composite["gamma"]))
    P = np.array(composite["P"], dtype=float)
    rho = composite.get("rho")
    value = float(z @ P @ z)
    inside = True if rho is None else value <= float(rho) * (1 + 1e-9)
    if loop.box:
        inside = inside and all(g.evaluate(z) >= 0 for g in loop.box_at(float(composite["s"])))
    return bool(inside)


def _same_polynomial(stored: dict, derived: Polynomial, tolerance: float = 1e-8) -> bool:
    """Two polynomials (one stored as data) agree at random points of [-1, 1]^n."""
    try:
        p = Polynomial.from_dict(stored)
    except (KeyError, TypeError, ValueError):
        return False
    if tuple(p.variables) != tuple(derived.variables):
        return False
    points = np.random.default_rng(11).uniform(-1, 1, size=(16, len(p.variables)))
    a, b = p.evaluate(points), derived.evaluate(points)
    return bool(np.all(np.abs(a - b) <= tolerance * np.maximum(1.0, np.abs(b))))


def check_composite_system(data: dict[str, Any], derived: Derived, report: CheckReport, link=None) -> None:
    """The composite's closed loop is the problem's, rebuilt from the re-derived normal form and kappa.

    Flows of every piece, half-spaces, domain inequalities, the recast data and the loop's
    numbers (gamma_ref, ratios, s, eta_e, mu_e, K, kappa's kind and power) are compared with
    ``certify.gamma.closed_loop`` run on the re-derived system. The flows: exactly where ``link`` holds them
    rebuilt from exact numbers (the stored flow must be their float form), else at 16 sampled points (1e-8).
    """
    composite = data["gamma"]["composite"]
    try:
        loop = rebuilt_loop(data)
    except (CertifyError, KeyError, TypeError, ValueError) as error:
        report.add("composite: the closed loop rebuilt from the problem text", False, f"{type(error).__name__}: {error}")
        return
    s = float(composite["s"])
    numbers_ok = (list(composite["variables"]) == list(loop.variables)
                  and abs(float(composite["gamma_ref"]) - loop.gamma_ref) <= 1e-12
                  and np.allclose(composite["ratios"], loop.ratios, rtol=1e-12)
                  and abs(s - float(composite["gamma"]) / loop.gamma_ref) <= 1e-12 * max(1.0, s)
                  and np.allclose(composite["eta_e"], loop.eta_e, rtol=1e-12, atol=1e-12)
                  and composite["kappa_kind"] == loop.kappa_kind and int(composite["kappa_power"]) == loop.kappa_power
                  and abs(float(composite["mu_e"]) - loop.mu_e) <= 1e-12 * max(1.0, abs(loop.mu_e))
                  and ((composite.get("K") is None and loop.K is None) or
                       (loop.K is not None and np.allclose(composite["K"], loop.K, rtol=1e-12))))
    report.add("composite: variables, gamma_ref, ratios, s, eta_e, mu_e, K and kappa's kind/power are the "
               "rebuilt closed loop's", bool(numbers_ok), "")
    pieces = composite["pieces"]
    exact = link is not None and link.flows is not None and len(link.flows) == len(pieces) == len(link.halfspaces)
    if exact:
        _exact_pieces(composite, loop, link, report)
    elif link is not None and link.stored_flows is not None and len(link.stored_flows) == len(pieces) == len(
            link.halfspaces):
        _stored_shift_pieces(composite, loop, link, report)
    else:
        _sampled_pieces(composite, loop, s, link, report)
    if composite.get("kappa_ref") is not None:
        report.add("composite: kappa_ref is the certificate's kappa in the loop's coordinates",
                   loop.kappa_ref is not None and _same_polynomial(composite["kappa_ref"], loop.kappa_ref), "")
    recast = composite.get("recast")
    if recast is not None:
        rd = loop.recast
        ok = (rd is not None and list(recast["coordinates"]) == list(rd.coordinates)
              and [list(a) for a in recast["angles"]] == [list(a) for a in rd.angles]
              and {k: list(v) for k, v in recast["coordinate_bounds"].items()} ==
              {k: list(v) for k, v in rd.coordinate_bounds.items()}
              and _same_polynomial(recast["denominator"], rd.denominator))
        report.add("composite (recast): coordinates, angles, bounds and the denominator rebuilt from the problem",
                   bool(ok), "")
    uses_tau2 = any(piece.get("tau2") for piece in pieces)
    unused = [key for key, used in (("tau2", uses_tau2), ("kappa_square", composite.get("kappa_ref") is not None))
              if composite.get(key) is not None and not used]
    if recast is not None:
        unused += [f"pieces[{i}].{key}" for i, piece in enumerate(pieces)
                   for key in ("taus", "tau2", "outer_multiplier") if piece.get(key)]
    same_flag = all(bool(piece.get("denominator")) == (recast is not None) for piece in pieces)
    report.add("composite: fields the proof does not use are empty (and the denominator flag marks a recast)",
               not unused and same_flag, f"set but unused: {', '.join(unused)}" if unused else "")
    report.add("gamma: the profile is the composite's ratios",
               np.allclose(data["gamma"].get("profile") or [], composite["ratios"], rtol=1e-12), "")


def _sampled_pieces(composite: dict[str, Any], loop, s: float, link, report: CheckReport) -> None:
    """Every piece's flow and half-spaces, and the domain box, equal the rebuilt float loop's at 16 points."""
    pieces = composite["pieces"]
    same = len(pieces) == len(loop.pieces)
    for stored, piece in zip(pieces, loop.pieces):
        flow = loop.flow_at(piece, s)
        same = same and len(stored["flow"]) == len(flow) and all(
            _same_polynomial(f, g) for f, g in zip(stored["flow"], flow))
        same = same and len(stored.get("halfspaces") or []) == len(piece.halfspaces) and all(
            _same_polynomial(h, g) for h, g in zip(stored.get("halfspaces") or [], piece.halfspaces))
        same = same and bool(stored.get("contains_origin")) == piece.contains_origin
    box = loop.box_at(s)
    same_box = len(composite.get("box") or []) == len(box) and all(
        _same_polynomial(g, b) for g, b in zip(composite.get("box") or [], box))
    why = "" if link is None else f"; not exact: {link.reason}"
    report.add("composite: every piece's flow and half-spaces, and the domain, rebuilt from the problem (sampled, "
               f"16 points{why})", same and same_box, f"{len(loop.pieces)} piece(s)")


def _exact_pieces(composite: dict[str, Any], loop, link, report: CheckReport) -> None:
    """The stored pieces (flows, half-spaces, which contains the origin) and box are the float form of the loop
    rebuilt exactly (``link``); the exact identities were proved for the exact ones."""
    pieces = composite["pieces"]
    same = len(pieces) == len(loop.pieces) and all(
        bool(stored.get("contains_origin")) == piece.contains_origin for stored, piece in zip(pieces, loop.pieces))
    report.add("composite: the pieces (their number, and which contains the origin) are the rebuilt closed loop's",
               same, f"{len(loop.pieces)} piece(s)")
    gap = max([composite_rounding_gap(p["flow"], f) for p, f in zip(pieces, link.flows)] +
              [composite_rounding_gap(p.get("halfspaces") or [], h) for p, h in zip(pieces, link.halfspaces)] +
              [composite_rounding_gap(composite.get("box") or [], link.box), link.box_gap] +
              ([composite_rounding_gap([composite["recast"]["denominator"]], (link.denominator,))]
               if link.denominator is not None else []))
    report.add("composite: every piece's flow and half-spaces and the domain box are the float form of the closed loop "
               f"rebuilt exactly from {link.reason} (exact)", gap <= COMPOSITE_ROUNDING,
               f"max relative coefficient gap {gap:.3g} (allowed {COMPOSITE_ROUNDING:.2g})")


def _stored_shift_pieces(composite: dict[str, Any], loop, link, report: CheckReport) -> None:
    """The loop rebuilt exactly at its float rest point (``link.stored_flows``): the stored half-spaces and box are its
    float form (the exact identities use the exact ones), the stored flows too but for their constant terms."""
    pieces = composite["pieces"]
    same = len(pieces) == len(loop.pieces) and all(
        bool(stored.get("contains_origin")) == piece.contains_origin for stored, piece in zip(pieces, loop.pieces))
    sets = max([composite_rounding_gap(p.get("halfspaces") or [], h) for p, h in zip(pieces, link.halfspaces)] +
               [composite_rounding_gap(composite.get("box") or [], link.box)])
    flows = [stored_shift_gap(p["flow"], f, drop_constant=bool(p.get("contains_origin")), forgive=DROPPED,
                              residual=bool(p.get("contains_origin"))) for p, f in zip(pieces, link.stored_flows)]
    gap, residual = max(g for g, _ in flows), max(r for _, r in flows)
    report.add("composite: the pieces' half-spaces and the domain box are the float form of the closed loop rebuilt "
               "exactly (at the stored rest point, which they do not need) (exact)", same and sets <= COMPOSITE_ROUNDING,
               f"{len(loop.pieces)} piece(s), max relative coefficient gap {sets:.3g} (allowed {COMPOSITE_ROUNDING:.2g})")
    report.add("composite: every piece's flow is the float form of the closed loop rebuilt exactly, the piece at z = 0 "
               "but for its constant term, the float rest point's residual (exact, per coefficient; the identities are "
               f"proved for the stored flows: {link.reason})", gap <= STORED_SHIFT_ROUNDING and residual <= EQUILIBRIUM_RESIDUAL,
               f"max coefficient gap {gap:.3g} of its component's largest (allowed {STORED_SHIFT_ROUNDING:.2g}), "
               f"residual {residual:.3g} (allowed {EQUILIBRIUM_RESIDUAL:.2g})")


def full_state_membership(data: dict[str, Any], derived: Derived, x: np.ndarray) -> dict[str, Any]:
    """Whether the state x lies in the certified full-state region, and which claim covers it."""
    from certify.model.claims import derive_claims, full_state_claim

    claim = full_state_claim(derive_claims(data))
    if len(x) != len(derived.problem.states):
        raise CertifyError(f"--x0 needs {len(derived.problem.states)} numbers (the states "
                           f"{', '.join(map(str, derived.problem.states))}), got {len(x)}")
    if claim is None:
        return {"x": x.tolist(), "inside": None, "claim": None,
                "message": "the certificate makes no full-state claim, so no state is covered"}
    if claim["region"].get("kind") == "cascade-box":
        from certify.gamma.cascade_bound import x0_in_box

        inside = x0_in_box(derived.nf, data["gamma"]["cascade"], x)
        return {"x": x.tolist(), "inside": inside, "claim": claim["statement"], "gamma": claim["gamma"],
                "message": "covered for every gamma > 0: x lies in the cascade box (L_f h = 0, 0 <= h <= H, angle in "
                           "the arc)" if inside else "NOT covered for every gamma: x is outside the cascade box at some "
                           "gamma (it needs L_f h = 0, 0 <= h <= H and the angle in the arc)"}
    if claim["gamma"]["kind"] == "every":
        return {"x": x.tolist(), "inside": True, "claim": claim["statement"], "gamma": claim["gamma"],
                "message": "covered: the full-state claim is global, for every gamma > 0"}
    inside = composite_contains(data, derived, x)
    gamma = claim["gamma"]["values"][0]
    if inside is None:
        return {"x": x.tolist(), "inside": None, "claim": claim["statement"], "gamma": claim["gamma"],
                "message": "the composite region could not be evaluated at this state"}
    return {"x": x.tolist(), "inside": inside, "claim": claim["statement"], "gamma": claim["gamma"],
            "message": (f"covered at gamma = {gamma:.5g}: x lies in the composite region {{W <= rho}}" if inside else
                        f"NOT covered: x lies outside the certified full-state region at gamma = {gamma:.5g}")}
