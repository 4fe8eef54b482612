"""Nonlinear refutations by a comparison function, with the SOS proof stored and re-checked.

For one coordinate y = sigma eta_i (sigma = +1 or -1) of the zero dynamics eta' = q(eta, mu),

    sigma q_i = a(z) + b(z) mu  (q affine in mu), with
    a - c0 - c2 y^2 - sum_k l_k e_k   and   b - sum_k m_k e_k   SOS in z

(l_k, m_k free, e_k the exact recast equalities s^2 + c^2 = 1 of each angle; no domain bound is used,
so sigma q_i >= c0 + c2 y^2 holds on all of R^n and for every mu >= 0). Then along every
solution, whatever mu(t) >= 0 the filter applies, y' >= c0 + c2 y^2:

* c0 > 0: y grows at least linearly: no equilibrium for any mu >= 0 and every solution is unbounded
  (e.g. eta' = 2 + sin(eta) + mu >= 1, with 1 + sin = ((1 + s)^2 + c^2) / 2 on the circle);
* c0 = 0, c2 > 0: from every y(0) > 0 the solution escapes in finite time (at most 1 / (c2 y(0))), so no
  filter makes every internal state converge: the global condition fails (e.g. eta' = eta^2 + mu).

The program maximises c0 (then, if c0 is 0, c2); the proof record names the coordinate, the sign,
c0, c2, the polynomial variables and the Gram data (certify.certificate.comparison re-checks it).
"""

from __future__ import annotations

import numpy as np
import sympy

from certify.analysis.zero_dynamics import MU, ZeroDynamics
from certify.errors import CertifyError
from certify.synthesis.recast import recast
from certify.sos import Polynomial, SOSProgram, monomials

GRAM_MARGIN = 1e-7
TIME_LIMIT = 20.0
SMALLEST = 1e-5
"""c0 or c2 below this is not a proof of anything useful (the Gram margin alone can push c below it)."""


def comparison_polynomials(q_text: list[str], eta_names: list[str], index: int, sign: int, exact: bool = False):
    """(variables, a, b, the recast equalities) with sigma q_i = a + b mu, rebuilt from the zero dynamics' text.

    Shared by the search and by ``certify check`` (which re-derives everything from q's strings).
    With ``exact``: (variables, their symbols, [a, b], equalities) as sympy expressions, exact as recast
    (rational coefficients where the text's are), for the exact check. Raises CertifyError when q_i is
    not affine in mu or not polynomial after recasting.
    """
    from certify.model.expressions import parse_expression

    names = {n: sympy.Symbol(n, real=True) for n in eta_names} | {"mu": MU}
    q = [parse_expression(text, names, key="zero_dynamics.q") for text in q_text]
    eta = [names[n] for n in eta_names]
    expanded = sympy.expand(q[index])
    for qi in q:  # every q_j = a_j + b_j mu exactly (a_j, b_j free of mu), or nothing is claimed
        e = sympy.expand(qi)
        a, b = e.coeff(MU, 0), e.coeff(MU, 1)
        if a.has(MU) or b.has(MU) or sympy.expand(e - a - b * MU) != 0:
            raise CertifyError(f"{sympy.sstr(qi)} is not affine in mu")
    rc = recast([sympy.expand(qi).coeff(MU, k) for qi in q for k in (0, 1)], eta, {})
    variables = tuple(str(v) for v in rc.variables)
    parts = []
    for k in (0, 1):
        numerator, denominator = rc.rewrite(expanded.coeff(MU, k))
        if not denominator.is_number or float(denominator) <= 0:
            raise CertifyError(f"{sympy.sstr(q[index])} has a non-constant denominator after recasting")
        parts.append(sympy.expand(sign * numerator / denominator))
    if exact:
        return variables, list(rc.variables), parts, [sympy.expand(e) for e in rc.equalities]
    parts = [Polynomial.from_sympy(part, list(rc.variables)) for part in parts]
    equalities = [Polynomial.from_sympy(sympy.expand(e), list(rc.variables)) for e in rc.equalities]
    return variables, parts[0], parts[1], equalities


