"""Polynomial Lyapunov certificates for a (recast) zero dynamics at an equilibrium, by SOS.

Given eta' = q(eta) (the zero dynamics under a fixed mu_e, or under a polynomial feedback), an
equilibrium eta_e and the domain, ``lyapunov_certificate`` recasts q exactly
(certify.synthesis.recast: sin/cos on the circle, rational terms over denominators proved positive),
shifts to w = z - z_e (z the recast variables) and searches

    V(w) - eps |w|^2 - sum_k l_k e_k                        is SOS   (V positive on the variety)
    -sum_i dV/dw_i F_i(w) - eps |w|^2 - sum_i s_i g_i - sum_k m_k e_k   is SOS   (decrease on the region)

with F_i = D * w_i' polynomial (D > 0 the common denominator, proved), s_i SOS multipliers that
vanish at w = 0, l_k, m_k free multipliers of the equalities e_k = 0 (s^2 + c^2 = 1), and the
region's inequalities g_i >= 0. Then the largest rho with {V <= rho} (on the variety) inside
the region, and an independent check on the TRUE dynamics (sampling and ipopt with sin/cos).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import casadi
import numpy as np
import scipy.linalg
import sympy

from certify.errors import CertifyError
from certify.synthesis.recast import Recast, recast
from certify.sos import Polynomial, SOSProgram, monomials

TIME_LIMIT = 60.0
GRAM_MARGIN = 1e-6
EPSILON = 1e-3


@dataclass(frozen=True)
class LyapunovCertificate:
    """A verified polynomial V for w' = F(w)/D(w) on a region (see module docstring)."""

    names: tuple[str, ...]
    z_of_eta: dict[str, str]
    z_e: np.ndarray
    V: Polynomial
    flow: tuple[Polynomial, ...]  # F_i = D * w_i'
    denominator: Polynomial
    inequalities: tuple[Polynomial, ...]
    equalities: tuple[Polynomial, ...]
    rho: float
    epsilon: float
    degree: int
    sos_data: dict
    multipliers: dict
    verification: dict
    recast_notes: tuple[str, ...]
    region_text: str
    local: bool = False
    sublevel: dict | None = None
    extra: tuple[Polynomial, ...] = ()  # the ``extra`` expressions (e.g. a kappa) as polynomials in w
    denominator_proof: dict | None = None  # D - delta - sum s_i g_i - sum l_k e_k SOS (None: D is a constant)


