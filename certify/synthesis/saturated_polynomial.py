"""The saturated polynomial feedback kappa = max(0, p(eta)) with a two-piece SOS certificate.

kappa = max(0, p) is >= 0 by construction and continuous, so the closed loop is the polynomial
flow F_on = q(eta, p(eta)) where p >= 0 and F_off = q(eta, 0) where p <= 0. One V certifies both
pieces (as the linear saturated kappa of certify.synthesis.linear does with two quadratic pieces):

    V - eps |w|^2 - sum l_k e_k                                                  SOS
    -grad V . F_on  - eps |w|^2 - s_on p  - sum s_i g_i - sum m_k e_k            SOS   (piece p >= 0)
    -grad V . F_off - eps |w|^2 + s_off p - sum t_i g_i - sum n_k e_k            SOS   (piece p <= 0)

with s_on, s_off, s_i, t_i SOS, l, m, n free and the recast equalities e_k; then the largest
sublevel set {V <= rho} inside the domain (certify.synthesis.lyapunov). A certificate is only
claimed when p(eta_e) > 0 (the equilibrium is in the interior of the on piece). The identities are
stored as Gram data (proof.sos, proof.sublevel), re-checked by certify.certificate.saturated.
"""

from __future__ import annotations

import numpy as np
import sympy

from certify.errors import CertifyError
from certify.analysis.zero_dynamics import MU
from certify.synthesis.lyapunov import EPSILON, GRAM_MARGIN, _largest_sublevel, _on_variety, linearised_lyapunov
from certify.synthesis.recast import recast
from certify.sos import Polynomial, SOSProgram, monomials

SAMPLES = 20000


def two_piece_flows(q, eta, p, eta_e, bounds, constraints):
    """(names, z_of_eta, z_e, p_w, F_on, F_off, inequalities, equalities) in w = z(eta) - z_e (exact recast)."""
    q_on = [qi.subs(MU, p) for qi in q]
    q_off = [qi.subs(MU, 0) for qi in q]
    rc = recast([*q_on, *q_off, p, *constraints], eta, bounds)
    z = rc.variables
    names = tuple(f"w{i + 1}" for i in range(len(z)))
    w = [sympy.Symbol(n, real=True) for n in names]
    at_e = dict(zip(eta, [sympy.Float(v) for v in eta_e]))
    z_e = np.array([float(rc.of[v].subs(at_e)) for v in z])
    shift = {v: wi + sympy.Float(c) for v, wi, c in zip(z, w, z_e)}

    def poly(expr) -> Polynomial:
        numerator, denominator = rc.rewrite(expr)
        if not denominator.is_number:
            raise CertifyError(f"{sympy.sstr(expr)} has a denominator after recasting (not supported for max(0, p))")
        return Polynomial.from_sympy(sympy.expand((numerator / denominator).subs(shift)), w)

    flows = []
    for dynamics in (q_on, q_off):
        derivatives = rc.time_derivatives(dict(zip(eta, dynamics)))
        flows.append([poly(derivatives[v]) for v in z])
    inequalities = [poly(g) for g in constraints] + [Polynomial.from_sympy(sympy.expand(g.subs(shift)), w)
                                                     for g in rc.inequalities]
    inequalities += [Polynomial.from_sympy(sympy.expand(((v - lo) * (hi - v)).subs(shift)), w)
                     for v, (lo, hi) in bounds.items() if v in z]
    equalities = [_on_variety(Polynomial.from_sympy(sympy.expand(e.subs(shift)), w), names) for e in rc.equalities]
    z_of_eta = {n: rc.of[v] for n, v in zip(names, z)}
    return names, z_of_eta, z_e, poly(p), flows[0], flows[1], inequalities, equalities