def comparison_refutation(zd: ZeroDynamics, say, label: str) -> dict | None:
    """The first coordinate and sign whose comparison inequality is proved (module docstring), or None."""
    if zd.leftover or zd.manifold:
        return None
    q_text = [sympy.sstr(q) for q in zd.q]
    eta_names = [str(s) for s in zd.eta]
    for index in range(len(eta_names)):
        for sign in (1, -1):
            try:
                variables, poly, gain, equalities = comparison_polynomials(q_text, eta_names, index, sign)
            except (CertifyError, sympy.PolynomialError):
                continue
            kinds = ("no-equilibrium", "finite-escape") if eta_names[index] in variables else ("no-equilibrium",)
            for kind in kinds:
                found = _solve(variables, poly, gain, equalities, eta_names[index], kind)
                if found is not None:
                    say(f"{label}: comparison refutation: {'-' if sign < 0 else ''}{eta_names[index]}' >= "
                        f"{found['c0']:.4g} + {found['c2']:.4g} y^2 for every mu >= 0 ({kind})")
                    return {"index": index, "sign": sign, "variables": list(variables), "kind": kind, **found}
    return None


def _solve(variables, poly: Polynomial, gain: Polynomial, equalities, coordinate: str, kind: str) -> dict | None:
    """The largest c (bisected, so the stored Gram matrices are interior, not on the cone's boundary) with a proof."""
    prog = SOSProgram(variables, margin=GRAM_MARGIN, name=f"comparison refutation ({kind})")
    y = Polynomial.variables_of(variables)[variables.index(coordinate)] if coordinate in variables else None
    c = prog.parameter("c", 1.0)
    drift = poly - (c if kind == "no-equilibrium" else c * y * y)
    top = max([poly.degree, gain.degree, 2] + [e.degree for e in equalities])
    top += top % 2
    free = {}
    for name, expr in (("comparison", drift), ("input_gain", gain)):
        for k, e in enumerate(equalities):
            free[f"{name}_l{k}"] = prog.free_poly(max(top - e.degree, 0), name=f"{name}_l{k}")
            expr = expr - free[f"{name}_l{k}"] * e
        prog.add_sos(expr, name=name)
    proofs: dict[float, object] = {}

    def feasible(value: float) -> bool:
        prog.set_parameters(c=value)
        result = prog.solve(time_limit=TIME_LIMIT)
        if result.feasible:
            proofs[value] = result
        return result.feasible

    low, high = 0.0, 1.0
    if feasible(high):
        while high < 1e3 and feasible(2 * high):
            high *= 2
        low, high = high, 2 * high
    else:
        while high > SMALLEST and not feasible(high / 2):
            high /= 2
        low = high / 2 if high / 2 in proofs else 0.0
    for _ in range(12):
        if low <= 0 or high - low <= 1e-3 * low:
            break
        middle = (low + high) / 2
        low, high = (middle, high) if feasible(middle) else (low, middle)
    if low < SMALLEST or low not in proofs:
        return None
    result = proofs[low]
    multipliers = {k: (v if isinstance(v := result.value(p), Polynomial) else Polynomial.constant(float(v), variables))
                   .to_dict() for k, p in free.items()}
    return {"c0": low if kind == "no-equilibrium" else 0.0, "c2": low if kind == "finite-escape" else 0.0,
            "sos": result.certificate_data(), "multipliers": multipliers}