def lyapunov_certificate(q: Sequence[sympy.Expr], eta: Sequence[sympy.Symbol], eta_e: np.ndarray,
                         bounds: dict, constraints: Sequence[sympy.Expr], degree: int, say,
                         label: str, extra: Sequence[sympy.Expr] = (), settings=None, shape: Polynomial | None = None,
                         rho_cap: float | None = None) -> LyapunovCertificate | None:
    """Search V of ``degree`` for eta' = q(eta) around eta_e; None when not found or not verified.

    ``bounds``: {eta_j: (lo, hi)} for coordinates with interval bounds; ``constraints``: further
    expressions of eta that are >= 0 on the domain; ``extra``: expressions (a feedback kappa) to
    return as polynomials in the certificate's w (they must recast without a denominator); ``settings``:
    a ``certify.synthesis.settings.Search`` (cone, multiplier degree, time left); ``shape``: a quadratic V in
    w (the V <-> kappa alternation's, certify.synthesis.kappa_alternation) whose region of attraction is
    bisected instead of the searches, with rho at most ``rho_cap``. Raises CertifyError when q cannot be recast.
    """
    rc = recast(list(q) + list(constraints) + list(extra), eta, bounds)
    z = rc.variables
    names = tuple(f"w{i + 1}" for i in range(len(z)))
    w = [sympy.Symbol(n, real=True) for n in names]
    at_e = dict(zip(eta, [_exact_or_float(v) for v in eta_e]))
    z_e_exact = [sympy.expand_trig(rc.of[v].subs(at_e)) for v in z]  # sin(2 atan(t)) = 2t/(1+t^2)
    z_e = np.array([float(c) for c in z_e_exact])
    # An exact eta_e (rational or algebraic) shifts the flow exactly: F(0) = 0 with no constant term to drop.
    shift = {v: wi + (c if _is_exact(eta_e) else sympy.Float(float(c))) for v, wi, c in zip(z, w, z_e_exact)}

    derivatives = rc.time_derivatives(dict(zip(eta, q)))
    parts = [rc.rewrite(derivatives[v]) for v in z]
    denominators = []
    for _, D in parts:
        if not D.is_number and all(sympy.simplify(D - other) != 0 for other in denominators):
            denominators.append(D)
    common = sympy.Mul(*denominators) if denominators else sympy.Integer(1)
    flow_z = [sympy.expand(N * sympy.cancel(common / D)) if not D.is_number else sympy.expand(N * common / D)
              for N, D in parts]

    def poly(expr: sympy.Expr) -> Polynomial:
        return Polynomial.from_sympy(sympy.expand(expr.subs(shift)), w)

    inequalities = [poly(rc.rewrite(g)[0]) for g in constraints] + [poly(g) for g in rc.inequalities]
    inequalities += [poly((v - lo) * (hi - v)) for v, (lo, hi) in bounds.items() if v in z]
    equalities = [_on_variety(poly(e), names) for e in rc.equalities]
    flow = [poly(f) for f in flow_z]
    extra_polys = tuple(_polynomial_of(rc, x, poly) for x in extra)
    flow, offset = _drop_equilibrium_residual(flow, names)
    D_poly = poly(common)
    denominator_proof = _denominator_proof(denominators, D_poly, poly, inequalities, equalities, names)

    local = False
    result = _search(names, flow, inequalities, equalities, degree, say, label, settings) if shape is None else None
    if result is None and degree == 2 and not equalities:
        result = _local_search(names, flow, D_poly, inequalities, say, label,
                               settings.alternations if settings is not None else 0, shape, rho_cap,
                               settings.settings.alternation_time if settings is not None else 20.0)
        local = result is not None
    if result is None:
        return None
    if local:
        V, sos_data, multipliers, rho, sublevel = result
    else:
        V, sos_data, multipliers = result
        rho, sublevel = _largest_sublevel(V, inequalities, equalities, names, say, label) if inequalities \
            else (float("inf"), None)
    check = _check_true_system(V, rc, eta, z, z_e, q, bounds, constraints, D_poly, rho, names)
    say(f"{label}: verification on the true dynamics: sampled max margin {check['max_sampled_margin']:.3g}, "
        f"falsification min {check['falsification_min']:.3g}")
    if not check["passed"]:
        say(f"{label}: REJECTED by independent verification: {check['failure']}")
        return None
    notes = rc.notes + ((f"the flow's constant terms (max {offset:.1e}, the rounding error of the numerically "
                         "computed equilibrium) were dropped: the certificate is for the equilibrium exactly at eta_e, "
                         f"the true one lies within about {offset / EPSILON:.1e} of it",) if offset else ())
    region = "; ".join(notes)
    return LyapunovCertificate(names, {n: sympy.sstr(rc.of[v]) for n, v in zip(names, z)}, z_e, V, tuple(flow),
                               D_poly, tuple(inequalities), tuple(equalities), rho, EPSILON, degree, sos_data,
                               multipliers, check, notes, region, local, sublevel, extra_polys, denominator_proof)


def _polynomial_of(rc: Recast, expr: sympy.Expr, poly) -> Polynomial:
    """``expr`` as a polynomial in w (exact recasting; a non-constant denominator is refused)."""
    numerator, denominator = rc.rewrite(expr)
    if not denominator.is_number or float(denominator) == 0:
        raise CertifyError(f"{sympy.sstr(expr)} has the denominator {sympy.sstr(denominator)} after recasting")
    return poly(numerator / denominator)


