"""The V <-> kappa alternation: a designed feedback kappa and a quadratic V searched in turn (bilinear search).

The positive-feedback certificate of certify.synthesis.feedback keeps the designed square
kappa = (2 mu_e - K e)^2 / (4 mu_e) and the linearisation's V, and the region-of-attraction bisection
then finds a small {V <= rho}. kappa enters the decrease condition linearly when the zero dynamics are
affine in mu (eta' = a(eta) + b(eta) mu), so with V fixed the search over kappa is convex, and so is the
search over V with kappa and the multipliers fixed. The alternation (as ROA and CLF/CBF tools do:
Topcu-Packard-Seiler, Drake) repeats, in w = eta - eta_e:

1. **kappa step** (V fixed): the largest rho (bisected, capped so {V <= rho} lies in the domain) for which
   some kappa(w) = mu_e + (terms of degree 1..``kappa_degree``), SOS multipliers r (r(0) = 0), t, s_i make

       -grad V . (a + b kappa) - eps |w|^2 - r (rho - V)          SOS   (decrease on {V <= rho})
       kappa - t (rho - V) - sum_i s_i g_i                          SOS   (kappa >= 0 on {V <= rho} in the domain)

   (kappa(0) = mu_e keeps the equilibrium eta_e);
2. **V step** (kappa, r and t fixed): a new quadratic V, normalised so that the region is {V <= 1}, with
   V - eps|w|^2 SOS, the two conditions above at rho = 1 (multipliers r, t rho: the last V / rho is
   feasible when rho <= 1), minimising trace(P), so the next kappa step starts from a rounder region.

The loop starts at up to ``CANDIDATES`` equilibria of the mu grid, each from the LQR gain of its
linearisation (mu_e is not searched: it fixes eta_e, and a larger mu_e leaves more room for kappa >= 0).
Each kappa step's region volume (rho^(n/2) / sqrt(det P)) enters a monotone record: a step that does not
grow it by ``GROWTH`` ends the loop, as does the budget (``kappa_alternations`` rounds, ``alternation_time``
seconds of the [synthesis] settings). Progress (level, volume, seconds, whether the target eta(x0) is
inside) is printed per round. The region that contains eta(x0), else the largest, is kept when it beats
the designed square's. The result is an ordinary positive-feedback certificate: certify.synthesis.feedback
rebuilds it for the final (kappa, V) (the region-of-attraction identity, kappa >= 0 on the region by
certify.synthesis.region_kappa, the checks on the true dynamics), and ``certify check`` re-proves it with
the same checkers.

The default escalates by itself (issue 15 items 2 and 7): with ``kappa_alternations`` unset, the alternation
runs (``AUTO_KAPPA_ALTERNATIONS`` rounds within ``alternation_time``) only when the designed square's
certificate does not contain eta(x0) or none was found, and the certificate's notes say why and what it gave;
an explicit 0 keeps the designed square, as before (``escalated_feedback``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import sympy

from certify.sos import Polynomial, SOSProgram
from certify.synthesis.alternation import quadratic_P, volume

GROWTH = 0.01
EPSILON = 1e-3
GRAM_MARGIN = 1e-6
SOLVE_LIMIT = 20.0
DOUBLINGS = 12
BISECTIONS = 8


@dataclass(frozen=True)
class Plant:
    """The zero dynamics w' = a(w) + b(w) (mu - mu_e) in w = eta - eta_e (a(0) = 0: a is the flow under mu_e
    without the rounding residue of eta_e), with the domain inequalities g_i(w) >= 0."""

    names: tuple[str, ...]
    a: tuple[Polynomial, ...]
    b: tuple[Polynomial, ...]
    mu_e: float
    inequalities: tuple[Polynomial, ...]


@dataclass(frozen=True)
class Step:
    """One kappa step's result: the level, the kappa (in w) and the multipliers r, t (numeric)."""

    rho: float
    kappa: Polynomial
    r: Polynomial
    t: Polynomial