def comparison_certificate(zd: ZeroDynamics, say, label: str, base: dict):
    """A ``refuted`` Certificate from ``comparison_refutation``, or None when no comparison is proved."""
    from certify.model.certificate import Certificate

    found = comparison_refutation(zd, say, label)
    if found is None:
        return None
    y = ("-" if found["sign"] < 0 else "") + str(zd.eta[found["index"]])
    q_text = ", ".join(f"{s}' = {sympy.sstr(q)}" for s, q in zip(zd.eta, zd.q))
    if found["kind"] == "no-equilibrium":
        consequence = (f"d/dt ({y}) >= {found['c0']:.4g} > 0 for every state and every mu >= 0, so the zero dynamics "
                       "have no equilibrium for any mu >= 0 and every solution is unbounded, whatever the filter does")
    else:
        consequence = (f"d/dt y >= {found['c2']:.4g} y^2 (y = {y}) for every state and every mu >= 0, so every solution "
                       f"with y(0) > 0 escapes to infinity in finite time (by t = 1 / ({found['c2']:.4g} y(0))), "
                       "whatever the filter does: no kappa >= 0 makes every internal state converge")
    return Certificate(
        verdict="refuted", condition="fixed-input", method="comparison-refutation",
        reason=f"not minimum phase: the CBF zero dynamics {q_text} satisfy {consequence} (SOS comparison proof, exact "
               "recasting of sin/cos on the circle, no domain bound used)",
        proof={**found, "q": [sympy.sstr(q) for q in zd.q],
               "statement": "sigma q_i = a + b mu with a - c0 - c2 y^2 - sum l_k e_k and b - sum m_k e_k SOS (e_k the "
                            "circles)"},
        **base)


# ----------------------------------------------------------------------------------------
# zero dynamics that do not see mu, with every equilibrium unstable

def unstable_equilibria(q_text: list[str], eta_names: list[str]) -> list[dict] | None:
    """Every real equilibrium of eta' = q(eta) with its Jacobian's largest real eigenvalue part, or None.

    None unless q is polynomial, does not depend on mu, and its zeros are finitely many and found
    (``_real_estimates``), each real one in a proved Krawczyk box. Which estimates are real is decided in
    floating point here; the completeness of the list is proved separately (``equilibrium_count``: the
    exact number of real zeros must equal the number of boxes). Shared with ``certify check``.
    """
    from certify.analysis.enclosure import enclose, right_half_plane_count
    from certify.model.expressions import parse_expression

    names = {n: sympy.Symbol(n, real=True) for n in eta_names} | {"mu": MU}
    q = [parse_expression(text, names, key="zero_dynamics.q") for text in q_text]
    eta = [names[n] for n in eta_names]
    if any(qi.has(MU) for qi in q) or not all(qi.is_polynomial(*eta) for qi in q):
        return None
    estimates = _real_estimates(q, eta, eta_names)
    if estimates is None:
        return None
    J = sympy.Matrix(q).jacobian(eta)
    found, midpoints = [], set()
    for estimate in estimates:
        box = enclose(q, eta, estimate)
        if box is None:
            return None  # no proved enclosure (a singular Jacobian): the roots are not isolated provably
        if box.midpoint in midpoints:
            continue  # two estimates of one zero
        midpoints.add(box.midpoint)
        point = [float(m) for m in box.midpoint]
        eigenvalues = np.linalg.eigvals(np.array(J.subs(dict(zip(eta, point))).evalf(30), dtype=float))
        count, how = right_half_plane_count(q, eta, box)
        found.append({"eta": point, "growth": float(eigenvalues.real.max()),
                      "enclosure": box.to_dict(), "unstable_eigenvalues": count, "eigenvalue_proof": how})
    return sorted(found, key=lambda e: e["eta"])