def _on_variety(e: Polynomial, names, tolerance: float = 1e-12) -> Polynomial:
    """The equality e(w) = 0 without the rounding residue e(0) of the float point z_e (s_e^2 + c_e^2 - 1 ~ 1e-16).

    A constant of that size makes the constant monomial structural in every identity that uses e,
    and the Gram margin then asks for multipliers of size margin / e(0): the solver fails.
    """
    constant = float(e.evaluate(np.zeros(len(names))))
    if constant == 0.0 or abs(constant) > tolerance:
        return e
    return e - constant


def _is_exact(eta_e) -> bool:
    """Whether eta_e is given as exact sympy numbers (rational or algebraic), not floats."""
    return all(isinstance(v, sympy.Basic) and not v.has(sympy.Float) for v in eta_e)


def _exact_or_float(value):
    return value if isinstance(value, sympy.Basic) else sympy.Float(value)


def _drop_equilibrium_residual(flow, names, tolerance: float = 1e-10):
    """Remove constant terms of F left by rounding of eta_e (they cannot be absorbed by any Gram entry)."""
    offset = 0.0
    cleaned = []
    for f in flow:
        constant = float(f.evaluate(np.zeros(len(names))))
        if abs(constant) > tolerance * max(1.0, float(np.abs(f.coefficients).max(initial=0.0))):
            raise CertifyError(f"the equilibrium is not accurate: the flow is {constant:.3g} at eta_e")
        offset = max(offset, abs(constant))
        cleaned.append(f - constant if constant else f)
    return cleaned, offset


