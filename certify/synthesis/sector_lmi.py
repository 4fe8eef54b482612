"""Global certificates for zero dynamics with several internal states and sin / exp of linear forms: the
multivariable circle criterion (absolute-stability LMI, one S-procedure multiplier per sector; issue 15, item 3).

Under the constant input mu_e the zero dynamics are written exactly (``circle_form``) as

    q(eta) = A eta + c + sum_k B_k phi_k(l_k' eta + b_k),   phi_k in {sin, exp}   (a cosine: sin(u + pi/2)),

with A, B_k, l_k rational (terms of one function and argument grouped; B_k the column of their coefficients in
the rows). Let eta* be the true equilibrium, the one zero of q in a Krawczyk box X (certify.analysis.enclosure),
w = eta - eta*, z_k = l_k' w and p_k = phi_k(l_k' eta + b_k) - phi_k(l_k' eta* + b_k). Since q(eta*) = 0 the flow
is exactly w' = A w + B p, and p_k = s z_k with s the secant of phi_k about u*_k = l_k' eta* + b_k:

* sin: s in [alpha_k, beta_k], the outward-rounded interval bound of the secant (nonpolynomial.sin_secant_range)
  for every centre u in l_k' X + b_k, so it holds about the true equilibrium;
* exp: s in (0, inf) (exp is increasing), for every centre.

So s_k(w, p) = (p_k - alpha_k z_k)(beta_k z_k - p_k) >= 0, or (p_k - alpha_k z_k) z_k >= 0 for beta_k = inf, and
V = w'Pw with tau_k >= 0 and

    N = -[[A'P + PA + eps I, PB], [B'P, 0]] - sum_k tau_k S_k  >= 0          (S_k the symmetric matrix of s_k)

gives V' = 2 w'P(A w + B p) <= -eps |w|^2 - sum_k tau_k s_k <= -eps |w|^2 for every eta: V decreases at the rate
eps / alpha2 from every internal state to eta* under mu = mu_e (Def. 3, global). An infinite sector has no
p_k^2 term, so N's p_k row must vanish: P B_k + (tau_k / 2) l_k = 0 exactly; the rest of N must be positive
definite.

The LMI is solved in floats (certify.sos, maximising eps with I <= P <= cap I), P and tau are rounded to
rationals, the infinite sectors' equalities are restored by an exact least-norm correction, and N without the
infinite sectors' rows is proved positive definite by an exact LDL' (certify.synthesis.lmi). ``certify check``
re-proves all of it from the zero dynamics and the stored rationals (certify.certificate.sector).
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction

import numpy as np
import scipy.linalg
import sympy
from mpmath import iv

from certify.analysis.enclosure import Enclosure, box_intervals
from certify.sos import Polynomial, SOSProgram
from certify.synthesis.lmi import GRAM_MARGIN, TIME_LIMIT, exact_positive_definite, quadratic_matrix, rational
from certify.synthesis.nonpolynomial import (CELLS, TAIL, _float_down, _float_up, _interval, constant_kappa,
                                             decompose_row, sector_certificate, sin_secant_range)

EPSILON_FACTORS = (sympy.Rational(999, 1000), sympy.Rational(1, 2), sympy.Rational(1, 10))
"""Fractions of the float eps tried for the exact proof (the optimum sits on the boundary of the cone)."""


@dataclass(frozen=True)
class SectorTerm:
    """phi(l' eta + b) with its coefficient column B (one entry per row of q); l, B exact rationals, b exact."""

    kind: str
    l: tuple[sympy.Rational, ...]
    b: sympy.Expr
    B: tuple[sympy.Rational, ...]

    def argument(self, names) -> str:
        return sympy.sstr(sum((c * s for c, s in zip(self.l, names)), sympy.Integer(0)) + self.b)


def _rational(x) -> sympy.Rational | None:
    """x as the exact rational it is (a Float is its binary value), or None for an irrational number."""
    x = sympy.sympify(x)
    if x.is_Rational:
        return x
    return sympy.Rational(x) if x.is_Float else None


def circle_form(q_rows, etas) -> tuple[sympy.Matrix, list[SectorTerm]] | None:
    """(A, terms) with q = A eta + c + sum_k B_k phi_k(l_k' eta + b_k) (module docstring), or None when a row has
    another form or A, B, l hold an irrational number."""
    n = len(etas)
    rows, groups = [], {}
    for i, q in enumerate(q_rows):
        parts = decompose_row(q, tuple(etas))
        if parts is None:
            return None
        _, linear, terms = parts
        rows.append([_rational(a) for a in linear])
        for kind, c, l, b in terms:
            key = (kind, tuple(_rational(x) for x in l), b)
            column = groups.setdefault(key, [sympy.Integer(0)] * n)
            c = _rational(c)
            if c is None or None in key[1]:
                return None
            column[i] += c
    if any(a is None for row in rows for a in row):
        return None
    return sympy.Matrix(rows), [SectorTerm(kind, l, b, tuple(column)) for (kind, l, b), column in groups.items() if any(column)]


def sector_of(term: SectorTerm, box: Enclosure) -> tuple[float, float | None]:
    """[alpha, beta] holding the secant of phi about every centre l'e + b, e in the box (beta None: inf)."""
    if term.kind == "exp":
        return 0.0, None
    sides = box_intervals(box, [sympy.Symbol(f"s{i}") for i in range(len(term.l))])
    U = _interval(term.b) + sum((_interval(c) * side for c, side in zip(term.l, sides.values())), iv.mpf(0))
    lower, upper = sin_secant_range(U, 0)
    return _float_down(lower), _float_up(upper)


def dissipation_matrix(A: sympy.Matrix, terms, sectors, P: sympy.Matrix, tau, eps) -> sympy.Matrix:
    """N of the module docstring, exact for exact arguments; rows and columns ordered (w_1..w_n, p_1..p_K)."""
    n, K = A.rows, len(terms)
    B = sympy.Matrix(n, K, lambda i, k: terms[k].B[i])
    N = sympy.zeros(n + K, n + K)
    N[:n, :n] = -(A.T * P + P * A) - eps * sympy.eye(n)
    N[:n, n:] = -P * B
    for k, (term, (alpha, beta)) in enumerate(zip(terms, sectors)):
        l, a = sympy.Matrix(term.l), sympy.Rational(alpha)
        if beta is None:  # s = z p - a z^2
            N[:n, :n] += tau[k] * a * l * l.T
            N[:n, n + k] -= tau[k] * l / 2
        else:  # s = -p^2 + (a + b) z p - a b z^2
            b = sympy.Rational(beta)
            N[:n, :n] += tau[k] * a * b * l * l.T
            N[:n, n + k] -= tau[k] * (a + b) / 2 * l
            N[n + k, n + k] += tau[k]
    N[n:, :n] = N[:n, n:].T
    return N


def proved(A: sympy.Matrix, terms, sectors, P: sympy.Matrix, tau, eps) -> tuple[bool, str]:
    """Whether N >= 0 is proved exactly: tau >= 0, eps > 0, the infinite sectors' rows of N exactly 0, and the
    rest of N positive definite (exact LDL')."""
    n = A.rows
    if P != P.T or eps <= 0 or any(t < 0 for t in tau):
        return False, "P not symmetric, eps <= 0 or a multiplier tau < 0"
    N = dissipation_matrix(A, terms, sectors, P, tau, eps)
    infinite = [n + k for k, (_, beta) in enumerate(sectors) if beta is None]
    if any(N[i, j] != 0 for i in infinite for j in range(N.cols)):
        return False, "an infinite sector's row of N is not exactly 0 (P B_k + tau_k l_k / 2 != 0)"
    keep = [i for i in range(N.rows) if i not in infinite]
    if not exact_positive_definite(N.extract(keep, keep)):
        return False, "N is not positive definite (exact LDL')"
    return True, f"N ({len(keep)} x {len(keep)}) positive definite by an exact LDL'"


def _float_lmi(A: np.ndarray, terms, sectors, cap: float):
    """(P, tau, eps) of the float LMI maximising eps with I <= P <= cap I, or None."""
    n, K = A.shape[0], len(terms)
    names = tuple(f"w{i + 1}" for i in range(n)) + tuple(f"p{k + 1}" for k in range(K))
    x = Polynomial.variables_of(names)
    w, p, zero = x[:n], x[n:], Polynomial.zero(names)
    unit = np.eye(n + K, dtype=np.int64)
    prog = SOSProgram(names, name="circle criterion LMI", margin=GRAM_MARGIN)
    V, _ = prog.sos_poly(unit[:n], margin=0.0)
    norm2 = sum((v * v for v in w), zero)
    prog.add_sos(V - norm2, basis=unit[:n])
    prog.add_sos(cap * norm2 - V, basis=unit[:n])
    eps = prog.scalar("eps", nonneg=True)
    taus = [prog.scalar(f"tau{k + 1}", nonneg=True) for k in range(K)]
    flow = [sum((float(A[i, j]) * w[j] for j in range(n)), zero) +
            sum((float(terms[k].B[i]) * p[k] for k in range(K)), zero) for i in range(n)]
    V_dot = sum((V.diff(names[i]) * flow[i] for i in range(n)), zero)
    condition = -V_dot - eps * norm2
    for k, (term, (alpha, beta)) in enumerate(zip(terms, sectors)):
        z = sum((float(c) * v for c, v in zip(term.l, w)), zero)
        s = (p[k] - alpha * z) * z if beta is None else (p[k] - alpha * z) * (beta * z - p[k])
        condition = condition - taus[k] * s
    rows = list(range(n)) + [n + k for k, (_, beta) in enumerate(sectors) if beta is not None]
    prog.add_sos(condition, basis=unit[rows])
    prog.maximize(eps)
    result = prog.solve(time_limit=TIME_LIMIT)
    if not result.feasible:
        return None
    return quadratic_matrix(result.value(V), names)[:n, :n], [result.value(t) for t in taus], result.value(eps)


def _restore_equalities(P: sympy.Matrix, tau: list, terms, infinite: list[int]):
    """The least-norm exact correction of (P, tau) with P B_k + (tau_k / 2) l_k = 0 for the infinite sectors k."""
    n = P.rows
    pairs = [(i, j) for i in range(n) for j in range(i, n)]
    unknowns = len(pairs) + len(infinite)
    rows = []
    for position, k in enumerate(infinite):
        for i in range(n):
            row = [sympy.Integer(0)] * unknowns
            for index, (a, b) in enumerate(pairs):
                row[index] = (terms[k].B[b] if a == i else 0) + (terms[k].B[a] if b == i and a != b else 0)
            row[len(pairs) + position] = terms[k].l[i] / 2
            rows.append(row)
    M = sympy.Matrix(rows)
    _, independent = M.T.rref()
    M = M.extract(list(independent), list(range(unknowns)))
    x0 = sympy.Matrix([P[a, b] for a, b in pairs] + [tau[k] for k in infinite])
    x = x0 - M.T * (M * M.T).LUsolve(M * x0)
    P_new, tau_new = sympy.zeros(n, n), list(tau)
    for index, (a, b) in enumerate(pairs):
        P_new[a, b] = P_new[b, a] = x[index]
    for position, k in enumerate(infinite):
        tau_new[k] = x[len(pairs) + position]
    return P_new, tau_new


def circle_lmi(A: sympy.Matrix, terms, sectors):
    """(P, tau, eps, alpha1, alpha2), all exact rationals, proved as in the module docstring; or None.

    alpha1 |w|^2 <= V <= alpha2 |w|^2 are proved by exact LDL' of P - alpha1 I and alpha2 I - P."""
    A_float = np.array(A, dtype=float)
    if np.max(np.linalg.eigvals(A_float).real) >= 0:  # every sector holds the secant 0: A must be Hurwitz
        return None
    P0 = scipy.linalg.solve_continuous_lyapunov(A_float.T, -np.eye(A.rows))
    base = max(10.0, 2.0 * float(np.linalg.cond(P0)))
    infinite = [k for k, (_, beta) in enumerate(sectors) if beta is None]
    for cap in (base, 100.0 * base):
        found = _float_lmi(A_float, terms, sectors, cap)
        if found is None:
            continue
        P_float, tau_float, eps_float = found
        P = sympy.Matrix(A.rows, A.rows, lambda i, j: sympy.Rational(rational((P_float[i, j] + P_float[j, i]) / 2)))
        tau = [sympy.Rational(rational(max(t, 0.0))) for t in tau_float]
        if infinite:
            P, tau = _restore_equalities(P, tau, terms, infinite)
        for factor in EPSILON_FACTORS:
            eps = sympy.Rational(rational(eps_float)) * factor
            if eps > 0 and proved(A, terms, sectors, P, tau, eps)[0]:
                bounds = _alpha_bounds(P)
                if bounds is not None:
                    return P, tau, eps, *bounds
    return None


def _alpha_bounds(P: sympy.Matrix):
    """(alpha1, alpha2) rationals with alpha1 I < P < alpha2 I proved exactly, or None."""
    eigenvalues = np.linalg.eigvalsh(np.array(P, dtype=float))
    alpha1 = sympy.Rational(rational(0.999 * float(eigenvalues.min())))
    alpha2 = sympy.Rational(rational(1.001 * float(eigenvalues.max())))
    identity = sympy.eye(P.rows)
    if alpha1 > 0 and exact_positive_definite(P - alpha1 * identity) and \
            exact_positive_definite(alpha2 * identity - P):
        return alpha1, alpha2
    return None


def down(x: sympy.Rational) -> float:
    """The largest float <= the rational x."""
    value = float(x)
    return value if Fraction(value) <= Fraction(int(x.p), int(x.q)) else float(np.nextafter(value, -np.inf))


def up(x: sympy.Rational) -> float:
    """The smallest float >= the rational x."""
    value = float(x)
    return value if Fraction(value) >= Fraction(int(x.p), int(x.q)) else float(np.nextafter(value, np.inf))


def global_sector_certificate(nf, zd, eq, say, base: dict):
    """The global fixed-input sector certificate about the equilibrium of ``eq``, or None: one internal state,
    the scalar secant bound (certify.synthesis.nonpolynomial); several, the circle criterion of the module docstring."""
    if len(zd.eta) == 1:
        return sector_certificate(nf, zd, eq, say, base)
    return sector_lmi_certificate(nf, zd, eq, say, base)


def sector_lmi_certificate(nf, zd, eq, say, base: dict):
    """The global fixed-input certificate of the module docstring about the equilibrium of ``eq``, or None."""
    from certify.analysis.zero_dynamics import MU
    from certify.model.certificate import Certificate
    from certify.synthesis.exact_equilibrium import equilibrium_record

    if len(zd.eta) < 2 or zd.leftover or zd.manifold or zd.free_inputs:
        return None
    mu = sympy.Rational(float(eq.mu_e))
    form = circle_form([q.subs(MU, mu) for q in zd.q], tuple(zd.eta))
    if form is None or not form[1]:
        return None
    A, terms = form
    record = equilibrium_record(zd, None, None, eq.eta_e, eq.mu_e)
    if record is None:
        return None
    sectors = [sector_of(term, Enclosure.from_dict(record["enclosure"])) for term in terms]
    solution = circle_lmi(A, terms, sectors)
    if solution is None:
        return None
    P, tau, eps, alpha1, alpha2 = solution
    n = A.rows
    names = tuple(f"w{i + 1}" for i in range(n))
    eta_e = [float(v) for v in eq.eta_e]
    w = Polynomial.variables_of(names)
    V = sum((float(P[i, j]) * w[i] * w[j] for i in range(n) for j in range(n)), Polynomial.zero(names))
    described = [{"kind": t.kind, "argument": t.argument(zd.eta), "B": [str(c) for c in t.B], "lower": s[0],
                  "upper": s[1]} for t, s in zip(terms, sectors)]
    text = "; ".join(f"{d['kind']}({d['argument']}): secant in [{d['lower']:.4g}, "
                     f"{'inf' if d['upper'] is None else format(d['upper'], '.4g')}]" for d in described)
    rate = float(eps / alpha2)
    say(f"{nf.problem.name}: circle criterion: V = w'Pw decreases at rate >= {rate:.4g} V globally ({text})")
    return Certificate(
        problem=nf.problem.name, verdict="certified", condition="fixed-input", method="sector-fixed-input",
        reason=(f"with the constant virtual input mu_e = {eq.mu_e:.6g} the zero dynamics are A eta + c + sum_k B_k "
                f"phi_k(l_k' eta + b_k) with the sectors {text} (interval enclosures about every point of the "
                f"Krawczyk box around eta_e = {np.round(eta_e, 6).tolist()}, which holds the one true equilibrium "
                f"e*); an LMI with one S-procedure multiplier per sector (the circle criterion), proved exactly, gives "
                f"V = (eta - e*)' P (eta - e*) with V' <= -{float(eps):.4g} |eta - e*|^2 <= -{rate:.4g} V from every "
                "internal state (Def. 3, global; re-proved by certify check)"),
        mu_e=eq.mu_e, eta_e=eta_e, kappa=constant_kappa(nf, eq.mu_e),
        V={"kind": "polynomial", "variables": list(names), "z_of_eta": {v: str(s) for v, s in zip(names, zd.eta)},
           "z_e": eta_e, "shift": dict(zip(names, eta_e)), "expression": sympy.sstr(V.to_sympy()),
           "polynomial": V.to_dict(), "degree": 2},
        constants={"alpha1": down(alpha1), "alpha2": up(alpha2), "alpha3": up(2 * alpha2), "alpha4": down(eps),
                   "alpha_method": "alpha1 I < P < alpha2 I by exact LDL'; alpha4 = eps of the exact LMI proof"},
        region={"kind": "global", "rho": None, "description": f"all of R^{n}"},
        proof={"kind": "circle-criterion-lmi", "equilibrium": record, "sectors": described,
               "P": [[str(P[i, j]) for j in range(n)] for i in range(n)], "tau": [str(t) for t in tau],
               "epsilon": str(eps), "alpha1": str(alpha1), "alpha2": str(alpha2), "tail": TAIL, "cells": CELLS,
               "statement": "N = -[[A'P + PA + eps I, PB], [B'P, 0]] - sum_k tau_k S_k >= 0 exactly (the sectors' "
                            "S-procedure), so V' <= -eps |eta - e*|^2 for every eta"},
        **{k: v for k, v in base.items() if k != "problem"})