def affine_plant(q, eta, mu, eta_e, mu_e: float, inequalities) -> Plant | None:
    """``Plant`` of the polynomial zero dynamics q(eta, mu) shifted to w = eta - eta_e; None unless q is
    polynomial in eta and affine in mu (then the kappa step is convex)."""
    names = tuple(f"w{i + 1}" for i in range(len(eta)))
    w = [sympy.Symbol(n, real=True) for n in names]
    shift = {s: wi + sympy.Float(float(c)) for s, wi, c in zip(eta, w, eta_e)}
    a, b = [], []
    for qi in q:
        expanded = sympy.expand(qi)
        if sympy.diff(expanded, mu, 2) != 0 or not expanded.is_polynomial(*eta, mu):
            return None
        slope = sympy.diff(expanded, mu)
        a_i = Polynomial.from_sympy(sympy.expand(expanded.subs(mu, sympy.Float(float(mu_e))).subs(shift)), w)
        constant = float(a_i.evaluate(np.zeros(len(names))))
        if abs(constant) > 1e-8 * max(1.0, float(np.abs(a_i.coefficients).max(initial=0.0))):
            return None  # eta_e is not an equilibrium under mu_e
        a.append(a_i - constant if constant else a_i)
        b.append(Polynomial.from_sympy(sympy.expand(slope.subs(shift)), w))
    return Plant(names, tuple(a), tuple(b), float(mu_e), tuple(inequalities))


def closed_flow(plant: Plant, kappa: Polynomial) -> list[Polynomial]:
    """F = a + b (kappa - mu_e): the closed loop in w (kappa(0) = mu_e, so F(0) = 0 exactly)."""
    deviation = kappa - float(kappa.evaluate(np.zeros(len(plant.names))))
    return [a_i + b_i * deviation for a_i, b_i in zip(plant.a, plant.b)]


def _norm2(names) -> Polynomial:
    return sum((x * x for x in Polynomial.variables_of(names)), Polynomial.zero(names))


def _v_dot(V: Polynomial, flow, names) -> Polynomial:
    return sum((V.diff(m) * f for m, f in zip(names, flow)), Polynomial.zero(names))


