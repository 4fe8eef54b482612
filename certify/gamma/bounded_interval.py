"""Admissible gammas on whole intervals, not only at grid points (linear system, constant kappa, one input).

At a grid gamma certify/gamma/bounded.py proves x0 in {W <= rho_u(gamma)} for a composite W = z'Pz.
For a linear system everything in that argument is a rational function of s = gamma / gamma_ref:
in the loop's coordinates z = (w, e) (phi = Gamma kappa_gamma + D(s) w, eta = eta_e + e) the closed
loop under the min-phase law u = (kappa_gamma - a(x)) / b is z' = A(s) z, its input is
u = u_0(s) + g(s)'z, and x0 sits at z0(s). So one fixed P > 0 proves every s of an interval [s_lo, s_hi] at once when,
for all s in it,

* M(s) = -(A(s)'P + P A(s)) > 0: its leading principal minors (polynomials in s) are > 0 (Sylvester),
  so z'Pz decreases, {W <= rho} is invariant for every rho, and A(s) is Hurwitz (the loop converges);
* lo < u_0(s) < hi, and for every finite side c of U: (c - u_0(s))^2 - W(z0(s)) g(s)'P^-1 g(s) > 0, i.e.
  W(z0) < rho_u(s) (x0 inside the part of {W <= rho_u} where the law's input stays in U).

Each condition is a rational function of s; it is > 0 on [s_lo, s_hi] iff its numerator and
denominator have no real root there (Sturm, sympy's exact ``count_roots`` with rational ends) and
it is > 0 at the midpoint: a proof in exact arithmetic, no solver. Between two admissible grid gammas the
interval is covered by pieces that use the P of one of its two ends (halving a piece where neither
works); above the largest admissible grid gamma the P found there is pushed as far as the
conditions hold (bisection over rationals towards the next grid gamma), which sharpens gamma_max.
certify check redoes every piece with this module's exact functions, from the problem text and the
stored P (certify/certificate/bounded_full_state.py).
"""

from __future__ import annotations

import sympy

from certify.analysis.normal_form import NormalForm, cascade
from certify.gamma.exact_point import exact_shift
from certify.gamma.loop import ClosedLoop

S = sympy.Symbol("s", positive=True)
SPLIT_DEPTH = 3
"""How many times a piece between two grid gammas is halved before the gap is left unproved."""
EXTEND_STEPS = 8
"""Bisection steps that push the largest admissible grid gamma towards the next grid gamma."""


def _rational(value) -> sympy.Rational:
    from fractions import Fraction

    return value if isinstance(value, sympy.Rational) else sympy.Rational(Fraction(float(value)))


def symbolic_loop(nf: NormalForm, loop: ClosedLoop) -> tuple[sympy.Matrix, sympy.Expr, sympy.Matrix, sympy.Matrix]:
    """(A(s), u_0(s), g(s), z0(s)) exactly, s = gamma / gamma_ref a symbol (module docstring)."""
    (u,) = nf.problem.inputs
    r = nf.relative_degree
    cas = cascade([_rational(c) * _rational(loop.gamma_ref) * S for c in loop.ratios])
    D = sympy.diag(*[S**i for i in range(r)])
    eta_point, mu_value, _ = exact_shift(nf, loop.eta_e, loop.mu_e)
    eta_point = [_rational(v) if isinstance(v, sympy.Float) else v for v in eta_point]
    kappa = S**loop.kappa_power * (_rational(mu_value) if isinstance(mu_value, sympy.Float) else mu_value)
    states = list(nf.problem.states)
    # z(x): w = D^-1 (T xi(x) - Gamma kappa), e = eta(x) - eta_e
    xi_x = sympy.Matrix(nf.xi)
    z_of_x = list(D.inv() * (cas.T * xi_x - cas.Gamma * kappa)) + [e - p for e, p in zip(nf.eta, eta_point)]
    a = nf.lie_derivatives[r] + sum((k * xi for k, xi in zip(cas.k, nf.xi)), sympy.Integer(0))
    law = (kappa - a) / nf.LgLf[0]  # u(x) with mu(x, u) = kappa_gamma
    flow = nf.problem.f + nf.problem.g * sympy.Matrix([law])
    z_dot = sympy.Matrix(z_of_x).jacobian(states) * flow
    z = [sympy.Symbol(name, real=True) for name in loop.variables]
    w, e = sympy.Matrix(z[:r]), z[r:]
    xi = dict(zip(nf.xi_symbols, cas.T.inv() * (cas.Gamma * kappa + D * w)))
    eta = dict(zip(nf.eta_symbols, [p + ej for p, ej in zip(eta_point, e)]))
    x = {state: expr.subs(xi).subs(eta) for state, expr in nf.inversion.solved.items()}
    A = sympy.Matrix([[sympy.cancel(sympy.diff(sympy.expand(row.subs(x)), zj)) for zj in z] for row in z_dot])
    u_z = sympy.expand(law.subs(x))
    u0, g = sympy.cancel(u_z.subs({v: 0 for v in z})), sympy.Matrix([sympy.cancel(sympy.diff(u_z, v)) for v in z])
    x0 = {state: _rational(v) for state, v in zip(states, nf.problem.x0)}
    z0 = sympy.Matrix([sympy.cancel(sympy.expand(v.subs(x0))) for v in z_of_x])
    return A, u0, g, z0