def two_piece_identities(prog, V, names, p_w, flow_on, flow_off, inequalities, equalities, top):
    """The three identities of the module docstring, with their multipliers declared on ``prog``; returns free ones."""
    zero = Polynomial.zero(names)
    w = Polynomial.variables_of(names)
    norm2 = sum((x * x for x in w), zero)
    free = {}
    positive = V - EPSILON * norm2
    for k, e in enumerate(equalities):
        free[f"l{k}"] = prog.free_poly(max(V.degree - e.degree, 0), name=f"l{k}")
        positive = positive - free[f"l{k}"] * e
    prog.add_sos(positive, name="V_positive")
    for piece, flow, sign in (("on", flow_on, 1.0), ("off", flow_off, -1.0)):
        expr = -sum((V.diff(n) * f for n, f in zip(names, flow)), zero) - EPSILON * norm2
        s_piece, _ = _piece_multiplier(prog, top - p_w.degree, piece)
        expr = expr - sign * s_piece * p_w
        for i, g in enumerate(inequalities):
            s_i, _ = prog.sos_poly(max(top - g.degree, 2) // 2 * 2, min_degree=2, name=f"{piece}_s{i}")
            expr = expr - s_i * g
        for k, e in enumerate(equalities):
            free[f"{piece}_m{k}"] = prog.free_poly(max(top - e.degree, 0), name=f"{piece}_m{k}")
            expr = expr - free[f"{piece}_m{k}"] * e
        prog.add_sos(expr, name=f"V_decrease_{piece}")
    return free


def _piece_multiplier(prog, degree: int, piece: str):
    """The multiplier of p's sign: on the on piece it must vanish at w = 0 (p(0) > 0 there and the identity is 0
    at w = 0, so a Gram margin on its constant would make it infeasible); on the off piece it may not vanish."""
    degree = max(degree, 2 if piece == "on" else 0) // 2 * 2
    return prog.sos_poly(degree, min_degree=2 if piece == "on" else 0, name=f"{piece}_p")


def saturated_search(q, eta, p, eta_e, bounds, constraints, degree: int, say, label: str, search=None):
    """The two-piece certificate of ``max(0, p)`` with V of ``degree``, as a plain dict, or None."""
    names, z_of_eta, z_e, p_w, flow_on, flow_off, inequalities, equalities = two_piece_flows(
        q, eta, p, eta_e, bounds, constraints)
    for flow in (flow_on, flow_off):
        constant = max(abs(float(f.evaluate(np.zeros(len(names))))) for f in flow)
        if flow is flow_on and constant > 1e-9:
            raise CertifyError(f"eta_e is not an equilibrium of the on piece (residual {constant:.3g})")
    flow_on = [f - float(f.evaluate(np.zeros(len(names)))) for f in flow_on]
    if float(p_w.evaluate(np.zeros(len(names)))) <= 0:
        return None
    prog = SOSProgram(names, margin=GRAM_MARGIN, name=f"{label}: max(0, p), V of degree {degree}")
    basis = np.vstack([row for row in monomials(len(names), degree // 2) if row.sum() >= 1])
    V, _ = prog.sos_poly(basis, name="V")
    top = max([degree - 1 + f.degree for f in (*flow_on, *flow_off)] + [p_w.degree, 2])
    top += top % 2
    free = two_piece_identities(prog, V, names, p_w, flow_on, flow_off, inequalities, equalities, top)
    zero = Polynomial.zero(names)
    trace = sum((V.diff(n).diff(n) for n in names), zero)
    prog.add_equal(trace.subs({n: 0.0 for n in names}), Polynomial.constant(2.0 * len(names), names))
    result = prog.solve(time_limit=search.time_limit() if search is not None else 60.0)
    say(f"{label}: SOS for max(0, p) with V of degree {degree}: {result.status}")
    if not result.feasible:
        return None
    V_value = result.value(V)
    rho, sublevel = _largest_sublevel(V_value, inequalities, equalities, names, say, label) if inequalities \
        else (float("inf"), None)
    multipliers = {k: (v if isinstance(v := result.value(m), Polynomial) else Polynomial.constant(float(v), names))
                   .to_dict() for k, m in free.items()}
    return {"names": names, "z_of_eta": z_of_eta, "z_e": z_e, "V": V_value, "p": p_w, "flow_on": flow_on,
            "flow_off": flow_off, "inequalities": inequalities, "equalities": equalities, "rho": rho,
            "sublevel": sublevel, "sos": result.certificate_data(), "multipliers": multipliers}


def saturated_region_search(q, eta, p, eta_e, bounds, constraints, say, label: str, search=None):
    """Region-of-attraction form: V = w'Pw from the on piece's linearisation, decrease on both pieces within {V <= rho}.

    For fixed V the identities are linear in the multipliers: -grad V . F - eps|w|^2 -+ s p - r (rho - V) SOS
    on each piece (r SOS vanishing at 0), rho bisected with one compiled program and capped by the domain's
    largest sublevel set. Only without recast equalities (as certify.synthesis.lyapunov._local_search).
    """
    names, z_of_eta, z_e, p_w, flow_on, flow_off, inequalities, equalities = two_piece_flows(
        q, eta, p, eta_e, bounds, constraints)
    n = len(names)
    if equalities or float(p_w.evaluate(np.zeros(n))) <= 0:
        return None
    flow_on = [f - float(f.evaluate(np.zeros(n))) for f in flow_on]
    A = np.array([[float(f.diff(m).evaluate(np.zeros(n))) for m in names] for f in flow_on])
    if np.max(np.linalg.eigvals(A).real) >= 0:
        return None
    V = linearised_lyapunov(A, names)
    w, zero = Polynomial.variables_of(names), Polynomial.zero(names)
    cap, sublevel = _largest_sublevel(V, inequalities, (), names, say, label) if inequalities else (1e6, None)
    prog = SOSProgram(names, margin=GRAM_MARGIN, name=f"{label}: max(0, p), region of attraction")
    rho = prog.parameter("rho", 1.0)
    norm2 = sum((x * x for x in w), zero)
    top = max([f.degree + 1 for f in (*flow_on, *flow_off)] + [p_w.degree + 2, 2])
    top += top % 2
    for piece, flow, sign in (("on", flow_on, 1.0), ("off", flow_off, -1.0)):
        expr = -sum((V.diff(m) * f for m, f in zip(names, flow)), zero) - EPSILON * norm2
        s_piece, _ = _piece_multiplier(prog, top - p_w.degree, piece)
        r_piece, _ = prog.sos_poly(max(top - 2, 2) // 2 * 2, min_degree=2, name=f"{piece}_r")
        prog.add_sos(expr - sign * s_piece * p_w - r_piece * rho + r_piece * V, name=f"V_decrease_{piece}")
    best = None

    def feasible(value: float) -> bool:
        nonlocal best
        prog.set_parameters(rho=value)
        result = prog.solve(time_limit=search.time_limit() if search is not None else 60.0)
        if result.feasible:
            best = (value, result)
        return result.feasible

    low, high = 0.0, cap
    if not feasible(high):
        for _ in range(24):
            middle = (low + high) / 2 if low > 0 else high / 4
            if feasible(middle):
                low = middle
            else:
                high = middle
            if low > 0 and high - low <= 0.02 * low:
                break
    if best is None:
        return None
    value, result = best
    say(f"{label}: max(0, p): decrease on both pieces within V <= {value:.4g} (region of attraction)")
    return {"names": names, "z_of_eta": z_of_eta, "z_e": z_e, "V": V, "p": p_w, "flow_on": flow_on,
            "flow_off": flow_off, "inequalities": inequalities, "equalities": equalities, "rho": float(value),
            "sublevel": sublevel, "sos": result.certificate_data(), "multipliers": {"rho_multiplier": "r"}}


def sampled_decrease(found: dict, q, eta, p, bounds, constraints) -> tuple[bool, float]:
    """Sample the domain in the original coordinates: D V . q(eta, max(0, p)) <= -eps |w|^2 on {V <= rho}."""
    rng = np.random.default_rng(29)
    lows = np.array([float(bounds[x][0]) if x in bounds else -3.0 for x in eta])
    highs = np.array([float(bounds[x][1]) if x in bounds else 3.0 for x in eta])
    points = rng.uniform(lows, highs, size=(SAMPLES, len(eta)))
    names = found["names"]
    z_exprs = [found["z_of_eta"][n] for n in names]
    kappa = sympy.Max(0, p)
    closed = [qi.subs(MU, kappa) for qi in q]
    dz = sympy.Matrix(z_exprs).jacobian(list(eta)) * sympy.Matrix(closed)
    z_fun = sympy.lambdify(list(eta), z_exprs, modules="numpy")
    dz_fun = sympy.lambdify(list(eta), list(dz), modules="numpy")
    keep = np.ones(SAMPLES, dtype=bool)
    if constraints:
        g_fun = sympy.lambdify(list(eta), list(constraints), modules="numpy")
        for values in g_fun(*points.T):
            keep &= np.broadcast_to(np.asarray(values, dtype=float), (SAMPLES,)) >= 0
    zs = np.column_stack([np.broadcast_to(np.asarray(v, dtype=float), (SAMPLES,)) for v in z_fun(*points.T)])
    dzs = np.column_stack([np.broadcast_to(np.asarray(v, dtype=float), (SAMPLES,)) for v in dz_fun(*points.T)])
    ws = zs - found["z_e"]
    V = found["V"]
    if np.isfinite(found["rho"]):
        keep &= V.evaluate(ws) <= found["rho"]
    grad = np.column_stack([V.diff(n).evaluate(ws) for n in names])
    margin = (np.sum(grad * dzs, axis=1) + EPSILON * np.sum(ws * ws, axis=1))[keep]
    worst = float(margin.max(initial=-np.inf))
    return worst <= 1e-9, worst


def saturated_feedback(nf, zd, p, eta_e, domain, say, search=None):
    """A positive-feedback Certificate for kappa = max(0, p) (degrees from ``search``), or None."""
    from certify.model.certificate import Certificate
    from certify.synthesis.exact_equilibrium import closed_loop_record
    from certify.synthesis.kappa import gamma_scaling
    from certify.synthesis.lipschitz import lipschitz_phi

    bounds, constraints, described = domain
    eta = list(zd.eta)
    for degree in (search.degrees("max(0, kappa)") if search is not None else (2, 4)):
        found = saturated_search(list(zd.q), eta, p, eta_e, bounds, constraints, degree, say, nf.problem.name, search)
        if found is None and degree == 2:
            found = saturated_region_search(list(zd.q), eta, p, eta_e, bounds, constraints, say, nf.problem.name,
                                            search)
        if found is None:
            continue
        passed, worst = sampled_decrease(found, list(zd.q), eta, p, bounds, constraints)
        say(f"{nf.problem.name}: max(0, p): sampled decrease margin {worst:.3g}")
        if not passed:
            continue
        rho = found["rho"]
        mu_e = float(p.subs(dict(zip(eta, map(sympy.Float, eta_e)))))
        w_symbols = [sympy.Symbol(n) for n in found["names"]]
        region_text = ("the domain " + "; ".join(described) if described else "all of R^N") + (
            f", within V <= {rho:.4g}" if np.isfinite(rho) else "")
        expression = f"max(0, {sympy.sstr(sympy.expand(p))})"
        return Certificate(
            problem=nf.problem.name, verdict="certified", condition="positive-feedback",
            method="sos-saturated-feedback",
            reason=(f"the saturated feedback kappa(eta) = {expression} (>= 0 by construction) makes the zero dynamics "
                    f"converge to eta_e = {np.round(eta_e, 6).tolist()} (mu_e = {mu_e:.6g}): one degree-{degree} V "
                    f"decreases at rate >= {EPSILON:g} |w|^2 on both pieces (p >= 0: mu = p; p <= 0: mu = 0) on "
                    f"{region_text} (Def. 4, regional unless global)"),
            mu_e=mu_e, eta_e=list(map(float, eta_e)),
            kappa={"kind": "saturated-polynomial", "expression": expression, "eta_e": list(map(float, eta_e)),
                   "nonnegative": "max(0, p) >= 0 by construction", "gamma_scaling": gamma_scaling(nf)},
            V={"kind": "polynomial", "variables": list(found["names"]),
               "z_of_eta": {n: sympy.sstr(e) for n, e in found["z_of_eta"].items()}, "z_e": found["z_e"].tolist(),
               "shift": {n: float(c) for n, c in zip(found["names"], found["z_e"])},
               "expression": sympy.sstr(found["V"].to_sympy(w_symbols)), "polynomial": found["V"].to_dict(),
               "degree": degree},
            constants={"alpha1": EPSILON, "alpha4": EPSILON, "alpha_method": "alpha1, alpha4 certified (SOS margin eps)"}
            | lipschitz_phi(nf, eta_e, bounds, mu_e),
            region={"kind": "sublevel" if np.isfinite(rho) else "global", "rho": rho if np.isfinite(rho) else None,
                    "description": region_text, "constraints": [g.to_dict() for g in found["inequalities"]],
                    "equalities": [e.to_dict() for e in found["equalities"]]},
            proof={"sos": found["sos"], "p": found["p"].to_dict(), "flow_on": [f.to_dict() for f in found["flow_on"]],
                   "flow_off": [f.to_dict() for f in found["flow_off"]], "multipliers": found["multipliers"],
                   "epsilon": EPSILON, "sublevel": found["sublevel"],
                   "equilibrium": closed_loop_record(zd, p, eta_e),
                   "statement": "V - eps|w|^2 - sum l e, and on each piece -grad V . F - eps|w|^2 -+ s p - sum s_i g_i "
                                "- sum m e, are SOS (F_on = q(eta, p), F_off = q(eta, 0))"},
            verification={"sampled_max_margin": worst, "samples": SAMPLES})
    return None