def kappa_program(plant: Plant, V: Polynomial, degree: int):
    """Step 1's program for a fixed V with the level rho as a parameter: (program, kappa, r, t)."""
    names = plant.names
    prog = SOSProgram(names, margin=GRAM_MARGIN, name="alternation: kappa for a fixed V")
    rho = prog.parameter("rho", 1.0)
    deviation = prog.free_poly(degree, min_degree=1, name="kappa")
    kappa = plant.mu_e + deviation
    flow = [a_i + b_i * deviation for a_i, b_i in zip(plant.a, plant.b)]
    top = max([f.degree for f in flow] + [2]) + 1
    top += top % 2
    r, _ = prog.sos_poly(max(top - 2, 2), min_degree=2, name="r0")
    prog.add_sos(-_v_dot(V, flow, names) - EPSILON * _norm2(names) - r * rho + r * V, name="V_decrease")
    k_top = max([kappa.degree, 2] + [g.degree for g in plant.inequalities])
    k_top += k_top % 2
    t, _ = prog.sos_poly(max(k_top - 2, 0), name="kappa_t")
    expr = kappa - t * rho + t * V
    for i, g in enumerate(plant.inequalities):
        s_i, _ = prog.sos_poly(max(k_top - g.degree, 0) // 2 * 2, name=f"kappa_s{i}")
        expr = expr - s_i * g
    prog.add_sos(expr, name="kappa_nonnegative")
    return prog, kappa, r, t


def kappa_step(plant: Plant, V: Polynomial, start: float, cap: float, degree: int, deadline: float) -> Step | None:
    """The largest rho in [start, cap] (doubling, then bisection to 2%) with a kappa for V (step 1), or None."""
    prog, kappa, r, t = kappa_program(plant, V, degree)
    names = plant.names

    def attempt(value: float) -> Step | None:
        prog.set_parameters(rho=value)
        result = prog.solve(time_limit=max(1.0, min(SOLVE_LIMIT, deadline - time.monotonic())))
        if not result.feasible:
            return None
        return Step(value, _numeric(result.value(kappa), names), _numeric(result.value(r), names),
                    _numeric(result.value(t), names))

    best = attempt(min(start, cap))
    for _ in range(DOUBLINGS if best is None else 0):  # the start is too large: quarter it until feasible
        start /= 4
        if time.monotonic() > deadline or (best := attempt(min(start, cap))) is not None:
            break
    if best is None:
        return None
    high = None
    for _ in range(DOUBLINGS):
        if best.rho >= cap or time.monotonic() > deadline:
            return best
        trial = attempt(min(best.rho * 2, cap))
        if trial is None:
            high = min(best.rho * 2, cap)
            break
        best = trial
    for _ in range(BISECTIONS):
        if high is None or high / best.rho < 1.02 or time.monotonic() > deadline:
            break
        middle = float(np.sqrt(best.rho * high))
        trial = attempt(middle)
        best, high = (trial, high) if trial is not None else (best, middle)
    return best


def v_step(plant: Plant, step: Step, deadline: float) -> Polynomial | None:
    """Step 2: a quadratic V with kappa, r and t rho fixed, {V <= 1} the new region, minimising trace(P)."""
    names = plant.names
    prog = SOSProgram(names, margin=GRAM_MARGIN, name="alternation: V for a fixed kappa")
    V, _ = prog.sos_poly(np.eye(len(names), dtype=np.int64), name="V")
    prog.add_sos(V - EPSILON * _norm2(names), name="V_positive")
    flow = closed_flow(plant, step.kappa)
    prog.add_sos(-_v_dot(V, flow, names) - EPSILON * _norm2(names) - step.r + step.r * V, name="V_decrease")
    t = step.t * step.rho
    expr = step.kappa - t + t * V
    k_top = max([step.kappa.degree, 2] + [g.degree for g in plant.inequalities])
    k_top += k_top % 2
    for i, g in enumerate(plant.inequalities):
        s_i, _ = prog.sos_poly(max(k_top - g.degree, 0) // 2 * 2, name=f"kappa_s{i}")
        expr = expr - s_i * g
    prog.add_sos(expr, name="kappa_nonnegative")
    trace = sum((V.diff(m).diff(m) for m in names), Polynomial.zero(names))
    prog.minimize(trace.subs({m: 0.0 for m in names}))
    result = prog.solve(time_limit=max(1.0, min(SOLVE_LIMIT, deadline - time.monotonic())))
    return _numeric(result.value(V), names) if result.feasible else None


def alternate(plant: Plant, V: Polynomial, step: Step, *, rounds: int, degree: int, seconds: float, cap_of,
              target: np.ndarray | None, say, label: str):
    """Alternate (module docstring) from V and its kappa step; returns (V, rho, kappa, record).

    ``cap_of(V)`` is the largest level with {V <= level} in the domain; ``target`` a point w (eta(x0) - eta_e)
    the region should contain, reported per round. The record holds the region volumes, first the given one's.
    """
    names = plant.names
    started = time.monotonic()
    deadline = started + seconds
    record = [volume(V, step.rho, names)]
    best = (V, step.rho, step.kappa)
    for round_ in range(1, rounds + 1):
        if time.monotonic() > deadline:
            say(f"{label}: V-kappa alternation stopped before round {round_}: time budget {seconds:g} s")
            break
        shape = v_step(plant, step, deadline)
        step = kappa_step(plant, shape, 1.0, cap_of(shape), degree, deadline) if shape is not None else None
        if step is None:
            say(f"{label}: V-kappa alternation round {round_}: no new (V, kappa); stopped")
            break
        grown = volume(shape, step.rho, names)
        inside = "" if target is None else (", target eta(x0) inside" if contains(shape, step.rho, target)
                                             else ", target eta(x0) outside")
        say(f"{label}: V-kappa alternation round {round_}: level {step.rho:.4g}, volume {record[-1]:.4g} -> "
            f"{grown:.4g} ({time.monotonic() - started:.1f} s{inside})")
        if grown <= record[-1] * (1 + GROWTH):
            break
        record.append(grown)
        best = (shape, step.rho, step.kappa)
    return (*best, record)


def contains(V: Polynomial, rho: float, target: np.ndarray | None) -> bool:
    """Whether the point w = ``target`` lies in {V <= rho}."""
    return target is not None and float(V.evaluate(target)) <= rho


def _numeric(value, names) -> Polynomial:
    return value if isinstance(value, Polynomial) else Polynomial.constant(float(value), names)




# ----------------------------------------------------------------------------------------
# the search in the pipeline: equilibria tried, the best region, the ordinary certificate


CANDIDATES = 5
"""How many equilibria (mu_e > 0, spread over the grid of mu) the alternation starts from."""
REFINEMENTS = 2
"""How many times the equilibria halfway between the best one and its neighbours are tried next."""


def escalated_feedback(nf, zd, equilibria, domain, one_shot, say, search):
    """The positive-feedback certificate to keep: ``one_shot`` (the designed square's, or None) or the V <-> kappa
    alternation's when its region scores higher (``_score``: contains eta(x0) first, then volume), so never worse.

    ``kappa_alternations`` = N > 0 always alternates, 0 keeps ``one_shot``; unset (automatic) alternates only when
    ``one_shot`` is None or its region does not contain eta(x0) (``_trigger``), and the certificate's notes, its
    ``kappa.alternation`` log and ``search.tried`` say why and what was tried. The candidate equilibria
    (``_candidates``) are alternated from their LQR gains; the best region is the one that contains eta(x0), else
    the largest; it is re-certified by certify.synthesis.feedback as an ordinary certificate (kind "polynomial",
    kappa >= 0 proved on the region).
    """
    from certify.synthesis.feedback import _certify_kappa

    settings, label = search.settings, nf.problem.name
    if not search.kappa_rounds or (one_shot is not None and one_shot.region.get("kind") == "global"):
        return one_shot
    target_eta = _target(nf)
    before = _score(one_shot, nf, target_eta) if one_shot is not None else (False, 0.0)
    trigger = _trigger(one_shot, before, target_eta)
    if search.kappa_automatic:
        if trigger is None:
            return one_shot
        say(f"{label}: {trigger}: escalating to the V-kappa alternation (kappa_alternations unset; 0 keeps the first)")
    deadline = time.monotonic() + min(settings.alternation_time, max(search.left(), 0.0))
    runs = _candidates([e for e in equilibria if e.mu_e > 0 and np.isfinite(e.mu_e)],
                       lambda eq: _run(nf, zd, eq, domain, settings, search.kappa_rounds, target_eta, deadline, say),
                       deadline)
    tried = f"V-kappa alternation (up to {search.kappa_rounds} rounds, {settings.alternation_time:g} s)"  # no clock
    if not runs:
        why = "not applicable (zero dynamics not polynomial and affine in mu)" if runs is None else "no (V, kappa) found"
        return _kept(one_shot, search, trigger, f"{tried}: {why}", say, label)
    inside, size, eq, V, rho, kappa, record = max(runs, key=lambda run: run[:2])
    if before >= (inside, size):
        return _kept(one_shot, search, trigger, f"{tried}: no larger region than the designed square's", say, label)
    bounds, constraints, described = domain
    exact = eq.eta_exact is not None and all(isinstance(v, sympy.Rational) for v in eq.eta_exact)
    centre = eq.eta_exact if exact else eq.eta_e
    certificate = _certify_kappa(nf, zd, _in_eta(kappa, zd.eta, centre, eq.mu_value if exact else None), centre,
                                 bounds, constraints, described, say, kind="polynomial",
                                 nonneg_reason="proved >= 0 on the certified region {V <= rho} by an S-procedure "
                                               "(SOS, proof.kappa_nonnegative)",
                                 on_region=True, search=search, shape=V, rho_cap=rho)
    final = _score(certificate, nf, target_eta) if certificate is not None else None
    if final is None or before >= final:  # the re-certified region may be smaller than the run's: still monotone
        return _kept(one_shot, search, trigger, f"{tried}: the final (kappa, V) was not re-certified larger", say, label)
    first = None if one_shot is None else {"rho": one_shot.region.get("rho"), "volume": before[1],
                                           "target_inside": bool(before[0])}
    log = {"rounds": len(record) - 1, "equilibria_tried": len(runs), "target_inside": bool(final[0]),
           "kappa_degree": settings.kappa_degree, "one_shot_volume": before[1] if one_shot is not None else None,
           "automatic": search.kappa_automatic, "trigger": trigger, "first": first,
           "final": {"rho": certificate.region.get("rho"), "volume": final[1], "mu_e": eq.mu_e}}
    note = (f"synthesis escalation: {trigger or 'kappa_alternations set'}; {tried}: {len(runs)} equilibria, best "
            f"mu_e = {eq.mu_e:.4g} after {len(record) - 1} round(s), region volume "
            f"{(before[1] if one_shot is not None else 0.0):.4g} -> {final[1]:.4g}, eta(x0) "
            f"{'inside' if final[0] else 'outside' if target_eta is not None else 'not given'}. Every claim of this "
            "certificate is about the alternation's kappa" +
            ("; the designed square's certificate (whose region misses eta(x0)) is not kept (kappa_alternations = 0 "
             "keeps it)" if one_shot is not None else ""))
    search.tried.append(f"{tried}: kept (volume {final[1]:.4g})")
    return certificate.with_(
        kappa=certificate.kappa | {"design": "V <-> kappa alternation (kappa >= 0 proved on the region)",
                                   "alternation": log},
        proof=certificate.proof | {"multipliers": certificate.proof["multipliers"] | {"alternation_volumes": record}},
        notes=[*certificate.notes, note])


def _trigger(one_shot, before, target_eta) -> str | None:
    """Why the automatic escalation runs: no first certificate, or eta(x0) outside its region; None: it does not."""
    if one_shot is None:
        return "no certificate from the designed square kappa"
    if target_eta is None or before[0]:
        return None
    return (f"eta(x0) = {np.round(target_eta, 4).tolist()} outside the region of the first V (designed square kappa, "
            f"V <= {float(one_shot.region['rho']):.4g})")


def _kept(one_shot, search, trigger, tried: str, say, label: str):
    """``one_shot`` unchanged but for a note saying the alternation was tried and why (monotone record)."""
    say(f"{label}: {tried}; the first certificate is kept")
    search.tried.append(tried)
    if one_shot is None:
        return None
    return one_shot.with_(notes=[*one_shot.notes, f"synthesis escalation: {trigger or 'kappa_alternations set'}; "
                                                  f"{tried}; the designed square's certificate is kept"])


def _candidates(equilibria, run, deadline: float) -> list | None:
    """The runs of ``CANDIDATES`` equilibria spread over the list (which follows the grid of mu), then of the
    equilibria halfway between the best one and its tried neighbours, ``REFINEMENTS`` times (the region's size
    is unimodal in mu_e on the examples: kappa >= 0 needs room below mu_e, the domain room around eta_e).
    None when the zero dynamics do not suit the alternation."""
    if not equilibria:
        return []
    tried: dict[int, tuple | None] = {}
    last = len(equilibria) - 1
    order = sorted({int(round(i)) for i in np.linspace(0, last, min(CANDIDATES, last + 1))})
    for _ in range(REFINEMENTS + 1):
        for index in order:
            if index in tried or time.monotonic() > deadline:
                continue
            tried[index] = run(equilibria[index])
            if tried[index] == "not applicable":
                return None
        done = sorted(i for i, r in tried.items() if r is not None)
        if not done:
            break
        best = max(done, key=lambda i: tried[i][:2])
        position = sorted(tried).index(best)
        neighbours = [sorted(tried)[j] for j in (position - 1, position + 1) if 0 <= j < len(tried)]
        order = [(best + n) // 2 for n in neighbours if abs(best - n) > 1]
    return [r for r in tried.values() if r is not None]


def _run(nf, zd, eq, domain, settings, rounds: int, target_eta, deadline: float, say):
    """The alternation from one equilibrium: (target inside, volume, eq, V, rho, kappa, record), None when it
    finds nothing, or "not applicable" (zero dynamics not polynomial and affine in mu)."""
    from certify.analysis.zero_dynamics import MU

    label = nf.problem.name
    bounds, constraints, _ = domain
    plant = affine_plant(zd.q, zd.eta, MU, eq.eta_e, eq.mu_e, _inequalities(zd.eta, eq.eta_e, bounds, constraints))
    if plant is None:
        say(f"{label}: V-kappa alternation not applicable: the zero dynamics are not polynomial and affine in mu")
        return "not applicable"
    V0 = _lqr_start(plant)
    if V0 is None:
        return None
    say(f"{label}: V-kappa alternation from mu_e = {eq.mu_e:.4g}, eta_e = {np.round(eq.eta_e, 4).tolist()}")
    first = kappa_step(plant, V0, 1.0, _cap(plant, V0), settings.kappa_degree, deadline)
    if first is None:
        return None
    target = None if target_eta is None else target_eta - eq.eta_e
    V, rho, kappa, record = alternate(plant, V0, first, rounds=rounds,
                                      degree=settings.kappa_degree, seconds=max(deadline - time.monotonic(), 0.0),
                                      cap_of=lambda shape: _cap(plant, shape), target=target, say=say, label=label)
    return contains(V, rho, target), record[-1], eq, V, rho, kappa, record


def _inequalities(eta, eta_e, bounds, constraints) -> tuple[Polynomial, ...]:
    """The domain's inequalities g_i(w) >= 0 in w = eta - eta_e (bounds as (v - lo)(hi - v))."""
    names = [sympy.Symbol(f"w{i + 1}", real=True) for i in range(len(eta))]
    shift = {s: wi + sympy.Float(float(c)) for s, wi, c in zip(eta, names, eta_e)}
    exprs = list(constraints) + [(v - lo) * (hi - v) for v, (lo, hi) in bounds.items() if v in eta]
    return tuple(Polynomial.from_sympy(sympy.expand(sympy.sympify(g).subs(shift)), names) for g in exprs)


def _lqr_start(plant: Plant):
    """V0 of the linearised closed loop A - b(0) K under the LQR gain K of (A, b(0)), or None."""
    import scipy.linalg

    from certify.synthesis.lyapunov import linearised_lyapunov

    n, zero = len(plant.names), np.zeros(len(plant.names))
    A = np.array([[float(f.diff(m).evaluate(zero)) for m in plant.names] for f in plant.a])
    B = np.array([float(b.evaluate(zero)) for b in plant.b]).reshape(-1, 1)
    try:
        X = scipy.linalg.solve_continuous_are(A, B, np.eye(n), np.eye(1))
    except (np.linalg.LinAlgError, ValueError):
        return None
    K = (B.T @ X).ravel()
    closed = A - B @ K[None, :]
    if np.max(np.linalg.eigvals(closed).real) >= 0:
        return None
    return linearised_lyapunov(closed, plant.names)


def _cap(plant: Plant, V: Polynomial) -> float:
    """The largest level with {V <= level} inside the domain (the sublevel bisection of the Lyapunov search)."""
    from certify.synthesis.lyapunov import _largest_sublevel

    if not plant.inequalities:
        return 1e6
    return _largest_sublevel(V, plant.inequalities, (), plant.names, lambda text: None, "alternation")[0]


def _target(nf) -> np.ndarray | None:
    """eta(x0) of the problem's [simulation] x0, the point the region should contain (None without x0)."""
    x0 = nf.problem.x0
    if x0 is None:
        return None
    at = dict(zip(nf.states, x0))
    try:
        return np.array([float(e.subs(at)) for e in nf.eta])
    except (TypeError, ValueError):
        return None


def _score(certificate, nf, target_eta) -> tuple[bool, float]:
    """(target inside, region volume) of a sublevel certificate, comparable with the runs'; a V of higher degree
    counts as infinitely large (the alternation replaces it only when it reaches the target and that V does not)."""
    V = Polynomial.from_dict(certificate.V["polynomial"])
    rho = certificate.region.get("rho")
    if rho is None:
        return (True, float("inf"))
    z_e = np.array(certificate.V["z_e"], dtype=float)
    target = None if target_eta is None or len(z_e) != len(target_eta) else target_eta - z_e
    return contains(V, float(rho), target), volume(V, float(rho), V.variables) if V.degree == 2 else float("inf")


def _in_eta(kappa: Polynomial, eta, eta_e, mu_exact=None) -> sympy.Expr:
    """kappa(w) as an expression of eta (w = eta - eta_e), expanded. With an exact rational eta_e and ``mu_exact``
    the coefficients are rationals within 1e-6 relative of the floats (re-certified as they are) and the constant is
    mu_exact, so kappa(eta_e) = mu_e exactly and the flow is shifted exactly (as the designed square's rational gain
    is, certify.synthesis.feedback)."""
    w = [sympy.Symbol(n) for n in kappa.variables]
    shift = {wi: s - (c if mu_exact is not None else sympy.Float(float(c))) for wi, s, c in zip(w, eta, eta_e)}
    if mu_exact is None:
        return sympy.expand(kappa.to_sympy(w).subs(shift))
    terms = [_rational(float(c)) * sympy.Mul(*(wi**int(k) for wi, k in zip(w, e)))
             for e, c in zip(kappa.exponents, kappa.coefficients) if any(e)]
    return sympy.expand((mu_exact + sympy.Add(*terms)).subs(shift))


def _rational(value: float) -> sympy.Rational:
    """A rational within 1e-6 relative of ``value`` (a short decimal-like fraction for the printed kappa)."""
    from fractions import Fraction

    scale = Fraction(10) ** (6 - int(np.floor(np.log10(abs(value))))) if value else Fraction(1)
    fraction = Fraction(round(Fraction(value) * scale)) / scale
    return sympy.Rational(fraction.numerator, fraction.denominator)