def conditions(loop_s, box, P: sympy.Matrix) -> list[tuple[str, sympy.Expr]]:
    """The rational functions of s that must be > 0 on a piece proved with P (module docstring)."""
    A, u0, g, z0 = loop_s
    M = -(A.T * P + P * A)
    out = [(f"minor {i + 1} of -(A'P + PA)", sympy.cancel(M[:i + 1, :i + 1].det())) for i in range(M.shape[0])]
    low, high = box
    spread = sympy.cancel((g.T * P.inv() * g)[0, 0])
    W0 = sympy.cancel((z0.T * P * z0)[0, 0])
    for name, side in (("lo", low), ("hi", high)):
        if side.is_finite:
            out.append((f"u_0 strictly inside U ({name} side)", sympy.cancel(u0 - side if name == "lo" else side - u0)))
            out.append((f"W(z0) < rho_u ({name} side)", sympy.cancel((side - u0) ** 2 - W0 * spread)))
    return out


def positive_on(expr: sympy.Expr, lo: sympy.Rational, hi: sympy.Rational) -> bool:
    """expr(s) > 0 for every s in [lo, hi] (lo > 0): no root of its numerator or denominator there, > 0 inside."""
    numerator, denominator = sympy.fraction(sympy.cancel(sympy.together(expr)))
    for part in (numerator, denominator):
        poly = sympy.Poly(part, S)
        if poly.is_zero or (poly.degree() > 0 and poly.count_roots(lo, hi) > 0):
            return False
    return bool(expr.subs(S, (lo + hi) / 2) > 0)


def piece_holds(loop_s, box, P: sympy.Matrix, lo, hi) -> list[str]:
    """The conditions that fail on [lo, hi] with P (empty: the piece is proved)."""
    return [name for name, expr in conditions(loop_s, box, P) if not positive_on(expr, lo, hi)]


Candidate = tuple[float, sympy.Matrix]
"""(the gamma at which a W = z'Pz was searched, its exact P)."""


def cover(loop_s, box, lo: sympy.Rational, hi: sympy.Rational, candidates: list[Candidate], search,
          depth: int = 0) -> list[dict] | None:
    """Pieces covering [lo, hi] in s, each {"s": [a, b], "found_at", "P"} proved with one P (None: a gap).

    The candidates are tried on the whole piece; then (``search``, once per piece: s -> Candidate or
    None) a P searched at its midpoint; then the two halves, down to SPLIT_DEPTH halvings."""
    for found_at, P in candidates:
        if not piece_holds(loop_s, box, P, lo, hi):
            return [{"s": [lo, hi], "found_at": found_at, "P": P}]
    if depth >= SPLIT_DEPTH:
        return None
    middle = (lo + hi) / 2
    fresh = search(middle) if search is not None and depth == 0 else None
    if fresh is not None:
        candidates = [fresh, *candidates]
        if not piece_holds(loop_s, box, fresh[1], lo, hi):
            return [{"s": [lo, hi], "found_at": fresh[0], "P": fresh[1]}]
    left = cover(loop_s, box, lo, middle, candidates, search, depth + 1)
    right = cover(loop_s, box, middle, hi, candidates, search, depth + 1) if left is not None else None
    return None if left is None or right is None else left + right


def positive_definite(P: sympy.Matrix) -> bool:
    """P > 0 exactly (Sylvester: every leading principal minor > 0)."""
    return all(P[:i + 1, :i + 1].det() > 0 for i in range(P.shape[0]))


def extend(loop_s, box, P: sympy.Matrix, lo: sympy.Rational, limit: sympy.Rational) -> sympy.Rational:
    """The largest s found in [lo, limit) (bisection, EXTEND_STEPS) with the conditions proved on [lo, s]."""
    good, bad = lo, limit
    for _ in range(EXTEND_STEPS):
        middle = (good + bad) / 2
        if not piece_holds(loop_s, box, P, lo, middle):
            good = middle
        else:
            bad = middle
    return good