def _search(names, flow, inequalities, equalities, degree, say, label, settings=None):
    cone = settings.cone if settings is not None else "sos"
    multiplier_degree = settings.multiplier_degree if settings is not None else None
    zero = Polynomial.zero(names)
    w = Polynomial.variables_of(names)
    norm2 = sum((x * x for x in w), zero)
    prog = SOSProgram(names, margin=GRAM_MARGIN, name=f"{label}: V of degree {degree}")
    basis = np.vstack([row for row in monomials(len(names), degree // 2) if row.sum() >= 1])
    V, _ = prog.sos_poly(basis, cone, name="V")
    positive = V - EPSILON * norm2
    free = {}
    for k, e in enumerate(equalities):
        l_k = prog.free_poly(max(degree - e.degree, 0), name=f"l{k}")
        free[f"l{k}"] = l_k
        positive = positive - l_k * e
    prog.add_sos(positive, cone, name="V_positive")
    V_dot = sum((V.diff(n) * f for n, f in zip(names, flow)), zero)
    decrease = -V_dot - EPSILON * norm2
    top = max([degree - 1 + f.degree for f in flow] + [2])
    top += top % 2
    for i, g in enumerate(inequalities):
        s_degree = multiplier_degree or max(top - g.degree, 2) // 2 * 2
        s_i, _ = prog.sos_poly(s_degree, min_degree=2, name=f"s{i}")
        decrease = decrease - s_i * g
    for k, e in enumerate(equalities):
        m_k = prog.free_poly(max(top - e.degree, 0), name=f"m{k}")
        free[f"m{k}"] = m_k
        decrease = decrease - m_k * e
    prog.add_sos(decrease, cone, name="V_decrease")
    quad = sum((V.diff(n).diff(n) for n in names), zero)
    prog.add_equal(quad.subs({n: 0.0 for n in names}), Polynomial.constant(2.0 * len(names), names))
    result = prog.solve(time_limit=settings.time_limit() if settings is not None else TIME_LIMIT)
    say(f"{label}: SOS for V of degree {degree}: {result.status} ({result.solver_status}, {result.solve_time:.2f} s)")
    if not result.feasible:
        return None
    return result.value(V), result.certificate_data(), {k: _numeric_poly(result.value(p), names).to_dict()
                                                         for k, p in free.items()}


def _numeric_poly(value, names) -> Polynomial:
    """result.value gives a float for degree-0 polynomials: make it a Polynomial again."""
    return value if isinstance(value, Polynomial) else Polynomial.constant(float(value), names)


def _local_search(names, flow, D: Polynomial, inequalities, say, label, alternations: int = 0,
                  shape: Polynomial | None = None, rho_cap: float | None = None, seconds: float = 20.0):
    """Region-of-attraction certificate: V from the linearisation, largest rho with decrease on {V <= rho}.

    V = w'Pw with A'P + PA = -I (A the Jacobian of F / D at 0), or the given ``shape``; then for each rho
    the program -(grad V . F) - eps|w|^2 - r (rho - V) is SOS with r SOS (vanishing at 0 is not needed:
    rho - V > 0 there) — linear in r for fixed rho, so rho is bisected with a re-used program —
    and rho is capped so that {V <= rho} stays inside the domain (and at most ``rho_cap``).
    """
    n = len(names)
    d0 = float(D.evaluate(np.zeros(n)))
    A = np.array([[float(f.diff(m).evaluate(np.zeros(n))) / d0 for m in names] for f in flow])
    if np.max(np.linalg.eigvals(A).real) >= 0:
        return None
    V = linearised_lyapunov(A, names) if shape is None else shape
    found = _roa_bisect(V, names, flow, inequalities, say, label, rho_cap)
    if found is None:
        return None
    from certify.synthesis.alternation import grow_region

    rho, data, sublevel = found
    if not alternations or shape is not None:
        return V, data, {"rho_multiplier": "r0"}, float(rho), sublevel
    V, rho, (data, sublevel), record = grow_region(
        names, flow, inequalities, V, rho, (data, sublevel),
        lambda shape: _roa_bisect(shape, names, flow, inequalities, say, label), say, label, alternations,
        epsilon=EPSILON, margin=GRAM_MARGIN, seconds=seconds)
    return V, data, {"rho_multiplier": "r0", "alternation_volumes": record}, float(rho), sublevel


def linearised_lyapunov(A: np.ndarray, names) -> Polynomial:
    """V = w'Pw with A'P + PA = -I for a Hurwitz linearisation A, scaled so that min eig(P) = 1."""
    n = len(names)
    P = scipy.linalg.solve_continuous_lyapunov(A.T, -np.eye(n))
    P = P / float(np.linalg.eigvalsh(P).min())
    w = Polynomial.variables_of(names)
    return sum((float(P[i, j]) * w[i] * w[j] for i in range(n) for j in range(n)), Polynomial.zero(names))


def _roa_bisect(V, names, flow, inequalities, say, label, limit: float | None = None):
    """The largest rho (bisected, capped by the domain and ``limit``) with -(grad V . F) - eps|w|^2 - r (rho - V)
    SOS: (rho, data, sublevel)."""
    cap, sublevel = _largest_sublevel(V, inequalities, (), names, say, label) if inequalities else (float("inf"), None)
    cap = min(cap, limit) if limit is not None else cap
    zero = Polynomial.zero(names)
    w = Polynomial.variables_of(names)
    norm2 = sum((x * x for x in w), zero)
    V_dot = sum((V.diff(m) * f for m, f in zip(names, flow)), zero)
    prog = SOSProgram(names, margin=GRAM_MARGIN, name=f"{label}: region of attraction")
    rho = prog.parameter("rho", 1.0)
    top = max(f.degree for f in flow) + 1
    top += top % 2
    r, _ = prog.sos_poly(max(top - 2, 2) // 2 * 2, min_degree=2, name="r0")  # r(0) = 0: the condition vanishes at w = 0
    prog.add_sos(-V_dot - EPSILON * norm2 - r * rho + r * V, name="V_decrease")

    def attempt(value: float):
        prog.set_parameters(rho=value)
        result = prog.solve(time_limit=TIME_LIMIT)
        say(f"{label}: region of attraction, rho = {value:.4g}: {result.status}")
        return result if result.feasible else None

    best, low, high = None, 0.0, min(cap, 1.0) if np.isfinite(cap) else 1.0
    while (result := attempt(high)) is not None:
        best, low = (high, result), high
        if np.isfinite(cap) and high >= cap:
            break
        high = min(high * 2, cap) if np.isfinite(cap) else high * 2
        if high > 1e6:
            break
    if best is None:
        for _ in range(12):
            high /= 4
            if (result := attempt(high)) is not None:
                best, low = (high, result), high
                break
        if best is None:
            return None
        high *= 4
    for _ in range(12):
        if high / max(low, 1e-12) < 1.05:
            break
        middle = np.sqrt(low * high)
        if (result := attempt(middle)) is not None:
            best, low = (middle, result), middle
        else:
            high = middle
    value, result = best
    return float(value), result.certificate_data(), sublevel


def _denominator_proof(denominators, D_poly: Polynomial, poly, inequalities, equalities, names) -> dict | None:
    """The stored proof that the common denominator D = prod D_j is > 0 on the region (None when D = 1).

    Each factor D_j is tried first, so that a failure names the factor; with several factors their
    product (the D the flow is multiplied by, and the one ``certify check`` re-proves) is then proved
    as one polynomial. Raises CertifyError when a positivity proof is not found.
    """
    proof = None
    for D in denominators:
        proof = _positive_on(poly(D), inequalities, equalities, names)
        if proof is None:
            raise CertifyError(f"the denominator {sympy.sstr(D)} could not be proved positive on the region, so "
                               "the dynamics cannot be multiplied through by it")
    if len(denominators) > 1:
        proof = _positive_on(D_poly, inequalities, equalities, names)
        if proof is None:
            raise CertifyError("the product of the denominators " + " * ".join(f"({sympy.sstr(D)})" for D in denominators)
                               + " could not be proved positive on the region as one polynomial")
    return proof


def _positive_on(D: Polynomial, inequalities, equalities, names) -> dict | None:
    """Prove D > 0 on the region; the proof (``denominator_positive`` of the certificate) or None.

    D - delta - sum s_i g_i - sum l_k e_k is SOS with s_i SOS and delta = DENOMINATOR_DELTA > 0: on the
    region the multiplier terms are >= 0, hence D >= delta > 0 there (a PSD Gram matrix suffices, so
    ``certify check`` re-proves it exactly from the stored data).
    The lowest degree (D's own, at least 2) is tried first: a denominator such as cos(eta) = c is
    proved by the arc constraint c >= cos(w) with a constant multiplier, while the degree of the
    highest constraint (Taylor ties of degree 14) makes a 330 x 330 Gram matrix in four variables.
    """
    full = max([D.degree] + [g.degree for g in inequalities] + [e.degree for e in equalities] + [2])
    low = max(D.degree, 2)
    for degree in sorted({low + low % 2, full + full % 2}):
        proof = _positive_at(D, inequalities, equalities, names, degree)
        if proof is not None:
            return proof
    return None


DENOMINATOR_DELTA = 1e-6
"""The proved lower bound of a denominator on the region (D >= delta); the Gram margin makes it free."""


def _positive_at(D: Polynomial, inequalities, equalities, names, degree: int) -> dict | None:
    """One attempt of ``_positive_on`` with SOS basis degree degree / 2: the proof record, or None.

    Constraints of a higher degree than ``degree`` are left out (their multiplier would have to be 0,
    which the solver may fail to find): D > 0 is then proved on a larger set, which is still sound.
    Multipliers keep the index of their constraint (s_i for g_i, l_k for e_k), so the checker rebuilds
    the identity from the region's lists with the terms the proof uses.
    """
    prog = SOSProgram(names, margin=GRAM_MARGIN, name="denominator positivity")
    expr = D - DENOMINATOR_DELTA
    free = {}
    for i, g in enumerate(inequalities):
        if g.degree <= degree:
            s, _ = prog.sos_poly((degree - g.degree) // 2 * 2, name=f"s{i}")
            expr = expr - s * g
    for k, e in enumerate(equalities):
        if e.degree <= degree:
            free[f"l{k}"] = prog.free_poly(degree - e.degree, name=f"l{k}")
            expr = expr - free[f"l{k}"] * e
    prog.add_sos(expr, basis=monomials(len(names), degree // 2), name="denominator_positive")
    result = prog.solve(time_limit=TIME_LIMIT)
    if not result.feasible:
        return None
    return {"delta": DENOMINATOR_DELTA, "sos": result.certificate_data(),
            "multipliers": {k: _numeric_poly(result.value(p), names).to_dict() for k, p in free.items()},
            "statement": "D - delta - sum s_i g_i - sum l_k e_k is SOS with s_i SOS: D >= delta > 0 on the region"}


def _largest_sublevel(V, inequalities, equalities, names, say, label) -> tuple[float, dict | None]:
    """Largest rho with {V <= rho} on the variety inside {g_i >= 0}, and its proof.

    For each face: V - rho + t_i g_i - sum_k l_ik e_k is SOS with t_i SOS (where g_i < 0, V >= rho).
    Returns (rho, proof) with proof = {"rho": rho, "sos": certificate data, "multipliers": {l_ik}}.
    """
    prog = SOSProgram(names, margin=GRAM_MARGIN, name="largest sublevel set")
    rho = prog.parameter("rho", 1.0)
    free = {}
    for i, g in enumerate(inequalities):
        expr = V - rho
        t, _ = prog.sos_poly(max(0, V.degree - g.degree) // 2 * 2, name=f"t{i}")
        expr = expr + t * g
        for k, e in enumerate(equalities):
            l_ik = prog.free_poly(max(V.degree - e.degree, 0), name=f"l{i}_{k}")
            free[f"l{i}_{k}"] = l_ik
            expr = expr - l_ik * e
        prog.add_sos(expr, name=f"sublevel{i}")
    best: dict = {}

    def ok(value: float) -> bool:
        prog.set_parameters(rho=value)
        result = prog.solve(time_limit=TIME_LIMIT)
        if result.feasible:
            best[value] = {"rho": value, "sos": result.certificate_data(),
                           "multipliers": {k: _numeric_poly(result.value(p), names).to_dict() for k, p in free.items()}}
        return result.feasible

    low, high = 0.0, 1.0
    while ok(high) and high < 1e8:
        low, high = high, high * 2
    for _ in range(25):
        if high - low <= 0.01 * max(low, 1e-9):
            break
        middle = (low + high) / 2
        if ok(middle):
            low = middle
        else:
            high = middle
    say(f"{label}: largest certified sublevel set V <= {low:.4g}")
    return low, best.get(low)


# ----------------------------------------------------------------------------------------
# independent check on the true (unrecast) dynamics


def _check_true_system(V: Polynomial, rc: Recast, eta, z, z_e, q, bounds, constraints, D: Polynomial, rho, names):
    """Sample the domain in the ORIGINAL coordinates and check V >= eps|w|^2, D V' <= -eps|w|^2 there."""
    rng = np.random.default_rng(17)
    count = 20000
    lows = np.array([float(bounds[x][0]) if x in bounds else -3.0 for x in eta])
    highs = np.array([float(bounds[x][1]) if x in bounds else 3.0 for x in eta])
    if np.isfinite(rho) and not rc.angles:
        # sample where the region is: a cube around eta_e that contains {V <= rho}
        from certify.synthesis.falsification import _radius

        eta_e = np.array(z_e[:len(eta)])
        radius = _radius(V, rho, (), EPSILON)
        lows, highs = np.maximum(lows, eta_e - radius), np.minimum(highs, eta_e + radius)
    points = rng.uniform(lows, highs, size=(count, len(eta)))
    z_fun = sympy.lambdify(list(eta), [rc.of[v] for v in z], modules="numpy")
    q_fun = sympy.lambdify(list(eta), list(q), modules="numpy")
    dz = rc.time_derivatives(dict(zip(eta, q)))
    dz_fun = sympy.lambdify(list(eta), [dz[v] for v in z], modules="numpy")
    g_fun = sympy.lambdify(list(eta), list(constraints), modules="numpy") if constraints else None
    with np.errstate(all="ignore"):
        zs = np.column_stack([np.broadcast_to(np.asarray(v, dtype=float), (count,)) for v in z_fun(*points.T)])
        dzs = np.column_stack([np.broadcast_to(np.asarray(v, dtype=float), (count,)) for v in dz_fun(*points.T)])
    ws = zs - z_e
    inside = np.all(np.isfinite(dzs), axis=1)
    if g_fun is not None:
        inside &= np.all(np.column_stack([np.broadcast_to(np.asarray(v, dtype=float), (count,))
                                          for v in g_fun(*points.T)]) >= 0, axis=1)
    V_values = V.evaluate(ws)
    if np.isfinite(rho):
        inside &= V_values <= rho
    grad = np.column_stack([V.diff(n).evaluate(ws) for n in names])
    v_dot = np.sum(grad * dzs, axis=1)
    D_values = D.evaluate(ws)
    norm2 = np.sum(ws * ws, axis=1)
    margin_pos = (EPSILON * norm2 - V_values)[inside]
    margin_dec = (D_values * v_dot + EPSILON * norm2)[inside]
    report = {"samples": int(inside.sum()), "passed": True, "failure": None,
              "max_sampled_margin": float(max(margin_pos.max(initial=-np.inf), margin_dec.max(initial=-np.inf))),
              "method": f"{int(inside.sum())} samples of the domain in the original coordinates (true sin/cos) and "
                        "ipopt multi-start on the true dynamics"}
    if margin_pos.size and margin_pos.max() > 1e-9:
        report.update(passed=False, failure=f"V < eps|w|^2 at a sampled state ({margin_pos.max():.3g})")
    if margin_dec.size and margin_dec.max() > 1e-9:
        report.update(passed=False, failure=f"V' > -eps|w|^2/D at a sampled state ({margin_dec.max():.3g})")
    report["falsification_min"] = _falsify_true(V, rc, eta, z, z_e, q, lows, highs, constraints, D, rho, names)
    if report["falsification_min"] < -1e-7:
        report.update(passed=False, failure=f"ipopt found a violation ({report['falsification_min']:.3g})")
    return report


def _falsify_true(V, rc, eta, z, z_e, q, lows, highs, constraints, D, rho, names) -> float:
    x = casadi.SX.sym("eta", len(eta))
    from certify.analysis.casadi_lowering import to_casadi as sympy_to_casadi

    mapping = dict(zip(eta, [x[i] for i in range(len(eta))]))
    z_sx = casadi.vertcat(*[sympy_to_casadi(rc.of[v], mapping) for v in z])
    dz = rc.time_derivatives(dict(zip(eta, q)))
    dz_sx = casadi.vertcat(*[sympy_to_casadi(dz[v], mapping) for v in z])
    w_sx = z_sx - casadi.DM(z_e)
    from certify.synthesis.falsification import to_casadi

    V_sx = to_casadi(V, w_sx)
    grad = casadi.vertcat(*[to_casadi(V.diff(n), w_sx) for n in names])
    norm2 = casadi.sumsqr(w_sx)
    D_sx = to_casadi(D, w_sx)
    best = np.inf
    constraints_sx = [sympy_to_casadi(g, mapping) for g in constraints]
    if np.isfinite(rho):
        constraints_sx.append(rho - V_sx)
    constraints_sx.append(norm2 - 1e-6)
    for objective in (V_sx - EPSILON * norm2, -D_sx * casadi.dot(grad, dz_sx) - EPSILON * norm2):
        solver = casadi.nlpsol("falsify", "ipopt", {"x": x, "f": objective, "g": casadi.vertcat(*constraints_sx)},
                               {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.max_iter": 200})
        rng = np.random.default_rng(23)
        for start in rng.uniform(lows, highs, size=(10, len(eta))):
            out = solver(x0=start, lbx=lows, ubx=highs, lbg=0, ubg=np.inf)
            stats = solver.stats()
            if stats.get("return_status") in ("Solve_Succeeded", "Solved_To_Acceptable_Level"):
                best = min(best, float(out["f"]))
    return best
