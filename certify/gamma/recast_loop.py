"""The closed loop of trig / rational dynamics, recast exactly into polynomial variables y (angles as
(sin e, cos e - 1)) with the common denominator kept apart and proved positive by the program.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import sympy

from certify.analysis.normal_form import NormalForm
from certify.errors import CertifyError
from certify.gamma.loop import ClosedLoop, Piece, RecastData, S, laurent, z_of_x_map
from certify.sos import Polynomial

RECAST_FLOW_RESIDUAL = 1e-9


"""largest constant term of the recast flow at the equilibrium accepted as rounding of eta_e (dropped, noted)."""


def needs_recast(nf: NormalForm) -> bool:
    """Whether the internal dynamics are not polynomial in (xi, eta) (sin/cos, rational terms)."""
    exprs = nf.internal_x if nf.multi_input else nf.internal_xi
    symbols = [*nf.xi_symbols, *nf.eta_symbols] if not nf.multi_input else list(nf.states)
    for expr in exprs:
        expr = sympy.sympify(expr) if not isinstance(expr, sympy.Basic) else expr
        if expr.atoms(sympy.sin, sympy.cos, sympy.tan) or not expr.is_polynomial(*symbols):
            return True
    return False


def _split_powers(expr: sympy.Expr) -> dict[int, sympy.Expr]:
    groups: dict[int, list] = {}
    for term in sympy.Add.make_args(sympy.expand(expr)):
        coefficient, power = term.as_coeff_exponent(S)
        if S in coefficient.free_symbols:
            raise CertifyError(f"gamma enters the recast closed loop non-polynomially ({sympy.sstr(term)})")
        groups.setdefault(int(power), []).append(coefficient)
    return {k: sympy.Add(*v) for k, v in groups.items()}


def recast_closed_loop(nf: NormalForm, names, w, e, raw: list, box_states: dict, *, ratios, gamma_ref, eta_e, mu_e,
                        power, notes, kind: str = "constant", kappa: tuple | None = None,
                        exact_point: list | None = None, near: tuple | None = None) -> ClosedLoop:
    """The fixed-input closed loop recast exactly (certify.synthesis.recast), in y (RecastData's docstring).

    w' = s A_ref w is linear; eta' = q(eta, Gamma mu_e + D w) carries the sin/cos and rational
    terms. Each component (with s kept as a symbol) is written N / D; the distinct denominators,
    normalised to 1 at the equilibrium, are multiplied into one common denominator, which the
    composite program proves positive on the region before multiplying W' + lambda W <= 0 by it.

    ``kappa`` (a feedback kind): (kappa_ref(e), its form, kappa_ref as a float function of (eta, e)), the form
    from certify.gamma.closed_loop.nonnegative_by_form (in e): c a^2, or c0 + alpha sin + beta cos of one angle.
    The raw flows already carry mu = s^power kappa_ref(e) and its derivative along the flow, so only kappa
    (and a square's root) is recast here too; the composite stores them in y and the check proves
    kappa_ref >= 0 from them. A domain bound of a state becomes two inequalities x - lo >= 0, hi - x >= 0 here
    (x(y) is then affine when kappa is, so the region's exact in-domain test applies).

    ``exact_point``: the exact equilibrium eta_e (sympy numbers) the raw flows are shifted by, or None; with it
    the loop carries ``exact_flows`` (certify check's exact flow link, ``exact_recast_loop``). ``near``: without
    one, (a point near eta_e with exact sin/cos, certify.gamma.exact_point.circle_point or rest_circle_point; the
    raw flows and the states in z shifted by it[, a feedback kappa there]): ``exact_flows(require_rest=False)`` is
    then the loop rebuilt exactly there, not at rest (a Krawczyk-boxed equilibrium; its offset is kept apart by
    certify.certificate.exact_composite), or ``exact_flows()`` where it rests exactly (``_floats_at_rest``).

    Long because the recasting, the denominator bookkeeping and the arc/bound constraints share the recast variables and the substitution maps built at its start; split, each part would take them all.
    """
    import dataclasses

    from certify.synthesis.recast import recast

    r = len(w)
    coords = [*w, *e]
    coord_names = tuple(str(c) for c in coords)
    bounds_e: dict = {}
    angle_states = {}
    for state, (lo, hi) in nf.problem.bounds.items():
        solved = nf.inversion.solved[state]
        if solved in nf.eta_symbols:
            j = list(nf.eta_symbols).index(solved)
            bounds_e[e[j]] = (float(lo) - float(eta_e[j]), float(hi) - float(eta_e[j]))
            angle_states[state] = e[j]
    box_exprs = _box_expressions(nf, box_states, kappa is None)
    try:
        first = recast(list(raw), coords, bounds_e)  # which angles there are, and whether they also appear bare
        box_exprs = [(state, g, text) for state, g, text in box_exprs
                     if not (state in angle_states and angle_states[state] in first.angles
                             and angle_states[state] not in first.bare)]  # those are the arc constraints
        extras = [kappa[0]] + ([kappa[1]["root"]] if kappa[1]["form"] == "square" else []) if kappa else []
        rc = recast(list(raw) + [g for _, g, _ in box_exprs] + extras, coords, bounds_e)
    except CertifyError as error:
        raise CertifyError(f"the fixed-input closed loop cannot be recast exactly: {error}") from error
    angle_of = {x: pair for x, pair in rc.angles.items()}
    # y variables: w, then per eta coordinate either (sin, cos - 1[, bare angle]) or the coordinate itself
    y_syms, y_names, shift = [], [], {}
    angles = []
    for v in rc.variables:
        name = str(v)
        if any(v == c for _, c in angle_of.values()):
            name = f"{name}m1"  # cos - 1
            u = sympy.Symbol(name, real=True)
            shift[v] = u + 1
            y_syms.append(u)
        else:
            y_syms.append(v)
        y_names.append(name)
    for x, (sv, cv) in angle_of.items():
        angles.append((str(x), str(sv), f"{cv}m1"))
    y_names = tuple(y_names)
    sym_of = dict(zip(rc.variables, y_syms))

    def to_y(expr: sympy.Expr) -> sympy.Expr:
        return sympy.expand(expr.xreplace(shift).xreplace({v: sym_of[v] for v in rc.variables if v not in shift}))

    rcS = dataclasses.replace(rc, variables=rc.variables + (S,))
    derivatives = rc.time_derivatives(dict(zip(coords, raw)))
    parts = []
    for v in rc.variables:
        num, den = rcS.rewrite(derivatives[v])
        den_poly = sympy.Poly(den, S)
        if den_poly.degree() > 0:
            if len(den_poly.terms()) != 1:
                raise CertifyError(f"gamma enters a denominator of the closed loop ({sympy.sstr(den)})")
            (k,), coefficient = den_poly.terms()[0]
            num, den = num * S ** (-k), coefficient
        num, den = to_y(num), to_y(den)
        at0 = float(den.subs({y: 0 for y in y_syms})) if not den.is_number else float(den)
        if at0 == 0:
            raise CertifyError(f"a denominator of the recast closed loop vanishes at the equilibrium ({sympy.sstr(den)})")
        parts.append((sympy.expand(num / at0), sympy.expand(den / at0)))
    denominators: list[sympy.Expr] = []
    for _, den in parts:
        if den.is_number:
            continue
        p = Polynomial.from_sympy(den, y_syms)
        if not any(p.nterms == q.nterms and float(np.abs((p - q).coefficients).max(initial=0.0)) <= 1e-12
                   for q in (Polynomial.from_sympy(d, y_syms) for d in denominators)):
            denominators.append(den)
    common = sympy.Mul(*denominators) if denominators else sympy.Integer(1)
    flow, offset = [], 0.0
    for num, den in parts:
        if den.is_number:
            F = num * common / den
        else:
            match = next(d for d in denominators if float(np.abs((Polynomial.from_sympy(d, y_syms) -
                                                                  Polynomial.from_sympy(den, y_syms)).coefficients)
                                                          .max(initial=0.0)) <= 1e-12)
            F = num * sympy.Mul(*[d for d in denominators if d is not match])
        by_power = laurent(sympy.expand(F), y_syms, y_names)
        cleaned = {}
        for k, poly in by_power.items():
            constant = float(poly.evaluate(np.zeros(len(y_names))))
            scale = max(1.0, float(np.abs(poly.coefficients).max(initial=0.0)))
            if abs(constant) > RECAST_FLOW_RESIDUAL * scale:
                raise CertifyError(f"the recast closed loop does not vanish at the equilibrium ({constant:.3g}): "
                                   "eta_e is not accurate")
            offset = max(offset, abs(constant))
            cleaned[k] = poly - constant if constant else poly
        flow.append(cleaned)
    exact = exact_recast_loop(rcS, derivatives, to_y, y_syms, y_names, box_exprs, nf, angle_states, exact_point,
                              len(rc.inequalities), bool(rc.bare), kappa is None)
    moved = "no point near eta_e with exact sin/cos" if near is None else exact_recast_loop(
        rcS, rc.time_derivatives(dict(zip(coords, near[1]))), to_y, y_syms, y_names,
        [b for b in _box_expressions(nf, near[2], kappa is None) if (b[0], b[2]) in {(a, t) for a, _, t in box_exprs}],
        nf, angle_states, near[0], len(rc.inequalities), bool(rc.bare), kappa is None, rest=kappa is not None)
    rested = isinstance(exact, str) and not isinstance(moved, str) and _floats_at_rest(moved, near[0], eta_e)
    if rested:
        exact = (*moved[:3], f"the exact rest point eta_e = ({', '.join(map(sympy.sstr, near[0]))}) within 1e-9 of "
                 "the stored floats (sin and cos of 2 atan(t), t rational, are rational; the flow vanishes there "
                 "exactly), " + ("the exact mu_e" if kappa is None else "kappa read exactly"), *moved[4:])
    back = {sympy.Symbol(name, real=True): y for y, name in zip(y_syms, y_names)}
    if not isinstance(exact, str):  # store the exact loop's rounding (the float sums above cancel to ~1e-13 relative)
        flow, offset = [laurent(F.xreplace(back), y_syms, y_names) for F in exact[0][0]], 0.0
    elif not isinstance(moved, str):  # likewise, less its constant at the circle point (kept apart by the check)
        flow = [{k: poly - float(poly.evaluate(np.zeros(len(y_names)))) for k, poly in
                 laurent(F.xreplace(back), y_syms, y_names).items()} for F in moved[0][0]]
    denominator = Polynomial.from_sympy(sympy.expand(common), y_syms)
    equalities = tuple(Polynomial.from_sympy(to_y(g), y_syms) for g in rc.equalities)
    for g in equalities:
        if abs(float(g.evaluate(np.zeros(len(y_names))))) > 0:
            raise CertifyError("internal: a recast equality has a constant term in y")
    box, texts = [], []
    built = exact if not isinstance(exact, str) else moved if not isinstance(moved, str) else None
    for k, g in enumerate(rc.inequalities):  # arc constraints (and Taylor enclosures of bare angles): s-free
        if built is not None:  # the exact loop's rational arc (inside the domain's), as its float rounding
            g = built[1][k].xreplace(back)
        box.append({0: Polynomial.from_sympy(to_y(g) if built is None else g, y_syms)})
    texts += [n for n in rc.notes]
    for state, g, text in box_exprs:
        num, den = rcS.rewrite(g)
        if not den.is_number:
            raise CertifyError(f"the domain bound {text}, rewritten in the recast coordinates y of the composite "
                               f"certificate, has the non-constant denominator {sympy.sstr(den)} (the bound is "
                               "polynomial in x, but x(y) is not), so it cannot enter the SOS program")
        box.append(laurent(to_y(num / den), y_syms, y_names))
        texts.append(text)
    # the TRUE closed loop in the original coordinates (no recasting): for the independent check
    true_fn = sympy.lambdify([*coords, S], list(raw), modules="numpy")

    def true_flow(points: np.ndarray, s: float) -> np.ndarray:
        with np.errstate(all="ignore"):
            out = true_fn(*points.T, s)
        return np.column_stack([np.broadcast_to(np.asarray(v, dtype=float), (len(points),)) for v in out])

    recast_notes = tuple(rc.notes) + (
        (f"the recast flow's constant terms (max {offset:.1e}, the rounding of the numerically computed eta_e) were "
         "dropped: the certificate is for the equilibrium exactly at eta_e",) if offset else ()) + (
        f"exact recasting (certify.synthesis.recast): y = ({', '.join(y_names)}), flow = F / D with D = "
        f"{sympy.sstr(sympy.expand(common))} proved positive on the region (no Taylor truncation"
        + (", except recast.py's sound enclosures of bare angles" if rc.bare else "") + ")",)
    kappa_y, square = None, None
    if kappa is not None:
        # at an exact rest point found near the floats, kappa there (its exact form's rounding, as the flow's)
        kappa_y = _recast_polynomial(rcS, to_y, near[3] if rested and len(near) > 3 else kappa[0], y_syms, "kappa")
        form = kappa[1]
        if form["form"] == "square":
            square = {"form": "square", "c": float(form["c"]),
                      "root": _recast_polynomial(rcS, to_y, form["root"], y_syms, "root of kappa")}
        else:
            (pair,) = [(sv, cv) for x, sv, cv in angles if x == str(form["angle"])]
            square = {"form": "circle-affine", "angle": [str(form["angle"]), *pair]}
    data = RecastData(coord_names, tuple(angles), {str(k): v for k, v in bounds_e.items()}, equalities, denominator,
                      true_flow, (tuple(coords), tuple(raw)), recast_notes, square)
    z_plain = z_of_x_map(nf, ratios, gamma_ref, eta_e, power, kappa[2] if kappa is not None else lambda eta0, ee: mu_e)

    def z_of_x(x: np.ndarray, gamma: float) -> np.ndarray:
        return recast_y(data, y_names, z_plain(x, gamma)[None, :])[0]

    piece_name = "fixed input (recast)" if kappa is None else f"{kind} kappa (recast)"
    pieces = (Piece(piece_name, tuple(flow), (), True, False),)
    powers = sorted({k for f in flow for k in f} | {k for g in box for k in g})
    notes = list(notes) + list(recast_notes) + [("fixed input" if kappa is None else f"{kind} kappa >= 0 by its form")
                                                 + ", recast closed loop: W = y'Py in the recast variables y (sin/cos of the "
                           "angles on the circle), W' <= -lambda W multiplied by the positive denominator and "
                           "certified on the domain (arc constraints, bounds) and the circle by the S-procedure"]
    def exact_flows(require_rest: bool = True):
        return exact if require_rest or not isinstance(exact, str) else moved

    return ClosedLoop(y_names, r, pieces, tuple(box), tuple(texts), gamma_ref, ratios, eta_e, kind, power, mu_e,
                      None, nf.internal_sees_only_h, tuple(notes), z_of_x, tuple(powers), (), kappa_y, data,
                      exact_flows=exact_flows)


def exact_recast_loop(rcS, derivatives, to_y, y_syms, y_names, box_exprs, nf, angle_states, exact_point,
                      n_arcs: int, bare: bool, fixed_input: bool, rest: bool = True):
    """The recast loop of ``recast_closed_loop`` with every number exact (issue 14's flow link), or why not (a str):
    (flows (one piece), box, half-spaces ((),), how, denominator), sympy in (y, S) with y as real Symbols named
    ``y_names``. The same steps as the float loop, but each N / D is normalised by D's exact value at the
    equilibrium (a rational: sin/cos of the exact eta_e = 2 atan(t) are rational), equal denominators are matched
    exactly, the flow must vanish exactly at y = 0 (no dropped constants), and each arc constraint
    sin(m) s + cos(m) c >= cos(w) (m, w from the problem's bounds and the exact eta_e; transcendental in general) is
    replaced by ``rational_arc``'s rational one inside it; the 6th entry lists the arcs (box index, state, lo, hi,
    the angle's exact shift, s and c - 1 names) for certify.certificate.recast_arcs, the 7th the exact shift itself
    (certify.certificate.x0_recast). ``rest=False``:
    ``exact_point`` is a point near the equilibrium (no rest point), so the flow need not vanish; a feedback kappa
    is rebuilt only at a rest point (``rest=True``)."""
    if exact_point is None:
        return "no exact equilibrium shift (a float eta_e: sin and cos of a nonzero rational are transcendental)"
    if bare:
        return "a bare angle (its Taylor enclosure has a float remainder)"
    if not fixed_input and not rest:
        return "a feedback kappa on a recast loop off its rest point (not rebuilt exactly)"
    named = {y: sympy.Symbol(name, real=True) for y, name in zip(y_syms, y_names)}

    def exact_y(expr):
        return sympy.expand(to_y(expr)).xreplace(named)

    parts = []
    for v in rcS.variables[:-1]:
        num, den = rcS.rewrite(derivatives[v])
        den_poly = sympy.Poly(den, S)
        if den_poly.degree() > 0:
            (k,), coefficient = den_poly.terms()[0]
            num, den = num * S ** (-k), coefficient
        num, den = exact_y(num), exact_y(den)
        at0 = den.subs({y: 0 for y in named.values()})
        if not at0.is_Rational or at0 == 0:
            return f"a denominator's value at the equilibrium is not a non-zero rational ({sympy.sstr(at0)})"
        parts.append((sympy.expand(num / at0), sympy.expand(den / at0)))
    denominators: list[sympy.Expr] = []
    for _, den in parts:
        if not den.is_number and not any(sympy.expand(den - d) == 0 for d in denominators):
            denominators.append(den)
    flow = []
    for num, den in parts:
        others = [d for d in denominators if den.is_number or sympy.expand(d - den) != 0]
        F = sympy.expand(num * sympy.Mul(*others) / (den if den.is_number else 1))
        if rest and sympy.expand(F.subs({y: 0 for y in named.values()})) != 0:
            return "the exactly recast flow does not vanish at the equilibrium"
        flow.append(F)
    order = list(rcS.angles)  # the arcs in the recast's order of its angles
    arcs = sorted((order.index(e_j), state, e_j) for state, e_j in angle_states.items() if e_j in rcS.angles)
    arcs = [(state, e_j) for _, state, e_j in arcs
            if sympy.Rational(nf.problem.bounds[state][1]) - sympy.Rational(nf.problem.bounds[state][0]) < 2 * sympy.pi]
    box = [rational_arc(nf, state, e_j, exact_point, named) for state, e_j in arcs]
    if len(box) != n_arcs:
        return "the arc constraints do not match the recast's inequalities"
    records = tuple((k, state, *(sympy.Rational(v) for v in nf.problem.bounds[state]),
                     exact_point[list(nf.eta_symbols).index(nf.inversion.solved[state])], f"s_{e_j}", f"c_{e_j}m1")
                    for k, (state, e_j) in enumerate(arcs))
    for _, g, _ in box_exprs:
        num, den = rcS.rewrite(g)
        box.append(exact_y(num / den))
    denominator = sympy.expand(sympy.Mul(*denominators)) if denominators else sympy.Integer(1)
    how = "the exact equilibrium shift (sin/cos of eta_e exact), the exact mu_e" if rest else \
        "a rational point on the circle near the float eta_e (angles 2 atan(t), t rational), mu_e read exactly"
    return (tuple(flow),), tuple(box), ((),), how, denominator, records, tuple(exact_point)


def _floats_at_rest(moved: tuple, point: list, eta_e) -> bool:
    """Whether the loop rebuilt exactly at the circle point ``point`` is at rest there and the stored floats of eta_e
    are within 1e-9 of ``point`` (as certify.gamma.exact_point.exact_shift's rational solutions; an angle at 0 =
    2 atan(0), or 2 atan(1/3) = atan(3/4) for a user kappa's equilibrium): ``point`` is then an exact equilibrium
    although no exact solver found one (a designed multi-input policy, a feedback kappa)."""
    if any(abs(float(x) - float(v)) > 1e-9 * max(1.0, abs(float(v))) for v, x in zip(eta_e, point)):
        return False
    return all(sympy.expand(F.subs({y: 0 for y in F.free_symbols - {S}})) == 0 for F in moved[0][0])


def _box_expressions(nf, box_states: dict, fixed_input: bool) -> list:
    """(state, g, text) per domain bound: (x - lo)(hi - x) >= 0 for a fixed input, else x - lo >= 0 and hi - x >= 0."""
    out = []
    for state, x_expr in box_states.items():
        lo, hi = nf.problem.bounds[state]
        if fixed_input:
            out.append((state, (x_expr - lo) * (hi - x_expr), f"{sympy.sstr(lo)} <= {state} <= {sympy.sstr(hi)}"))
        else:
            out += [(state, x_expr - lo, f"{state} >= {sympy.sstr(lo)}"),
                    (state, hi - x_expr, f"{state} <= {sympy.sstr(hi)}")]
    return out


ARC_MARGIN = sympy.Rational(1, 2**40)
"""How much the rational arc constraint's constant exceeds cos(w) (~9e-13): the arc it carves lies strictly inside the
domain's (certify.certificate.recast_arcs proves it), though its coefficients are rounded from sin(m), cos(m)."""


def rational_arc(nf, state, e_j, exact_point, named) -> sympy.Expr:
    """An arc constraint with rational coefficients inside the domain's arc (issue 14): synthesis.recast's
    sin(m) s + cos(m) c - cos(w) (m, w from the problem's bounds shifted by the exact point, c = (cos - 1) + 1) has
    transcendental constants in general; here sin(m), cos(m) are rounded to 2^-120 and cos(w) rounded up to 2^-120
    plus ARC_MARGIN, so {g >= 0} on the circle is an arc within |e - m| <= w (certify check proves that with
    outward-rounded intervals, certify.certificate.recast_arcs)."""
    import mpmath

    from certify.analysis.enclosure import exact_of

    lo, hi = (sympy.Rational(v) for v in nf.problem.bounds[state])
    j = list(nf.eta_symbols).index(nf.inversion.solved[state])
    m, w = (lo + hi) / 2 - exact_point[j], (hi - lo) / 2
    s_var = sympy.Symbol(f"s_{e_j}", real=True)
    s_y, cm1 = named.get(s_var, s_var), sympy.Symbol(f"c_{e_j}m1", real=True)
    with mpmath.workdps(60):
        def rounded(expr, up: bool = False) -> sympy.Rational:
            value = exact_of(mpmath.mpf(sympy.N(expr, 60)) * 2**120)
            whole = -((-value.numerator) // value.denominator) if up else round(value)
            return sympy.Rational(int(whole), 2**120)
        a, b = rounded(sympy.sin(m)), rounded(sympy.cos(m))
        k = rounded(sympy.cos(w), up=True)
    return sympy.expand(a * s_y + b * (cm1 + 1) - k - ARC_MARGIN)


def _recast_polynomial(rcS, to_y, expr: sympy.Expr, y_syms, what: str) -> Polynomial:
    """An s-free expression of the closed loop's coordinates as a polynomial in y (its recast must be polynomial)."""
    num, den = rcS.rewrite(expr)
    if not den.is_number:
        raise CertifyError(f"the {what} has the denominator {sympy.sstr(den)} after recasting")
    return Polynomial.from_sympy(to_y(num / den), y_syms)


def recast_y(recast: RecastData | dict, y_names: Sequence[str], coords: np.ndarray) -> np.ndarray:
    """y (N, n_y) of original closed-loop coordinates (N, n_c): sin, cos - 1 of the angles, the rest as they are."""
    if isinstance(recast, dict):
        coordinates, angles = recast["coordinates"], [tuple(a) for a in recast["angles"]]
    else:
        coordinates, angles = recast.coordinates, recast.angles
    column = {name: coords[:, i] for i, name in enumerate(coordinates)}
    for x, sv, cv in angles:
        column[sv] = np.sin(column[x])
        column[cv] = np.cos(column[x]) - 1.0
    return np.column_stack([column[name] for name in y_names])


def recast_y_dot(recast: RecastData | dict, y_names: Sequence[str], coords: np.ndarray,
                 coords_dot: np.ndarray) -> np.ndarray:
    """d/dt y from the coordinates and their derivatives (chain rule through sin and cos)."""
    if isinstance(recast, dict):
        coordinates, angles = recast["coordinates"], [tuple(a) for a in recast["angles"]]
    else:
        coordinates, angles = recast.coordinates, recast.angles
    column = {name: coords_dot[:, i] for i, name in enumerate(coordinates)}
    value = {name: coords[:, i] for i, name in enumerate(coordinates)}
    for x, sv, cv in angles:
        column[sv] = np.cos(value[x]) * column[x]
        column[cv] = -np.sin(value[x]) * column[x]
    return np.column_stack([column[name] for name in y_names])
