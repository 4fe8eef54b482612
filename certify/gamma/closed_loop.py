"""The full closed loop under mu = kappa(eta) in scaled coordinates z = (w, e) (paper eq. error-dynamics).

``closed_loop(nf, certificate)`` builds it for every kappa kind; recast (trig / rational) dynamics go
through ``certify.gamma.recast_loop``.
"""

from __future__ import annotations

from collections.abc import Sequence
from fractions import Fraction

import numpy as np
import sympy

from certify.analysis.normal_form import NormalForm, cascade
from certify.errors import CertifyError
from certify.gamma.exact_loop import exact_loop_data
from certify.gamma.exact_point import rest_circle_point, circle_point, exact_shift
from certify.gamma.loop import ClosedLoop, Laurent, Piece, S, laurent, z_of_x_map
from certify.gamma.recast_loop import needs_recast, recast_closed_loop
from certify.gamma.settings import POLYNOMIAL_KINDS
from certify.model.certificate import Certificate
from certify.sos import Polynomial


def _ratios(nf: NormalForm, profile: Sequence[float] | None) -> tuple[float, ...]:
    r = nf.relative_degree
    if profile is None:
        base = [float(g) for g in nf.cascade.gamma]
    else:
        base = [float(c) for c in profile]
        if len(base) != r or any(not (c > 0) for c in base):
            raise CertifyError(f"a gamma profile needs {r} positive ratios, got {list(profile)}")
    return tuple(c / min(base) for c in base)


def _policy_inputs(nf: NormalForm, mu: sympy.Expr, certificate: Certificate | None = None) -> dict:
    """Several inputs: u of the declared min-norm filter with mu(x, u) = mu (and the [filter] equalities),
    or with certify's designed equalities when the certificate is about them (certify.synthesis.mimo_policy)."""
    from certify.analysis.reference import reference_expressions

    problem = nf.problem
    u_ref, _ = reference_expressions(problem)
    rows = [list(nf.LgLf)]
    targets = [mu - (nf.mu - sum(nf.LgLf[j] * u for j, u in enumerate(nf.inputs)))]
    equalities = problem.filter.equalities
    if certificate is not None and "design" in (certificate.zero_dynamics or {}):
        from certify.synthesis.mimo_policy import design_policy

        design = design_policy(nf)
        if isinstance(design, str):
            raise CertifyError(f"the certificate's designed policy does not apply to this problem: {design}")
        equalities = design.equalities
    for equality in equalities:
        rows.append([sympy.diff(equality, u) for u in nf.inputs])
        targets.append(-equality.subs({u: 0 for u in nf.inputs}))
    M, c, u_ref = sympy.Matrix(rows), sympy.Matrix(targets), sympy.Matrix(list(u_ref))
    u = u_ref + M.T * (M * M.T).inv() * (c - M * u_ref)
    return dict(zip(nf.inputs, u))


def polynomial_kappa(nf: NormalForm, certificate: Certificate) -> sympy.Expr:
    """The certificate's polynomial kappa(eta) at the problem's gamma (over eta1..), built from numbers.

    The designed square (``design`` "square of ...") is rebuilt from mu_e, K, eta_e as
    (2 mu_e - K (eta - eta_e))^2 / (4 mu_e), so kappa >= 0 holds exactly; a user kappa is the
    problem's [feedback] kappa at gamma = gamma_min. Both are compared with the stored expression.
    """
    from certify.model.expressions import parse_expression
    from certify.model.problem import GAMMA

    kappa = certificate.kappa or {}
    eta = list(nf.eta_symbols)
    stored = parse_expression(kappa["expression"], {str(s): s for s in eta}, key="kappa.expression")
    if kappa.get("kind") == "saturated-polynomial":
        return _saturated_argument(stored, eta)
    if kappa.get("kind") == "polynomial" and "square" in str(kappa.get("design", "")):
        mu_e = sympy.Float(kappa["mu_e"])
        deviation = sum((sympy.Float(k) * (s - sympy.Float(c)) for k, s, c in zip(kappa["K"], eta, kappa["eta_e"])),
                        sympy.Integer(0))
        built = (2 * mu_e - deviation) ** 2 / (4 * mu_e)
    elif kappa.get("kind") == "user" and nf.problem.kappa is not None:
        built = nf.problem.kappa.subs(GAMMA, sympy.nsimplify(min(nf.cascade.gamma)))
    else:
        built = stored
    if not all(sympy.expand(e).is_polynomial(*eta) for e in (built, stored)):
        if not (needs_recast(nf) and _trig_polynomial(built, eta) and _trig_polynomial(stored, eta)):
            raise CertifyError(f"kappa = {sympy.sstr(stored)} is neither polynomial in eta nor polynomial in sin and "
                               "cos of eta coordinates of a recast closed loop")
        if sympy.simplify(sympy.expand_trig(built - stored)) != 0:
            raise CertifyError("the certificate's kappa expression does not match the kappa rebuilt from its numbers")
        return built
    gap = sympy.Poly(sympy.expand(built - stored), *eta) if eta else None
    scale = max([1.0] + [abs(float(c)) for c in sympy.Poly(sympy.expand(stored), *eta).coeffs()])
    if gap is not None and any(abs(float(c)) > 1e-9 * scale for c in gap.coeffs()):
        raise CertifyError("the certificate's kappa expression does not match the kappa rebuilt from its numbers")
    return built


