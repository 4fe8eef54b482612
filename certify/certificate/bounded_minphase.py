"""Re-prove ``input_bounds.zero_dynamics`` (kappa achievable with u in U on {V <= rho}) from the file alone.

The section says that on the zero-dynamics boundary phi = Gamma kappa(eta), for every eta with
(eta - eta_c)' P (eta - eta_c) <= rho, some u in U gives mu(x, u) = kappa(eta) exactly, i.e.
mu_min(x) <= kappa(eta) <= mu_max(x) (certify/synthesis/bounded_minphase.py; mu_max = m0 + max over U of
b u, mu_min = m0 - max over U of -b u, each support value re-proved by certify/certificate/input_support.py).
This check does not call that module: it solves phi(x) = Gamma kappa, eta(x) = eta for x with sympy (the problem's own
phi and eta, re-derived from the problem text), builds both slacks per affine piece of kappa from
the kappa numbers, and recomputes the largest rho on which each slack is >= 0 in exact rationals
(for s = c + g'(eta - eta_c): c^2 / (g' P^-1 g) if c >= 0, P the exact P of V). The stored rho must be the
least of these and of the certified region's rho. A ``not-attempted`` entry claims nothing. An
``sos-s-procedure`` entry (polynomial systems) is re-proved by certify/certificate/bounded_polynomial.py.
"""

from __future__ import annotations

from fractions import Fraction
from typing import Any

import sympy

from certify.certificate.bounded_polynomial import check_polynomial_bounded
from certify.certificate.check_report import CheckReport
from certify.certificate.input_support import proved_support
from certify.model.input_bounds import input_rows


def _rational(value) -> sympy.Rational:
    return sympy.Rational(value) if isinstance(value, str) else sympy.Rational(Fraction(value))


def _pieces(kappa: dict, eta) -> list[sympy.Expr]:
    """kappa's affine pieces at the problem's gamma, from its stored numbers."""
    mu_e = _rational(kappa["mu_e"])
    if kappa["kind"] == "constant":
        return [mu_e]
    deviation = sum((_rational(k) * (s - _rational(c)) for k, s, c in zip(kappa["K"], eta, kappa["eta_e"])),
                    sympy.Integer(0))
    return [sympy.Integer(0), sympy.expand(mu_e - deviation)]


def _boundary(nf, kappa: sympy.Expr, eta) -> dict:
    """x solving phi(x) = Gamma kappa and eta(x) = eta (linear equations in x)."""
    equations = [p - g * kappa for p, g in zip(nf.phi, nf.cascade.Gamma)]
    equations += [e - s for e, s in zip(nf.eta, eta)]
    solution = sympy.solve(equations, list(nf.problem.states), dict=True)
    if len(solution) != 1 or len(solution[0]) != nf.problem.n:
        raise ValueError("the boundary state x(Gamma kappa, eta) is not unique")
    return solution[0]


def _largest_rho(slack: sympy.Expr, eta, center, P_inv) -> sympy.Expr:
    """The largest rho with slack >= 0 on {(eta - c)' P (eta - c) <= rho}, exactly: min over the ellipsoid of
    c + g'(eta - c) is c - sqrt(rho g' P^-1 g), so rho* = c^2 / (g' P^-1 g) if c >= 0 (oo if g = 0), else 0."""
    if slack.has(sympy.oo):  # an open side of U that mu can use: no limit on that side
        return sympy.oo
    g = sympy.Matrix([sympy.diff(slack, s) for s in eta])
    c = sympy.expand(slack.subs(dict(zip(eta, center))))
    if c < 0:
        return sympy.Integer(0)
    spread = (g.T * P_inv * g)[0, 0]
    return sympy.oo if spread == 0 else c**2 / spread


def computed_entry(section, key: str, label: str, report: CheckReport) -> dict[str, Any] | None:
    """The input_bounds section's ``key`` entry when it claims something (status "computed"); None when it is
    absent or "not attempted", which must name its reason (the report line says so: it claims nothing)."""
    entry = section.get(key)
    if entry is None:
        return None
    if entry.get("status") != "computed":
        report.add(f"input bounds, {label}: not attempted, claims nothing", entry.get("status") == "not-attempted"
                   and entry.get("reason") is not None, f"status {entry.get('status')!r}")
        return None
    return entry


def check_bounded_zero_dynamics(section, data: dict[str, Any], derived, report: CheckReport) -> None:
    """The ``zero_dynamics`` entry of the input_bounds section (module docstring)."""
    entry = computed_entry(section, "zero_dynamics", "zero dynamics", report)
    if entry is None:
        return
    if entry.get("method") == "sos-s-procedure":  # polynomial systems: S-procedure proofs per slack
        check_polynomial_bounded(entry, data, derived, report)
        return
    problem, nf = derived.problem, derived.nf
    kappa, V, region = data["kappa"], data["V"], data["region"]
    eta = nf.eta_symbols
    P = sympy.Matrix([[sympy.Rational(v) for v in row] for row in V["P_exact"]])
    center = [_rational(v) for v in (data["eta_e"] if data["method"] == "lmi-fixed-input" else V["center"])]
    rho = sympy.oo if entry["rho"] == "oo" else sympy.Rational(entry["rho"])
    rho_region = _rational(region["rho"]) if region.get("kind") == "sublevel" else sympy.oo
    (u,) = problem.inputs
    ok = (problem.is_linear and entry.get("method") == "linear-ellipsoid" and len(problem.inputs) == 1
          and kappa.get("kind") in ("constant", "saturated-linear") and rho >= 0 and rho <= rho_region
          and entry.consume("rho_region") == sympy.sstr(rho_region))
    stored = entry["pieces"]
    ok = ok and len(stored) == len(_pieces(kappa, eta))
    largest = [rho_region]
    for piece, record in zip(_pieces(kappa, eta), stored):
        mu = sympy.expand(nf.mu.subs(_boundary(nf, piece, eta)))  # m0(eta) + b u, b a nonzero number
        m0, b = mu.subs(u, 0), sympy.diff(mu, u)
        (largest_bu, failed_top), (least_bu, failed_bottom) = proved_support(input_rows(problem), [b]), \
            proved_support(input_rows(problem), [-b])
        ok = ok and failed_top is None and failed_bottom is None
        top, bottom = m0 + largest_bu, m0 - least_bu
        rhos = [_largest_rho(sympy.expand(slack), eta, center, P.inv()) for slack in (top - piece, piece - bottom)]
        ok = ok and [record.consume("rho_upper"), record.consume("rho_lower")] == [sympy.sstr(r) for r in rhos]
        record.consume("piece")
        largest += rhos
    ok = ok and rho == min(largest)
    detail = f"largest rho per slack {[sympy.sstr(r) for r in largest[1:]]}"
    report.add("input bounds, zero dynamics: kappa(eta) achievable with u in U on {V <= rho} (exact)", bool(ok),
               f"rho = {entry['rho']} (region {sympy.sstr(rho_region)}); {detail}")