def exact_P(step: dict) -> sympy.Matrix:
    """The exact P of a grid step's composite W = z'Pz."""
    return sympy.Matrix([[sympy.Rational(v) for v in row] for row in step["composite"]["P_exact"]])


def continuum(nf: NormalForm, loop: ClosedLoop, box, steps: list[dict], run: list[int], search=None) -> dict | None:
    """The ``continuum`` record: contiguous pieces from the smallest claimed grid gamma on (module docstring).

    Each gap between consecutive admissible grid gammas is covered with their P's (and one searched at
    its midpoint by ``search``: s -> (gamma, P) or None); when every gap is, the largest one's P is
    pushed towards the next grid gamma, then once more with the better of two P's searched beyond. None: nothing proved
    beyond the grid points.
    """
    ref = _rational(loop.gamma_ref)
    loop_s = symbolic_loop(nf, loop)
    P = {i: exact_P(steps[i]) for i in run if positive_definite(exact_P(steps[i]))}
    safe_search = None if search is None else lambda s: _positive(search(s))
    pieces: list[dict] = []
    reach = run[0]
    for i, j in zip(run, run[1:]):
        if i not in P or j not in P:
            break
        got = cover(loop_s, box, _rational(steps[i]["gamma"]) / ref, _rational(steps[j]["gamma"]) / ref,
                    [(steps[i]["gamma"], P[i]), (steps[j]["gamma"], P[j])], safe_search)
        if got is None:
            break
        pieces, reach = pieces + got, j
    if reach == run[-1] and reach in P:
        pieces += _beyond(loop_s, box, ref, steps, reach, P[reach], safe_search)
    if not pieces:
        return None
    return {"interval": [sympy.sstr(ref * pieces[0]["s"][0]), sympy.sstr(ref * pieces[-1]["s"][1])],
            "pieces": [{"gamma": [sympy.sstr(ref * a) for a in piece["s"]], "found_at": piece["found_at"],
                        "P_exact": [[sympy.sstr(v) for v in row] for row in piece["P"].tolist()]}
                       for piece in pieces]}


def _positive(candidate: Candidate | None) -> Candidate | None:
    return candidate if candidate is not None and positive_definite(candidate[1]) else None


def _beyond(loop_s, box, ref, steps: list[dict], reach: int, P: sympy.Matrix, search) -> list[dict]:
    """Pieces above the largest admissible grid gamma: its P pushed up, then the better of two P's searched beyond."""
    last = _rational(steps[reach]["gamma"]) / ref
    limit = _rational(steps[reach + 1]["gamma"]) / ref if reach + 1 < len(steps) else 2 * last
    pieces = []
    top = extend(loop_s, box, P, last, limit)
    if top > last:
        pieces.append({"s": [last, top], "found_at": steps[reach]["gamma"], "P": P})
    best = None
    for point in ((top + (limit - top) / 16), (top + limit) / 2) if search is not None else ():
        fresh = search(point)  # a W steered just above top, or half way to the next grid gamma
        higher = extend(loop_s, box, fresh[1], top, limit) if fresh is not None else top
        if higher > top and (best is None or higher > best["s"][1]):
            best = {"s": [top, higher], "found_at": fresh[0], "P": fresh[1]}
    return pieces + ([best] if best else [])


def check_pieces(nf: NormalForm, loop: ClosedLoop, box, record: dict) -> list[str]:
    """Every stored piece re-proved with its own exact P (P > 0 and the conditions on the whole piece), the
    pieces tiling the stored interval; the failures (empty: the continuum claim holds)."""
    ref = _rational(loop.gamma_ref)
    loop_s = symbolic_loop(nf, loop)
    failures = []
    pieces = record["pieces"]
    ends = [[sympy.Rational(v) for v in piece["gamma"]] for piece in pieces]
    interval = [sympy.Rational(v) for v in record["interval"]]
    if not pieces or ends[0][0] != interval[0] or ends[-1][1] != interval[1] or any(
            a[1] != b[0] for a, b in zip(ends, ends[1:])) or any(lo >= hi or lo <= 0 for lo, hi in ends):
        failures.append("the pieces do not tile the interval")
    for piece, (lo, hi) in zip(pieces, ends):
        P = sympy.Matrix([[sympy.Rational(v) for v in row] for row in piece["P_exact"]])
        if P.shape != (len(loop.variables),) * 2 or P != P.T or not positive_definite(P):
            failures.append(f"piece {piece['gamma']}: P is not a symmetric positive definite matrix of the loop's size")
            continue
        failures += [f"piece {piece['gamma']}: {name}" for name in piece_holds(loop_s, box, P, lo / ref, hi / ref)]
    return failures