def _trig_polynomial(expr: sympy.Expr, eta) -> bool:
    """Whether expr is a polynomial in eta and in sin / cos of single eta coordinates (what the recast takes)."""
    atoms = list(expr.atoms(sympy.sin, sympy.cos))
    if any(a.args[0] not in eta for a in atoms):
        return False
    placeholders = [sympy.Dummy() for _ in atoms]
    plain = sympy.expand(expr).xreplace(dict(zip(atoms, placeholders)))
    return plain.is_polynomial(*eta, *placeholders)


def nonnegative_by_form(expr: sympy.Expr, eta) -> dict | None:
    """Why kappa >= 0 at every state, from its form alone, or None. Two forms (exact sympy arithmetic):

    * ``square``: expr = c a^2 with a constant c > 0 (sympy.factor_list: every factor of even multiplicity);
    * ``circle-affine``: expr = c0 + alpha sin(eta_j) + beta cos(eta_j) for one coordinate eta_j with rational
      c0 >= 0 and c0^2 >= alpha^2 + beta^2 (its minimum over the angle is c0 - sqrt(alpha^2 + beta^2)).

    Either way no region-bound proof of kappa >= 0 is needed (the composite region may be any subset)."""
    expr = sympy.expand(expr)
    for x in eta:
        s, c = sympy.sin(x), sympy.cos(x)
        plain = expr.xreplace({s: sympy.Symbol("_s"), c: sympy.Symbol("_c")})
        if plain.free_symbols <= {sympy.Symbol("_s"), sympy.Symbol("_c")} and plain.free_symbols and \
                sympy.Poly(plain, sympy.Symbol("_s"), sympy.Symbol("_c")).total_degree() == 1:
            poly = sympy.Poly(plain, sympy.Symbol("_s"), sympy.Symbol("_c"))
            alpha, beta = poly.coeff_monomial((1, 0)), poly.coeff_monomial((0, 1))
            c0 = poly.coeff_monomial((0, 0))
            if all(v.is_Rational for v in (alpha, beta, c0)) and c0 >= 0 and c0**2 >= alpha**2 + beta**2:
                return {"form": "circle-affine", "angle": x}
            return None
    c, factors = sympy.factor_list(expr)
    if not factors or not (c.is_number and c > 0) or any(m % 2 for _, m in factors):
        return None
    return {"form": "square", "c": c, "root": sympy.Mul(*[f ** (m // 2) for f, m in factors])}


def _form_in_e(form: dict, eta_sub: dict) -> dict:
    """A ``nonnegative_by_form`` record moved to the closed loop's coordinates e (eta = eta_e + e)."""
    if form["form"] == "square":
        return form | {"root": form["root"].subs(eta_sub)}
    (coordinate,) = eta_sub[form["angle"]].free_symbols  # eta_j = eta_e,j + e_j
    return form | {"angle": coordinate}


def _saturated_argument(stored: sympy.Expr, eta) -> sympy.Expr:
    """p of a stored kappa = max(0, p(eta)) (kind saturated-polynomial), refused unless it has that form."""
    if isinstance(stored, sympy.Max) and len(stored.args) == 2 and 0 in stored.args:
        (p,) = [a for a in stored.args if a != 0]
        if sympy.expand(p).is_polynomial(*eta):
            return sympy.expand(p)
    raise CertifyError(f"kappa = {sympy.sstr(stored)} is not max(0, p) with p polynomial in eta")


def kappa_expression(certificate: Certificate, nf: NormalForm) -> sympy.Expr | None:
    """kappa(eta) over eta1.. and gamma for simulations, including polynomial kinds (following gamma as
    ``gamma_scaling`` says); other kinds as certify.validation.validate.kappa_expression."""
    from certify.model.problem import GAMMA
    from certify.synthesis.kappa import kappa_expression as base_expression

    kappa = certificate.kappa or {}
    if kappa.get("kind") not in POLYNOMIAL_KINDS:
        return base_expression(certificate, nf)
    base = polynomial_kappa(nf, certificate)
    if kappa.get("kind") == "saturated-polynomial":
        base = sympy.Max(0, base)  # polynomial_kappa gives p of max(0, p)
    scaling = kappa.get("gamma_scaling")
    if scaling:
        base = (GAMMA / sympy.Float(scaling["gamma_min"])) ** scaling["power"] * base
    return base


def _recorded_point(certificate: Certificate, eta_e: np.ndarray, fallback: tuple) -> tuple:
    """(eta_e, mu_e, True) from the zero-dynamics proof's exact rational equilibrium (``proof.equilibrium``, re-proved
    by certify check; a designed kappa's rest point that is not dyadic, so exact_shift's solve at the float mu_e misses
    it), when its floats are the stored eta_e; else ``fallback``."""
    record = (certificate.proof or {}).get("equilibrium") or {}
    if record.get("kind") != "exact":
        return fallback
    try:
        point = [sympy.Rational(f.numerator, f.denominator) for f in map(Fraction, map(str, record["eta"]))]
        mu = Fraction(str(record["mu"]))
    except (TypeError, ValueError, KeyError, ZeroDivisionError):  # (an angle 2*atan(t): not this route)
        return fallback
    mu = sympy.Rational(mu.numerator, mu.denominator)
    if len(point) != len(eta_e) or any(abs(float(v) - float(x)) > 1e-12 * max(1.0, abs(float(x)))
                                       for v, x in zip(point, eta_e)):
        return fallback
    return point, mu, True


def closed_loop(nf: NormalForm, certificate: Certificate, profile: Sequence[float] | None = None) -> ClosedLoop:
    """Build the closed loop of the module docstring from the zero-dynamics certificate.

    Long because it is one derivation (eq. error-dynamics) whose steps share the scaled symbols w, e, D(s), Gamma(s) and the closures over them; split, every helper would take the same eight arguments.
    """
    kappa = certificate.kappa or {}
    kind = kappa.get("kind")
    if kind not in ("constant", "saturated-linear", *POLYNOMIAL_KINDS):
        raise CertifyError(f"no composite certificate for a kappa of kind {kind!r} (constant, saturated-linear, "
                           "polynomial and user are supported)")
    if nf.inversion.leftover:
        raise CertifyError("the closed loop keeps states that x -> (phi, eta) cannot express")
    square_root = None
    if kind in POLYNOMIAL_KINDS and kind != "saturated-polynomial" and needs_recast(nf):
        square_root = nonnegative_by_form(polynomial_kappa(nf, certificate), list(nf.eta_symbols))
    # kappa >= 0 proved on {V <= rho} only: the polynomial composite proves it again on its own outer set B
    # (certify.gamma.composite: kappa - t (1 - z'Mz) SOS); the recast route refuses such a kappa with its own reason
    kappa_on_region = "kappa_nonnegative" in (certificate.proof or {}) and square_root is None and \
        kind != "saturated-polynomial"  # max(0, p) >= 0 everywhere by construction
    if kappa_on_region and kind not in POLYNOMIAL_KINDS:
        raise CertifyError(f"kappa >= 0 is proved on the zero-dynamics region {{V <= rho}} only; a composite region "
                           f"with its own proof of kappa >= 0 exists for polynomial kappas, not for kind {kind!r}")
    r, N = nf.relative_degree, len(nf.eta)
    ratios = _ratios(nf, profile)
    gamma_ref = float(min(nf.cascade.gamma))
    eta_e = np.array(certificate.eta_e, dtype=float)
    mu_e = float(kappa.get("mu_e", certificate.mu_e or 0.0))
    K = np.array(kappa["K"], dtype=float) if kind == "saturated-linear" else None
    polynomial_kind = kind in POLYNOMIAL_KINDS
    kappa_eta = polynomial_kappa(nf, certificate) if polynomial_kind else None
    notes = []
    scaling = kappa.get("gamma_scaling")
    if scaling:
        power = int(scaling["power"])
        if abs(float(scaling["gamma_min"]) - gamma_ref) > 1e-12:
            raise CertifyError("kappa's gamma_scaling refers to another gamma_min")
    elif kind == "constant" and nf.internal_sees_only_h:
        power = r
        notes.append("the constant kappa = mu_e carries no gamma_scaling; it is taken to follow gamma as "
                     "mu_e (gamma/gamma_ref)^r, which keeps h_e = Gamma_1 mu_e and the zero dynamics fixed (a fixed "
                     "mu_e would move h_e = mu_e / (gamma_1...gamma_r) and with it the equilibrium)")
    else:
        power = 0
    names = tuple([f"w{i + 1}" for i in range(r)] + [f"e{j + 1}" for j in range(N)])
    w = [sympy.Symbol(n, real=True) for n in names[:r]]
    e = [sympy.Symbol(n, real=True) for n in names[r:]]
    symbols = w + e
    gammas = [sympy.nsimplify(c) * sympy.nsimplify(gamma_ref) * S for c in ratios]
    cas = cascade(gammas)
    D = sympy.diag(*[S**i for i in range(r)])
    eta_point, mu_value, exact_point = exact_shift(nf, eta_e, mu_e)
    if not exact_point:
        eta_point, mu_value, exact_point = _recorded_point(certificate, eta_e, (eta_point, mu_value, exact_point))
    if exact_point and any(sympy.Rational(float(x)) != v for x, v in zip(eta_e, eta_point)):
        notes.append(f"the closed loop is shifted by the exact equilibrium eta_e = ({', '.join(map(sympy.sstr, eta_point))}) "
                     "(an exact root of q(eta, mu_e) = 0, not the float stored), so its flow has no rounding constant terms")
    eta = [v + ej for v, ej in zip(eta_point, e)]
    eta_sub = dict(zip(nf.eta_symbols, eta))
    sigma = S**power

    def raw_flows(kappa_ref: sympy.Expr, expand: bool = True, at: dict | None = None) -> list[sympy.Expr]:
        mu = sigma * kappa_ref
        shift = eta_sub if at is None else at  # (exact_flows: the stored floats read exactly)
        phi = cas.Gamma * mu + D * sympy.Matrix(w)
        xi_of_phi = dict(zip(nf.xi_symbols, cas.T.inv() * phi))
        tidy = sympy.expand if expand else (lambda x: x)
        if nf.multi_input:
            inputs = _policy_inputs(nf, nf_mu_symbol, certificate)
            q_x = [expr.subs(inputs) for expr in nf.internal_x]
            q_x = [expr.subs(nf_mu_symbol, mu) for expr in q_x]
            q = [tidy(expr.subs(nf.inversion.solved).subs(xi_of_phi).subs(shift)) for expr in q_x]
            if "design" in (certificate.zero_dynamics or {}):  # the designed equalities cancel exactly
                q = [tidy(sympy.simplify(expr)) for expr in q]
        else:
            q = [tidy(expr.subs(xi_of_phi).subs(shift)) for expr in nf.internal_xi]
        dkappa = [sympy.diff(sigma * kappa_ref, ej) for ej in e]
        kappa_dot = sum((dk * qj for dk, qj in zip(dkappa, q)), sympy.Integer(0))
        A_ref = cascade([sympy.nsimplify(c) * sympy.nsimplify(gamma_ref) for c in ratios]).A_gamma
        w_dot = S * (A_ref * sympy.Matrix(w)) - (D.inv() * cas.Gamma) * kappa_dot
        return [*list(w_dot), *q]

    def flows(kappa_ref: sympy.Expr, saturated: bool) -> tuple[Laurent, ...]:
        return tuple(laurent(x, symbols, names) for x in raw_flows(kappa_ref))

    def state_in_z(state, mu: sympy.Expr, at: dict | None = None) -> sympy.Expr:
        phi = cas.Gamma * mu + D * sympy.Matrix(w)
        xi_of_phi = dict(zip(nf.xi_symbols, cas.T.inv() * phi))
        return nf.inversion.solved[state].subs(xi_of_phi).subs(eta_sub if at is None else at)

    def box_inequalities(mu_ref: sympy.Expr, shift: dict) -> list[sympy.Expr]:
        """(x - lo)(hi - x) >= 0 per bounded state, in z under the constant kappa_ref = mu_ref, shifted by ``shift``."""
        phi = cas.Gamma * (sigma * mu_ref) + D * sympy.Matrix(w)
        xi_of_phi = dict(zip(nf.xi_symbols, cas.T.inv() * phi))
        out = []
        for state, (lo, hi) in nf.problem.bounds.items():
            x_expr = nf.inversion.solved[state].subs(xi_of_phi).subs(shift)
            out.append(sympy.expand((x_expr - lo) * (hi - x_expr)))
        return out

    from certify.analysis.zero_dynamics import MU as nf_mu_symbol

    pieces = []
    if kind == "saturated-polynomial":
        p_e = sympy.expand(kappa_eta.subs(eta_sub))
        try:
            on, off = flows(p_e, False), flows(sympy.Integer(0), True)
        except (CertifyError, sympy.PolynomialError, ValueError, TypeError) as error:
            raise CertifyError(f"the closed loop under kappa = max(0, p) is not polynomial in (dphi, eta): {error}") \
                from error
        p_z = Polynomial.from_sympy(p_e, symbols)
        pieces.append(Piece("unsaturated (p > 0)", on, (p_z,), True, False))
        pieces.append(Piece("saturated (p <= 0)", off, (-1.0 * p_z,), False, False))
        notes.append("kappa = max(0, p): two polynomial pieces {p >= 0} (mu = p) and {p <= 0} (mu = 0), each "
                     "certified on the outer ellipsoid with an SOS multiplier of its half-set")
    elif polynomial_kind and not needs_recast(nf):
        kappa_e = sympy.expand(kappa_eta.subs(eta_sub))
        try:
            sympy.Poly(kappa_e, *e)
        except sympy.PolynomialError as error:
            raise CertifyError(f"kappa(eta) = {sympy.sstr(kappa_eta)} is not a polynomial: the composite SOS "
                               "certificate needs a polynomial closed loop") from error
        try:
            flow = flows(kappa_e, False)
        except (CertifyError, sympy.PolynomialError, ValueError, TypeError) as error:
            raise CertifyError("the closed loop under the polynomial kappa is not polynomial in (dphi, eta) "
                               f"(sin/cos or rational terms need recasting, which the composite certificate does "
                               f"for a fixed-input (constant) kappa only): {error}") from error
        pieces.append(Piece("polynomial kappa", flow, (), True, all(p.degree <= 1 for f in flow for p in f.values())))
        notes.append("polynomial kappa: the closed loop is polynomial in z (no recasting), so the SOS identity holds "
                     "for every z and the certificate is the region {W <= 1}, not a subset of the domain box; "
                     "whether the region lies in the domain is sampled and reported")
    elif polynomial_kind and needs_recast(nf):
        if square_root is None:
            raise CertifyError(f"kappa = {sympy.sstr(kappa_eta)} on a recast closed loop: the composite needs kappa >= 0 "
                               "at every state by its form (c a^2 with c > 0, or c0 + alpha sin + beta cos of one "
                               "coordinate with c0 >= sqrt(alpha^2 + beta^2)); this kappa is neither")
        kappa_e = kappa_eta.subs(eta_sub)
        kappa_num = sympy.lambdify(list(nf.eta_symbols), kappa_eta, modules="numpy")
        near = None
        if not exact_point:  # a candidate exact rest point behind the floats (kept only if the loop rests there)
            point = rest_circle_point(nf, eta_e)
            at = dict(zip(nf.eta_symbols, [v + ej for v, ej in zip(point, e)]))
            near = (point, raw_flows(kappa_eta.subs(at), expand=False, at=at),
                    {state: state_in_z(state, sigma * kappa_eta.subs(at), at) for state in nf.problem.bounds},
                    kappa_eta.subs(at))
        return recast_closed_loop(nf, names, w, e, raw_flows(kappa_e, expand=False),
                                   {state: state_in_z(state, sigma * kappa_e) for state in nf.problem.bounds},
                                   ratios=ratios, gamma_ref=gamma_ref, eta_e=eta_e, mu_e=mu_e, power=power,
                                   notes=notes, kind=kind, kappa=(kappa_e, _form_in_e(square_root, eta_sub),
                                                                  lambda eta0, ee: float(kappa_num(*eta0))),
                                   exact_point=eta_point if exact_point else None, near=near)
    elif kind == "constant" and needs_recast(nf):
        near = None
        if not exact_point:  # a Krawczyk-boxed equilibrium: the loop rebuilt exactly at a rational circle point
            point = circle_point(nf, eta_e)
            at = dict(zip(nf.eta_symbols, [v + ej for v, ej in zip(point, e)]))
            mu_near = sympy.Rational(float(mu_e))
            near = (point, raw_flows(mu_near, expand=False, at=at),
                    {state: state_in_z(state, sigma * mu_near, at) for state in nf.problem.bounds})
        return recast_closed_loop(nf, names, w, e, raw_flows(mu_value, expand=False),
                                   {state: state_in_z(state, sigma * mu_value) for state in nf.problem.bounds},
                                   ratios=ratios, gamma_ref=gamma_ref, eta_e=eta_e, mu_e=mu_e, power=power,
                                   notes=notes, exact_point=eta_point if exact_point else None, near=near)
    elif kind == "constant":
        flow = flows(mu_value, False)
        linear = all(p.degree <= 1 for f in flow for p in f.values())
        pieces.append(Piece("fixed input", flow, (), True, linear))
    else:
        deviation = sum((sympy.Float(k) * ej for k, ej in zip(K, e)), sympy.Integer(0))
        unsat = flows(mu_value - deviation, False)
        sat = flows(sympy.Integer(0), True)
        Ke = Polynomial.from_sympy(deviation - mu_value, symbols)
        pieces.append(Piece("unsaturated (kappa > 0)", unsat, (-1.0 * Ke,), True, True))
        pieces.append(Piece("saturated (kappa = 0)", sat, (Ke,), False, True))

    box, box_text, box_exact = [], [], []
    domain = []
    if polynomial_kind:
        phi = cas.Gamma * (sigma * sympy.expand(kappa_eta.subs(eta_sub))) + D * sympy.Matrix(w)
        xi_of_phi = dict(zip(nf.xi_symbols, cas.T.inv() * phi))
        for state, (lo, hi) in nf.problem.bounds.items():
            x_expr = nf.inversion.solved[state].subs(xi_of_phi).subs(eta_sub)
            domain.append((laurent(sympy.expand(x_expr - lo), symbols, names),
                           laurent(sympy.expand(hi - x_expr), symbols, names), f"{sympy.sstr(lo)} <= {state} <= "
                           f"{sympy.sstr(hi)}"))
    elif nf.linear is None and nf.problem.bounds:
        box_exact = box_inequalities(mu_value, eta_sub)
        box.extend(laurent(g, symbols, names) for g in box_exact)
        box_text.extend(f"{sympy.sstr(lo)} <= {state} <= {sympy.sstr(hi)}" for state, (lo, hi) in
                        nf.problem.bounds.items())
        if nf.problem.constraints:
            notes.append("the domain's extra constraints are not used by the composite certificate (bounds only)")
    elif nf.problem.bounds:
        notes.append("linear system: the composite certificate is global in x (the domain bounds are not needed)")

    kappa_num = sympy.lambdify(list(nf.eta_symbols), kappa_eta, modules="numpy") if polynomial_kind else None

    def kappa_of(eta0: np.ndarray, ee: np.ndarray) -> float:
        if kappa_num is not None:
            value = float(kappa_num(*eta0))
            return max(0.0, value) if kind == "saturated-polynomial" else value
        return mu_e if K is None else max(0.0, mu_e - float(K @ ee))

    z_of_x = z_of_x_map(nf, ratios, gamma_ref, eta_e, power, kappa_of)

    def exact_flows(require_rest: bool = True) -> tuple | None:
        """(per piece its flow, the box, per piece its half-spaces, how) from exact numbers only, or why not (a str):
        see exact_loop_data (``require_rest=False``: a Krawczyk-boxed equilibrium's float shift, not a rest point)."""
        return exact_loop_data(kind, kappa, nf, e, eta_e, mu_e, K, pieces, raw_flows, box_inequalities,
                               (eta_sub, mu_value) if exact_point else None, bool(box_exact), require_rest)

    powers = sorted({k for piece in pieces for f in piece.flow for k in f} | {k for g in box for k in g})
    return ClosedLoop(names, r, tuple(pieces), tuple(box), tuple(box_text), gamma_ref, ratios, eta_e, kind, power,
                      mu_e, K, nf.internal_sees_only_h, tuple(notes), z_of_x, tuple(powers), tuple(domain),
                      None if kappa_eta is None else laurent(sympy.expand(kappa_eta.subs(eta_sub)), symbols, names)[0],
                      exact_flows=exact_flows, kappa_on_region=kappa_on_region)
