"""The composite program of a recast closed loop: W = y'Py, W' + lambda W <= 0 times the common denominator,
S-procedure on the arc / bound inequalities, free multipliers on the circle equalities; and its checks.
"""

from __future__ import annotations

import numpy as np

from certify.gamma.loop import (
    ClosedLoop,
    CompositeProgram,
    S,
    gram_polynomial,
    largest_sublevel_in_box,
    lie_derivative,
    param_name,
)
from certify.gamma.recast_loop import recast_y, recast_y_dot
from certify.gamma.settings import GRAM_MARGIN
from certify.sos import Polynomial, SOSProgram


def build_recast_program(loop: ClosedLoop) -> CompositeProgram:
    """Fixed-input recast closed loop: W = y'Py with, in one program (gamma through parameters),

    * -(grad W . F) - lambda D W - sum_j sigma_j g_j - sum_k l_k e_k SOS, sigma_j SOS quadratic forms
      (vanishing at y = 0), l_k free polynomials without constant term, g_j >= 0 the domain in y (bounds,
      arc constraints), e_k = 0 the circle equalities: W' + lambda W <= 0 wherever D > 0, g >= 0, e = 0;
    * D - sum_j tau_j g_j - sum_k m_k e_k SOS with a Gram margin and the constant monomial in the basis,
      tau_j >= 0 constants, m_k free constants: D > 0 on the region (so multiplying through was sound);
    * the region is the largest {W <= rho} inside {g >= 0} (``largest_sublevel_in_box``; ellipsoid in
      y, hence on the circle too).

    ``SOSProgram.add_nonneg_on`` is not used for the decrease claim: its multipliers always contain the
    constant monomial, which a claim vanishing at the equilibrium cannot carry.
    """
    names = loop.variables
    n = len(names)
    rd = loop.recast
    prog = SOSProgram(names, margin=GRAM_MARGIN, name="composite W (recast, fixed input)")
    theta = {k: (1.0 if k == 0 else prog.parameter(param_name(k), 1.0)) for k in loop.powers}
    lam = prog.parameter("lambda", 0.01)
    linear_basis = np.eye(n, dtype=np.int64)
    W, W_handle = prog.sos_poly(linear_basis, name="W")
    Dn = rd.denominator
    (piece,) = loop.pieces
    W_dot = lie_derivative(W, piece, names, theta)
    claim = -1.0 * W_dot - lam * (Dn * W)
    top = max([p.degree + 1 for f in piece.flow for p in f.values()] + [Dn.degree + 2, 2])
    top += top % 2
    multipliers, eq_multipliers = [], []
    for j, g in enumerate(loop.box):
        gdeg = max(p.degree for p in g.values())
        sigma, _ = prog.sos_poly(max(2, (top - gdeg) // 2 * 2), min_degree=2, name=f"sigma_0_{j}")
        for k, gk in g.items():
            claim = claim - (theta[k] * (sigma * gk) if k else sigma * gk)
        multipliers.append(f"sigma_0_{j}")
    free = {}
    for k, eq in enumerate(rd.equalities):
        l_k = prog.free_poly(max(top - eq.degree, 1), min_degree=1, name=f"l_0_{k}")
        free[f"l_0_{k}"] = l_k
        claim = claim - l_k * eq
        eq_multipliers.append(f"l_0_{k}")
    prog.add_sos(claim, name="piece0")
    # D > 0 on the region
    positive = Dn
    taus, d_free = [], {}
    for j, g in enumerate(loop.box):
        tau, _ = prog.sos_poly(0, name=f"tau_D_{j}")
        for k, gk in g.items():
            positive = positive - (theta[k] * (tau * gk) if k else tau * gk)
        taus.append(f"tau_D_{j}")
    for k, eq in enumerate(rd.equalities):
        m_k = prog.free_poly(0, name=f"m_D_{k}")
        d_free[f"m_D_{k}"] = m_k
        positive = positive - m_k * eq
    prog.add_sos(positive, name="denominator > 0")  # Newton basis: it contains 1 (D(0) = 1 > 0)
    identities = [{"piece": piece.name, "taus": [], "multipliers": multipliers, "tau2": False, "identity": "piece0",
                   "equality_multipliers": eq_multipliers, "free": free,
                   "denominator": {"identity": "denominator > 0", "multipliers": taus, "free": d_free}}]
    return CompositeProgram(loop, prog, W, W_handle, identities, False, False)


def recast_certificate_data(cp: CompositeProgram, result) -> dict:
    loop, rd = cp.loop, cp.loop.recast
    names = loop.variables
    (record,) = cp.identities

    def value(p):
        v = result.value(p)
        return (v if isinstance(v, Polynomial) else Polynomial.constant(float(v), names)).to_dict()

    return {"coordinates": list(rd.coordinates), "angles": [list(a) for a in rd.angles],
            "coordinate_bounds": {k: list(v) for k, v in rd.coordinate_bounds.items()},
            "equalities": [e.to_dict() for e in rd.equalities], "denominator": rd.denominator.to_dict(),
            "equality_multipliers": {k: value(p) for k, p in record["free"].items()},
            "denominator_identity": record["denominator"]["identity"],
            "denominator_multipliers": record["denominator"]["multipliers"],
            "denominator_equality_multipliers": {k: value(p) for k, p in record["denominator"]["free"].items()},
            "notes": list(rd.notes),
            "meaning": "W = y'Py, y the recast variables of the coordinates (w, e) (sin e_j, cos e_j - 1 for the "
                       "angles); piece flow = F / denominator on the circle (equalities == 0); the decrease identity "
                       "is -(grad W . F) - lambda D W - sum sigma_j g_j - sum l_k e_k = SOS, and D - sum tau_j g_j - "
                       "sum m_k e_k = SOS (Gram margin) proves D > 0 on the region"}


def rebuild_recast(data: dict, W: Polynomial, out: dict) -> None:
    """Recast composite: the decrease identity with lambda D W and the circle multipliers, and D > 0."""
    names = tuple(data["variables"])
    rc = data["recast"]
    grams = {g["name"]: g for g in data["sos"]["grams"]}
    zero = Polynomial.zero(names)
    box = [Polynomial.from_dict(g) for g in data.get("box", [])]
    D = Polynomial.from_dict(rc["denominator"])
    equalities = circle_equalities(rc, names)  # rebuilt from the angles, not read
    lam = float(data["lambda"])
    for piece in data["pieces"]:
        flow = [Polynomial.from_dict(f) for f in piece["flow"]]
        p = -1.0 * sum((W.diff(names[i]) * f for i, f in enumerate(flow)), zero) - lam * (D * W)
        if len(piece["multipliers"]) != len(box):
            raise ValueError("one S-procedure multiplier per domain inequality is required")
        for name, g in zip(piece["multipliers"], box):
            p = p - gram_polynomial(grams[name], names) * g
        multipliers = rc["equality_multipliers"]
        if len(piece.get("equality_multipliers", [])) != len(equalities):
            raise ValueError("one multiplier per recast equality is required")
        for name, eq in zip(piece["equality_multipliers"], equalities):
            p = p - Polynomial.from_dict(multipliers[name]) * eq
        out[piece["identity"]] = p
    positive = D
    if len(rc["denominator_multipliers"]) != len(box):
        raise ValueError("one multiplier per domain inequality is required for D > 0")
    for name, g in zip(rc["denominator_multipliers"], box):
        positive = positive - gram_polynomial(grams[name], names) * g
    d_free = rc["denominator_equality_multipliers"]
    if len(d_free) != len(equalities):
        raise ValueError("one multiplier per recast equality is required for D > 0")
    for (name, m), eq in zip(d_free.items(), equalities):
        positive = positive - Polynomial.from_dict(m) * eq
    out[rc["denominator_identity"]] = positive


def circle_equalities(rc: dict, names: tuple[str, ...]) -> list[Polynomial]:
    """sin^2 + (cos - 1)^2 + 2 (cos - 1) = 0 for every recast angle (exact, no constant term)."""
    y = dict(zip(names, Polynomial.variables_of(names)))
    return [y[sv] * y[sv] + y[cv] * y[cv] + 2.0 * y[cv] for _, sv, cv in rc["angles"]]


def largest_recast_sublevel(P: np.ndarray, box: list[Polynomial], names) -> float:
    """Largest rho with {y'Py <= rho} inside every g >= 0: affine g exactly, products via largest_sublevel_in_box."""
    best = np.inf
    P_inv = np.linalg.inv(P)
    quadratic = []
    for g in box:
        if g.degree <= 1:
            n = len(names)
            a = np.array([float(g.diff(v).evaluate(np.zeros(n))) for v in names])
            b = float(g.evaluate(np.zeros(n)))
            if b <= 0:
                return 0.0
            reach = float(a @ P_inv @ a)
            if reach > 0:
                best = min(best, b * b / reach * (1 - 1e-6))
        elif g.degree == 2:
            quadratic.append(g)
        # degree > 2: recast.py's Taylor ties of a bare angle; they hold at every true state whose angle is
        # within its bounds, and those bounds are themselves in the box (a quadratic product), so the
        # region inside the other inequalities satisfies them too
    if quadratic:
        best = min(best, largest_sublevel_in_box(P, quadratic, names))
    return float(best)


def _recast_samples(data: dict, P: np.ndarray, rho: float, box: list[Polynomial], samples: int,
                    seed: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Points of the region in the ORIGINAL coordinates (w, e): (coords, y), W(y) <= rho and the box."""
    rc = data["recast"]
    names = tuple(data["variables"])
    coordinates = rc["coordinates"]
    n = len(names)
    rng = np.random.default_rng(seed)
    L = np.linalg.cholesky(P)
    d = rng.normal(size=(samples, n))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    Y = np.linalg.solve(L.T, (d * rng.uniform(0, 1, size=(samples, 1)) ** (1 / n) * np.sqrt(rho)).T).T
    col = {v: Y[:, i] for i, v in enumerate(names)}
    coords = np.zeros((samples, len(coordinates)))
    angle = {x: (sv, cv) for x, sv, cv in rc["angles"]}
    bounds = rc.get("coordinate_bounds", {})
    for i, x in enumerate(coordinates):
        if x in angle:  # the nearest point of the circle, and uniform angles on the domain arc
            sv, cv = angle[x]
            theta = np.arctan2(col[sv], 1.0 + col[cv])
            lo, hi = bounds.get(x, (-np.pi, np.pi))
            uniform = rng.uniform(lo, hi, size=samples)
            coords[:, i] = np.where(np.arange(samples) % 2 == 0, theta, uniform)
        else:
            coords[:, i] = col[x]
    y = recast_y(rc, names, coords)
    W = np.einsum("ij,jk,ik->i", y, P, y)
    inside = W <= rho
    for g in box:
        inside &= g.evaluate(y) >= 0
    return coords[inside], y[inside]


def recast_check(data: dict, samples: int, falsify: bool, true_flow=None, true_sympy=None) -> dict:
    """Sampling (and ipopt) of W' + lambda W <= 0 on the region in the original coordinates.

    With ``true_flow`` (certification time): the TRUE closed loop (sin/cos, rational terms, no
    recasting), independent of the recast algebra. Without it (``certify check``, numbers only): the
    stored rational flow F / D evaluated at the true (sin e, cos e - 1) of each sampled state, which
    is the true closed loop on the circle.
    """
    names = tuple(data["variables"])
    rc = data["recast"]
    n = len(names)
    P = np.array(data["P"], dtype=float)
    z = Polynomial.variables_of(names)
    zero = Polynomial.zero(names)
    W = sum((float(P[i, j]) * z[i] * z[j] for i in range(n) for j in range(n)), zero)
    lam, s = float(data["lambda"]), float(data["s"])
    rho = float(data["rho"]) if data["rho"] is not None else 1.0
    box = [Polynomial.from_dict(g) for g in data.get("box", [])]
    D = Polynomial.from_dict(rc["denominator"])
    coords, y = _recast_samples(data, P, rho, box, samples)
    (piece,) = data["pieces"]
    flow = [Polynomial.from_dict(f) for f in piece["flow"]]
    grads = [W.diff(v) for v in names]
    failure, worst = None, -np.inf
    if len(coords):
        if true_flow is not None:
            y_dot = recast_y_dot(rc, names, coords, true_flow(coords, s))
        else:
            Dv = D.evaluate(y)
            if np.any(Dv <= 0):
                failure = f"the denominator is {Dv.min():.3g} <= 0 at a sampled state"
            y_dot = np.column_stack([f.evaluate(y) for f in flow]) / Dv[:, None]
        values = np.sum(np.column_stack([g.evaluate(y) for g in grads]) * y_dot, axis=1) + lam * W.evaluate(y)
        finite = np.isfinite(values)
        if not finite.all():
            failure = "non-finite flow at a sampled state"
        values = values[finite]
        worst = float(values.max(initial=-np.inf))
        scale = np.maximum(1.0, W.evaluate(y[finite]))
        if np.any(values > 1e-9 * scale):
            failure = f"W' + lambda W = {values.max():.3g} > 0 at a sampled state"
    falsified = None
    if falsify and true_sympy is not None:
        falsified, where = _recast_falsify(data, W, lam, rho, s, box, true_sympy)
        if falsified < -1e-7:
            failure = f"ipopt found W' + lambda W = {-falsified:.3g} > 0 on the true closed loop at {where}"
    source = "the true closed loop (sin/cos, rational terms, no recasting)" if true_flow is not None else \
        "the stored flow F / D at the true sin/cos of each state"
    return {"passed": failure is None, "failure": failure, "samples": int(len(coords)), "max_sampled": worst,
            "falsification_min": falsified, "falsification_converged": None if falsified is None else bool(
                np.isfinite(falsified)),
            "method": f"{len(coords)} samples of the region in the original coordinates (w, e) under {source}"
                      + (", ipopt multi-start on the true closed loop" if falsified is not None else "")}


def _recast_falsify(data, W, lam, rho, s, box, true_sympy) -> tuple[float, list | None]:
    import casadi

    from certify.analysis.casadi_lowering import to_casadi as sympy_to_casadi
    from certify.synthesis.falsification import to_casadi

    names = tuple(data["variables"])
    rc = data["recast"]
    coords_sym, exprs = true_sympy
    m = len(coords_sym)
    x = casadi.SX.sym("x", m)
    mapping = {c: x[i] for i, c in enumerate(coords_sym)}
    mapping[S] = casadi.SX(s)
    f_sx = [sympy_to_casadi(expr, mapping) for expr in exprs]
    col = {str(c): x[i] for i, c in enumerate(coords_sym)}
    dcol = {str(c): f_sx[i] for i, c in enumerate(coords_sym)}
    for xa, sv, cv in rc["angles"]:
        col[sv], col[cv] = casadi.sin(col[xa]), casadi.cos(col[xa]) - 1.0
        dcol[sv], dcol[cv] = casadi.cos(col[xa]) * dcol[xa], -casadi.sin(col[xa]) * dcol[xa]
    y = casadi.vertcat(*[col[v] for v in names])
    y_dot = casadi.vertcat(*[dcol[v] for v in names])
    grad = casadi.vertcat(*[to_casadi(W.diff(v), y) for v in names])
    W_sx = to_casadi(W, y)
    objective = -(casadi.dot(grad, y_dot) + lam * W_sx)
    P = np.array(data["P"], dtype=float)
    radius = float(np.sqrt(rho / np.linalg.eigvalsh(P).min())) * 1.01
    ball = 1e-4 * radius
    constraints = [rho - W_sx, casadi.sumsqr(y) - ball**2] + [to_casadi(g, y) for g in box]
    bounds = rc.get("coordinate_bounds", {})
    lbx = [bounds[str(c)][0] if str(c) in bounds else -radius for c in coords_sym]
    ubx = [bounds[str(c)][1] if str(c) in bounds else radius for c in coords_sym]
    solver = casadi.nlpsol("falsify_recast", "ipopt", {"x": x, "f": objective, "g": casadi.vertcat(*constraints)},
                           {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.max_iter": 200})
    starts, _ = _recast_samples(data, P, rho, box, 400, seed=29)
    best, where = np.inf, None
    for start in starts[:10]:
        out = solver(x0=start, lbx=lbx, ubx=ubx, lbg=0, ubg=np.inf)
        if solver.stats().get("return_status") in ("Solve_Succeeded", "Solved_To_Acceptable_Level"):
            value = float(out["f"])
            if value < best:
                best, where = value, np.round(np.array(out["x"]).ravel(), 6).tolist()
    return best, where
