"""The composite SOS / LMI program W' <= -lambda W for one gamma (paper Theorem 2, Appendix B: W = U + V),
built once per structure and re-solved by parameters, and the step that solves and verifies it.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

from fractions import Fraction

import numpy as np
import scipy.linalg

from certify.gamma.checks import band_direction, independent_check
from certify.gamma.loop import (
    ClosedLoop,
    CompositeProgram,
    largest_sublevel_in_box,
    laurent_value,
    lie_derivative,
    param_name,
)
from certify.gamma.recast_program import (
    build_recast_program,
    largest_recast_sublevel,
    recast_certificate_data,
)
from certify.gamma.settings import (
    CERTIFIED,
    GRAM_MARGIN,
    KAPPA_SHAPE_FRACTIONS,
    NOT_CERTIFIED,
    OUTER_GRID,
    PRODUCT_GRID,
    SATURATED_DECAY_FRACTION,
    TAU2_GRID,
    TIGHT_OPTIONS,
    TIME_LIMIT,
    UNKNOWN,
)
from certify.sos import Polynomial, SOSProgram


def build_program(loop: ClosedLoop, *, x0: bool, global_: bool, target: str | None = None) -> CompositeProgram:
    if loop.is_recast:
        return build_recast_program(loop)
    if loop.polynomial:
        return build_polynomial_program(loop, target or ("x0" if x0 else "zero-dynamics"))
    names = loop.variables
    n = len(names)
    prog = SOSProgram(names, margin=GRAM_MARGIN, name="composite W")
    theta = {k: (1.0 if k == 0 else prog.parameter(param_name(k), 1.0)) for k in loop.powers}
    lam = prog.parameter("lambda", 0.01)
    linear_basis = np.eye(n, dtype=np.int64)
    W, W_handle = prog.sos_poly(linear_basis, name="W")
    z = Polynomial.variables_of(names)
    zero = Polynomial.zero(names)
    norm2 = sum((x * x for x in z), zero)
    if global_:
        prog.add_sos(W - norm2, basis=linear_basis, name="W >= |z|^2")
    identities = []
    has_region = any(not p.contains_origin for p in loop.pieces)
    tau2 = prog.parameter("tau2", 1.0) if has_region else None
    affine_basis = np.vstack([np.zeros((1, n), dtype=np.int64), linear_basis])
    for index, piece in enumerate(loop.pieces):
        W_dot = lie_derivative(W, piece, names, theta)
        claim = -1.0 * W_dot - lam * W
        record = {"piece": piece.name, "taus": [], "multipliers": [], "tau2": False}
        if piece.contains_origin and not loop.box:
            handle_name = f"piece{index}"
            prog.add_sos(claim, basis=linear_basis, name=handle_name)
        else:
            p = claim
            for j, hs in enumerate(piece.halfspaces if not piece.contains_origin else ()):
                tau = prog.scalar(f"tau1_{index}_{j}", nonneg=True)
                p = p - tau * hs
                record["taus"].append(f"tau1_{index}_{j}")
            for j, g in enumerate(loop.box):
                sigma, _ = prog.sos_poly(2, min_degree=2, name=f"sigma_{index}_{j}")
                for k, gk in g.items():
                    p = p - (theta[k] * (sigma * gk) if k else sigma * gk)
                record["multipliers"].append(f"sigma_{index}_{j}")
            if not piece.contains_origin:
                p = p - tau2 + tau2 * W
                record["tau2"] = True
                if len(piece.halfspaces) == 1 and float(piece.halfspaces[0].evaluate(np.zeros(n))) < 0:
                    p = p - _halfspace_product(prog, W, piece.halfspaces[0], index, record)
            handle_name = f"piece{index}"
            if p.degree <= 2:
                prog.add_sos(p, basis=affine_basis if not piece.contains_origin else linear_basis,
                             name=handle_name, symmetry=False)
            else:
                prog.add_sos(p, name=handle_name)
        record["identity"] = handle_name
        identities.append(record)
    if x0:
        pis = {}
        value = zero
        for i in range(n):
            for j in range(i, n):
                pis[(i, j)] = prog.parameter(f"z0_{i}_{j}", 0.0)
                coefficient = W.diff(names[i]).diff(names[j]) * (0.5 if i == j else 1.0)
                value = value + pis[(i, j)] * coefficient
        prog.add_nonneg(1.0 - value, name="x0 in {W <= 1}")
    return CompositeProgram(loop, prog, W, W_handle, identities, has_region, x0)


def _halfspace_product(prog: SOSProgram, W: Polynomial, hs: Polynomial, index: int, record: dict) -> Polynomial:
    """The product g L >= 0 on the saturated piece {h >= 0} ∩ {W <= 1}, for its S-procedure (issue 15 item 6).

    With g = h / |h(0)| = a'z - 1 (h(0) < 0: the equilibrium is unsaturated) and L = l_0 + l'z an affine function
    with free decisions l, the identity L - c (1 - W) SOS (basis (1, z); c >= 0 a parameter swept over
    ``PRODUCT_GRID``, since c W would be bilinear) is the S-lemma's proof that L >= c (1 - W) >= 0 on {W <= 1}, so
    g L >= 0 on the piece: the product of the half-space with any affine function nonnegative on the region (the
    SOC-RLT product of an ellipsoid cut by one half-space, cf. Sturm and Zhang 2003), which the constant
    multipliers tau1, tau2 alone cannot express. The direction l is free (the earlier band fixed it to a, the
    half-space's own normal: r2-complex-pair-spread's gamma_min 7.66 -> 6.17 with it free). Returns g L.
    """
    g = band_direction(hs) - 1.0
    names = hs.variables
    z = Polynomial.variables_of(names)
    scalars = [f"product_l_{index}_{k}" for k in range(len(names) + 1)]
    L = prog.scalar(scalars[0])
    for k, name in enumerate(scalars[1:]):
        L = L + prog.scalar(name) * z[k]
    c = prog.parameter(f"product_c_{index}", 1.0)
    identity = f"L_{index} >= 0 on {{W <= 1}}"
    affine_basis = np.vstack([np.zeros((1, len(names)), dtype=np.int64), np.eye(len(names), dtype=np.int64)])
    prog.add_sos(L - c + c * W, basis=affine_basis, name=identity, symmetry=False)
    record["product"] = {"L": scalars, "identity": identity, "c_parameter": f"product_c_{index}"}
    return g * L


def _symmetric_parameters(prog: SOSProgram, prefix: str, indices: Sequence[int], names, z) -> Polynomial:
    """sum_ij X_ij z_i z_j with X symmetric, every X_ij (i <= j) a program parameter named prefix_i_j."""
    out = Polynomial.zero(names)
    for a, i in enumerate(indices):
        for j in indices[a:]:
            out = out + prog.parameter(f"{prefix}_{i}_{j}", 0.0) * ((z[i] * z[j]) * (1.0 if i == j else 2.0))
    return out


def build_polynomial_program(loop: ClosedLoop, target: str) -> CompositeProgram:
    """Polynomial kappa: W = z'Pz decreases on an outer ellipsoid B = {z'Mz <= 1} that contains {W <= 1}.

    With B fixed (M a parameter), every condition is linear in the decisions (P, sigma):

    * W - z'Mz SOS (P >= M, so {W <= 1} lies in B);
    * -W' - lambda W - sigma(z) (1 - z'Mz) SOS, sigma SOS with sigma(0) = 0 (decrease on B, hence on
      {W <= 1}, which is then forward invariant: W decays at rate lambda from every point of it);
    * target "x0": W(z0) <= 1; target "zero-dynamics": W(0, e) <= e'Ye (Y = P_V / (f rho_V)), i.e. the
      region contains the states on dphi = 0 with eta in the fraction f of the zero dynamics' region.

    M is set per gamma (the linearisation's Lyapunov shape, scaled over a grid) by ``solve_at``.
    """
    names = loop.variables
    n, r = len(names), loop.r
    prog = SOSProgram(names, margin=GRAM_MARGIN, name=f"composite W (polynomial kappa, target {target})")
    theta = {k: (1.0 if k == 0 else prog.parameter(param_name(k), 1.0)) for k in loop.powers}
    lam = prog.parameter("lambda", 0.01)
    linear_basis = np.eye(n, dtype=np.int64)
    W, W_handle = prog.sos_poly(linear_basis, name="W")
    z = Polynomial.variables_of(names)
    zero = Polynomial.zero(names)
    zMz = _symmetric_parameters(prog, "M", range(n), names, z)
    prog.add_sos(W - zMz, basis=linear_basis, name="W >= z'Mz")
    identities = []
    for index, piece in enumerate(loop.pieces):
        W_dot = lie_derivative(W, piece, names, theta)
        top = max(W_dot.degree, 2)
        sigma_degree = max(2, top + (top % 2) - 2)
        suffix = f"_{index}" if index else ""
        # a piece through the equilibrium (z = 0, where the claim vanishes) needs multipliers vanishing there
        low = 2 if piece.contains_origin else 0
        sigma, _ = prog.sos_poly(sigma_degree, min_degree=low, name=f"sigma{suffix}")
        claim = -1.0 * W_dot - lam * W - sigma + sigma * zMz
        record = {"piece": piece.name, "taus": [], "multipliers": [], "tau2": False, "identity": f"piece{index}",
                  "outer_multiplier": f"sigma{suffix}"}
        for j, hs in enumerate(piece.halfspaces):
            degree = max(2, sigma_degree - hs.degree + (hs.degree % 2))
            tau, _ = prog.sos_poly(degree, min_degree=low, name=f"tau_{index}_{j}")
            claim = claim - tau * hs
            record.setdefault("halfspace_multipliers", []).append(f"tau_{index}_{j}")
        prog.add_sos(claim, name=f"piece{index}")
        identities.append(record)
    if loop.kappa_on_region:
        _kappa_on_outer_set(prog, loop.kappa_ref, zMz)
    if target == "x0":
        value = zero
        for i in range(n):
            for j in range(i, n):
                coefficient = W.diff(names[i]).diff(names[j]) * (0.5 if i == j else 1.0)
                value = value + prog.parameter(f"z0_{i}_{j}", 0.0) * coefficient
        prog.add_nonneg(1.0 - value, name="x0 in {W <= 1}")
    else:
        W_e = W.subs({v: 0.0 for v in names[:r]})
        eYe = _symmetric_parameters(prog, "Y", range(r, n), names, z)
        prog.add_sos(eYe - W_e, basis=linear_basis[r:], name="target in {W <= 1}")
    return CompositeProgram(loop, prog, W, W_handle, identities, False, target == "x0", target=target)


KAPPA_ON_OUTER = "kappa >= 0 on B"
"""The identity kappa_ref - t (1 - z'Mz) SOS of a composite whose kappa is >= 0 on a region only."""


def _kappa_on_outer_set(prog: SOSProgram, kappa_ref: Polynomial, zMz: Polynomial) -> None:
    """kappa_ref - t(z) (1 - z'Mz) SOS with t SOS: kappa_ref >= 0 on B = {z'Mz <= 1}, hence on {W <= 1} (inside B).

    For a kappa proved >= 0 on the zero-dynamics region {V <= rho} only (certify.synthesis.kappa_alternation,
    a regional user kappa): the barrier input mu = s^power kappa_ref(e) must be >= 0 wherever the closed loop
    goes, and {W <= 1} is forward invariant, so the S-procedure on B covers every trajectory the composite
    certifies. Linear in the decisions (M is a parameter, kappa_ref fixed numbers)."""
    top = max(kappa_ref.degree, 2)
    t, _ = prog.sos_poly(max(0, top + (top % 2) - 2), name="kappa_t")
    prog.add_sos(kappa_ref - t + t * zMz, name=KAPPA_ON_OUTER)


@dataclass(frozen=True)
class StepResult:
    gamma: float
    outcome: str
    detail: str
    solver_time: float
    wall_time: float
    solves: int
    certificate: dict | None = None

    def to_json(self) -> dict:
        return {"gamma": self.gamma, "outcome": self.outcome, "detail": self.detail,
                "solver_time": self.solver_time, "wall_time": self.wall_time, "solves": self.solves}


def decay_rate(loop: ClosedLoop, zd_decay: float, gamma: float) -> float:
    """lambda demanded at gamma: a fixed fraction of the slower of the zero dynamics and h's rates."""
    fraction = SATURATED_DECAY_FRACTION if loop.kappa_kind == "saturated-linear" else 0.05
    return fraction * min(zd_decay, gamma * min(loop.ratios))


def linearisation(loop: ClosedLoop, s: float) -> np.ndarray:
    n = len(loop.variables)
    flow = loop.flow_at(loop.pieces[0], s)
    return np.array([[float(f.diff(v).evaluate(np.zeros(n))) for v in loop.variables] for f in flow])


def _polynomial_settings(cp: CompositeProgram, s: float, lam: float, z0) -> tuple[list[dict], str | None]:
    """The outer ellipsoids B = {z'Mz <= 1} tried at one gamma, or the reason none can work."""
    loop = cp.loop
    n, r = len(loop.variables), loop.r
    J = linearisation(loop, s)
    shifted = J + 0.5 * lam * np.eye(n)
    worst = float(np.linalg.eigvals(shifted).real.max())
    if worst >= 0:
        return [], (f"the linearisation J at z = 0 has J + (lambda/2) I not Hurwitz (max real part {worst:.4g}): "
                    "no quadratic W has W' <= -lambda W near the equilibrium (a necessary condition), not solved")
    M0 = scipy.linalg.solve_continuous_lyapunov(shifted.T, -np.eye(n))
    M0 = 0.5 * (M0 + M0.T)
    shapes = []
    if cp.target == "x0":
        M0 = M0 / float(z0 @ M0 @ z0)
        if loop.kappa_on_region:
            shapes = _kappa_outer_shapes(loop, J, lam, z0)
    else:
        Y = cp.target_Y
        L = np.linalg.cholesky(np.linalg.inv(Y))
        M0 = M0 / float(np.linalg.eigvalsh(L.T @ M0[r:, r:] @ L).max())
    out = []
    # kappa-shaped B first: where kappa >= 0 is proved on a region only, M_lin's scales fail on kappa >= 0 on B
    for M1, c, label in shapes + [(M0, c, f"outer B = {{z'M_lin z <= {c:g}}}") for c in OUTER_GRID]:
        M = M1 / c
        setting = {f"M_{i}_{j}": float(M[i, j]) for i in range(n) for j in range(i, n)}
        if cp.target != "x0":
            Y = cp.target_Y
            setting.update({f"Y_{i}_{j}": float(Y[i - r, j - r]) for i in range(r, n) for j in range(i, n)})
        out.append(setting | {"_label": label, "_M": M, "_c": c})
    return out, None


def _kappa_outer_shapes(loop: ClosedLoop, J: np.ndarray, lam: float, z0: np.ndarray) -> list[tuple]:
    """Outer ellipsoids shaped by kappa >= 0 on B, for a kappa proved >= 0 on a region only (x0 target).

    The linearisation's shape M_lin (Lyapunov with Q = I) ignores where kappa < 0, so kappa - t (1 - z'Mz) SOS
    (``_kappa_on_outer_set``) fails on every scale of it long before the decrease does (nonlinear-spiral's V <->
    kappa alternation: gamma_min 6.845 with M_lin only, every solve below failing on that identity alone). One
    small SDP per gamma, linear in (N, t): kappa - t + z'Nz SOS (kappa >= 0 on {z'Nz <= t}), (J + (lambda/2) I)'N
    + N (J + (lambda/2) I) <= 0 (z'Nz decreases along the linearisation: a W-like shape), z0'Nz0 <= t (x0 in it),
    maximising t - z0'Nz0 (x0 deep inside). Returns (M, c, label) with M = N / z0'Nz0 (x0 on its unit level) and
    c over ``KAPPA_SHAPE_FRACTIONS`` of the largest scale t / z0'Nz0 the kappa identity allows, or [] when the SDP
    fails. Only the shape is chosen here: the composite's own identities are solved and checked as for M_lin."""
    names = loop.variables
    n = len(names)
    prog = SOSProgram(names, margin=GRAM_MARGIN, name="outer shape for kappa >= 0 on B")
    linear_basis = np.eye(n, dtype=np.int64)
    zNz, _ = prog.sos_poly(linear_basis, name="N")
    t = prog.scalar("t", nonneg=True)
    z = Polynomial.variables_of(names)
    shifted = J + 0.5 * lam * np.eye(n)
    flow = [sum((float(shifted[i, j]) * z[j] for j in range(n) if shifted[i, j]), Polynomial.zero(names))
            for i in range(n)]
    decrease = sum((zNz.diff(names[i]) * flow[i] for i in range(n)), Polynomial.zero(names))
    prog.add_sos(-1.0 * decrease, basis=linear_basis, name="N decreases along J")
    prog.add_sos(loop.kappa_ref - t + zNz, name="kappa >= 0 on {z'Nz <= t}")
    at_z0 = zNz.subs({v: float(x) for v, x in zip(names, z0)})  # affine in the decisions N
    prog.add_nonneg(t - at_z0, name="x0 in {z'Nz <= t}")
    prog.maximize(t - at_z0)
    result = prog.solve(time_limit=TIME_LIMIT)
    if not result.feasible:
        return []
    t_value = result.value(t)
    N = result.value(zNz)
    N = np.array([[float(N.diff(a).diff(b).evaluate(np.zeros(n))) * 0.5 for b in names] for a in names])
    level = float(z0 @ N @ z0)
    if not (level > 0 and t_value > level and np.all(np.linalg.eigvalsh(N) > 0)):
        return []
    largest = t_value / level
    scales = dict.fromkeys(max(1.0, f * largest) for f in KAPPA_SHAPE_FRACTIONS)  # in order, without repeats
    return [(N / level, c, f"outer B = {{z'M_kappa z <= {c:.4g}}} (kappa-shaped; kappa >= 0 up to {largest:.4g})")
            for c in scales]


def _region_settings(cp: CompositeProgram, tau2_grid: Sequence[float]) -> list[dict]:
    """The S-procedure settings of a saturated composite: tau2 times, per half-space product, c in PRODUCT_GRID."""
    products = [record["product"] for record in cp.identities if record.get("product")]
    out = []
    for c in (PRODUCT_GRID if products else (None,)):
        for t in tau2_grid:
            setting = {"tau2": t, "_label": f"tau2 = {t}" + (f", product c = {c:g}" if c else "")}
            for product in products:
                setting[product["c_parameter"]] = c
            out.append(setting)
    return out


def solve_at(cp: CompositeProgram, gamma: float, *, zd_decay: float, x0: np.ndarray | None,
             tau2_grid: Sequence[float] = TAU2_GRID, check: bool = True) -> StepResult:
    """Try to certify one gamma; three outcomes (certified / not certified / unknown)."""
    loop, prog = cp.loop, cp.prog
    s = gamma / loop.gamma_ref
    lam = decay_rate(loop, zd_decay, gamma)
    values = {param_name(k): s**k for k in loop.powers if k}
    values["lambda"] = lam
    z0 = None
    if cp.x0_constraint:
        z0 = loop.z_of_x(x0, gamma)
        n = len(z0)
        values.update({f"z0_{i}_{j}": float(z0[i] * z0[j]) * (1.0 if i == j else 1.0)
                       for i in range(n) for j in range(i, n)})
    prog.set_parameters(**values)
    if loop.polynomial and not loop.is_recast:
        grid, skip = _polynomial_settings(cp, s, lam, z0)
        if skip:
            return StepResult(gamma, NOT_CERTIFIED, skip, 0.0, 0.0, 0)
    elif cp.has_region:
        grid = _region_settings(cp, tau2_grid)
    else:
        grid = [{"_label": None}]
    started = time.perf_counter()
    solver_time, solves, saw_unknown, details = 0.0, 0, False, []
    for setting in grid:
        parameters = {k: v for k, v in setting.items() if not k.startswith("_")}
        if parameters:
            prog.set_parameters(**parameters)
        label = setting["_label"]
        tau2 = setting.get("tau2")
        result = prog.solve(time_limit=TIME_LIMIT)
        solves += 1
        solver_time += result.solve_time
        cp.solves += 1
        cp.timings.append({"gamma": gamma, "solver": result.solve_time, "wall": result.timings.get("total", None),
                           "build": result.build_time})
        if cp.first_solver_time is None:
            cp.first_solver_time = result.solve_time
        if result.status == "unknown":
            result = prog.solve(time_limit=2 * TIME_LIMIT, **TIGHT_OPTIONS)
            solves += 1
            solver_time += result.solve_time
            if result.status == "unknown":
                saw_unknown = True
                details.append(f"{label}: unknown (solver error: {result.message})" if "solver failed" in result.message
                               else f"{label}: unknown ({result.solver_status}: {result.message})")
                continue
        if not result.feasible:
            details.append(f"{label}: {result.status} ({result.solver_status})")
            continue
        data = _certificate_data(cp, result, gamma, lam, tau2, z0, setting)
        if check:
            independent = independent_check(loop, data)
            data["independent_check"] = independent
            if not independent["passed"]:
                saw_unknown = True
                details.append(f"{label}: the SOS certificate failed the independent check "
                               f"({independent['failure']})")
                continue
        return StepResult(gamma, CERTIFIED, label if label is not None else "feasible", solver_time,
                          time.perf_counter() - started, solves, data)
    outcome = UNKNOWN if saw_unknown else NOT_CERTIFIED
    return StepResult(gamma, outcome, "; ".join(details), solver_time, time.perf_counter() - started, solves)


def _certificate_data(cp: CompositeProgram, result, gamma: float, lam: float, tau2, z0, setting=None) -> dict:
    loop = cp.loop
    s = gamma / loop.gamma_ref
    names = loop.variables
    sos = result.certificate_data()
    exact_W = next((g["gram"] for g in (sos.get("exact") or {}).get("grams", []) if g["name"] == cp.W_handle.blocks[0].name),
                   None)
    # W is the exact Gram matrix when the rational rounding succeeded (its float copy for the numerics).
    P = np.array([[float(Fraction(v)) for v in row] for row in exact_W]) if exact_W else result.gram(cp.W_handle)[0]
    pieces = []
    for piece, record in zip(loop.pieces, cp.identities):
        pieces.append({"name": piece.name, "flow": [f.to_dict() for f in loop.flow_at(piece, s)],
                       "halfspaces": [h.to_dict() for h in piece.halfspaces], "contains_origin": piece.contains_origin,
                       "identity": record["identity"], "taus": record["taus"], "multipliers": record["multipliers"],
                       "tau2": record["tau2"], "outer_multiplier": record.get("outer_multiplier")})
        if record.get("halfspace_multipliers"):
            pieces[-1]["halfspace_multipliers"] = record["halfspace_multipliers"]
        if record.get("product"):
            product = record["product"]
            pieces[-1]["product"] = {"c": float(setting[product["c_parameter"]]), "L": product["L"],
                                     "identity": product["identity"]}
    rho = 1.0 if cp.has_region or loop.polynomial else None
    box = [g.to_dict() for g in loop.box_at(s)]
    if loop.is_recast:
        rho = largest_recast_sublevel(P, loop.box_at(s), names)
        rho = rho if np.isfinite(rho) else None  # no domain inequality bounds W: the identities are global
        for entry in pieces:
            entry["equality_multipliers"] = cp.identities[0]["equality_multipliers"]
            entry["denominator"] = True
    elif loop.box:
        rho = largest_sublevel_in_box(P, loop.box_at(s), names)
    data = {"gamma": gamma, "s": s, "lambda": lam, "tau2": tau2, "variables": list(names), "P": P.tolist(),
            "rho": rho, "pieces": pieces, "box": box, "z0": None if z0 is None else z0.tolist(),
            "P_exact": exact_W, "sos": sos,
            "sos_verification": result.verification.to_json() if result.verification else None}
    if loop.is_recast:
        data["recast"] = recast_certificate_data(cp, result)
        if loop.recast.kappa_square is not None:  # a feedback kappa_ref = c a^2 in y (certify.gamma.recast_loop)
            data["kappa_ref"] = loop.kappa_ref.to_dict()
            data["kappa_power"] = loop.kappa_power
            form = loop.recast.kappa_square
            data["recast"]["kappa_nonnegative"] = form | ({"root": form["root"].to_dict()} if "root" in form else {})
    if loop.polynomial and not loop.is_recast:
        data["outer"] = {"M": setting["_M"].tolist(), "scale": setting["_c"], "identity": "W >= z'Mz",
                         "meaning": "B = {z'Mz <= 1}: W - z'Mz SOS puts {W <= 1} inside B; the decrease identity holds "
                                    "with the multiplier sigma (1 - z'Mz), so W' <= -lambda W on B"}
        data["target"] = {"kind": cp.target, "Y": None if cp.target_Y is None else cp.target_Y.tolist(),
                          "identity": None if cp.target == "x0" else "target in {W <= 1}"}
        data["kappa_ref"] = loop.kappa_ref.to_dict()
        data["kappa_power"] = loop.kappa_power
        data["domain"] = _domain_report(loop, P, s)
        if loop.kappa_on_region:
            data["kappa_on_region"] = {"identity": KAPPA_ON_OUTER, "multiplier": "kappa_t"}
    return data


def _domain_report(loop: ClosedLoop, P: np.ndarray, s: float, samples: int = 4000) -> dict:
    """Sampled: the fraction of {W <= 1} inside the problem's domain bounds, and min kappa there."""
    n = len(loop.variables)
    rng = np.random.default_rng(5)
    L = np.linalg.cholesky(P)
    d = rng.normal(size=(samples, n))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    points = np.linalg.solve(L.T, (d * rng.uniform(0, 1, size=(samples, 1)) ** (1 / n)).T).T
    inside = np.ones(samples, dtype=bool)
    for lo, hi, _ in loop.domain:
        inside &= (laurent_value(lo, s, loop.variables).evaluate(points) >= 0)
        inside &= (laurent_value(hi, s, loop.variables).evaluate(points) >= 0)
    kappa_min = float(loop.kappa_ref.evaluate(points).min()) * s**loop.kappa_power
    if loop.kappa_kind == "saturated-polynomial":
        kappa_min = max(0.0, kappa_min)  # kappa = max(0, p)
    return {"bounds": [text for _, _, text in loop.domain], "fraction_inside_sampled": float(inside.mean()),
            "kappa_min_sampled": kappa_min, "samples": samples}