def _real_estimates(q, eta, eta_names) -> list[list] | None:
    """Estimates of the real zeros of q: one unknown, sympy.solve of the polynomial (its roots, complete);
    several, the eigenvectors of the quotient algebra's multiplication matrices (certify.analysis.real_roots.
    numerical_zeros; sympy.solve of a polynomial system can silently return only some of its zeros). None
    when the zeros are not finitely many or not found in time."""
    from certify.analysis.real_roots import numerical_zeros
    from certify.analysis.symbolic import _SimplifyTimeout, _time_limit

    if len(eta) >= 2:
        zeros = numerical_zeros(q, eta)
        if zeros is None:
            return None
        return [[z.real for z in zero] for zero in zeros
                if max(abs(z.imag) for z in zero) <= 1e-6 * max([1.0] + [abs(z) for z in zero])]
    complex_eta = [sympy.Symbol(n) for n in eta_names]  # complex unknowns: solve must not drop roots by assumption
    system = [qi.subs(dict(zip(eta, complex_eta))) for qi in q]
    try:
        with _time_limit(5.0):
            solutions = sympy.solve(system, complex_eta, dict=True)
    except (_SimplifyTimeout, NotImplementedError, ValueError, TypeError):
        return None
    estimates = []
    for solution in solutions:
        if set(solution) != set(complex_eta) or any(v.free_symbols for v in solution.values()):
            return None  # a continuum of equilibria: not isolated
        values = [sympy.N(solution[s], 30) for s in complex_eta]
        if all(abs(sympy.im(v)) <= 1e-20 for v in values):
            estimates.append([sympy.re(v) for v in values])
    return estimates


def equilibrium_count(q_text: list[str], eta_names: list[str]):
    """The exact number of distinct real zeros of q (certify.analysis.real_roots: Sturm for one coordinate,
    Hermite's trace form for several), or None. Shared with ``certify check``."""
    from certify.analysis.real_roots import real_root_count
    from certify.model.expressions import parse_expression

    names = {n: sympy.Symbol(n, real=True) for n in eta_names} | {"mu": MU}
    q = [parse_expression(text, names, key="zero_dynamics.q") for text in q_text]
    return real_root_count(q, [names[n] for n in eta_names])


def unstable_certificate(zd: ZeroDynamics, say, label: str, base: dict):
    """``refuted`` (local sense) when mu does not enter and every equilibrium has an eigenvalue with Re > 0.

    Every real equilibrium is covered by a proof: the Krawczyk boxes (one real zero each, disjoint) are as
    many as the exact count of distinct real zeros, so no real root was taken for a complex one."""
    from certify.model.certificate import Certificate

    if zd.leftover or zd.manifold:
        return None
    q_text, eta_names = [sympy.sstr(q) for q in zd.q], [str(s) for s in zd.eta]
    found = unstable_equilibria(q_text, eta_names)
    if not found or any(e["unstable_eigenvalues"] < 1 for e in found):
        return None
    count = equilibrium_count(q_text, eta_names)
    if count is None or count.real != len(found):
        say(f"{label}: every equilibrium found is unstable, but the exact count of real equilibria "
            f"({'not computed' if count is None else count.real}) is not the {len(found)} found: no refutation")
        return None
    say(f"{label}: mu does not enter the zero dynamics and all {len(found)} equilibria are unstable")
    listing = "; ".join(f"eta = {np.round(e['eta'], 6).tolist()} (max Re lambda = {e['growth']:.4g})" for e in found)
    return Certificate(
        verdict="refuted", condition="fixed-input", method="unstable-equilibria-refutation",
        reason=("not minimum phase: the CBF zero dynamics do not depend on mu, so no filter changes them, and each of "
                f"their equilibria ({listing}) has a Jacobian eigenvalue with positive real part (unstable, by "
                "Lyapunov's indirect method): no equilibrium is asymptotically stable, whatever kappa >= 0"),
        proof={"equilibria": found, "q": [sympy.sstr(q) for q in zd.q], "real_roots": count.to_dict(),
               "statement": "the real roots of the polynomial q = 0 (estimated by sympy.solve for one coordinate, "
                            "from the eigenvectors of the quotient algebra's multiplication matrices for several) "
                            "each enclosed in a box proved by the Krawczyk test to hold exactly one zero, the boxes "
                            "disjoint and as many as "
                            "the exact count of distinct real zeros (Sturm for one coordinate, the signature of "
                            "Hermite's trace form on Q[eta]/<q> for several), so every real equilibrium is in a box; "
                            "on each box, every Jacobian has an eigenvalue with Re > 0 (interval characteristic "
                            "polynomial, Routh-Hurwitz); q does not contain mu"},
        **base)
