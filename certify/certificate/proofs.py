"""The proof checkers, one per method: each rebuilds its claim's inequalities from the stored numbers.

Exact rational LDL' tests for quadratic certificates, the SOS engine's sound Gram test (with the
identities recomputed from V, so a changed coefficient of V or of a Gram matrix breaks them) for
polynomial ones, the eigenvector equations for refutations, and the composite certificate of gamma.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import sympy

from certify.certificate.check_report import CheckReport
from certify.gamma.checks import LESS_OFFSET
from certify.certificate.exact_rebuild import gram_form, multipliers_psd
from certify.gamma.loop import IDENTITY_TOLERANCE, gram_polynomial, replace_identity
from certify.sos import Polynomial, RationalPolynomial, check_certificate
from certify.synthesis import lmi


def check_gamma_section(data, report: CheckReport, exact_flows=None, exact_box=None,
                        exact_halfspaces=None, exact_denominator=None, less_offset: bool = False) -> None:
    """The composite certificate of gamma_min (certify.gamma.search), re-checked from its stored numbers
    (``exact_flows``, ``exact_box``, ``exact_halfspaces``: the pieces' flows, the domain box and the pieces'
    half-spaces rebuilt exactly from the problem, ``exact_denominator`` a recast loop's D,
    certify.certificate.exact_composite; ``less_offset``: the flows are the loop's less its constant at a boxed
    rest point, which certify.certificate.robust_composite then absorbs)."""
    composite = (data.get("gamma") or {}).get("composite")
    if not composite:
        return
    from certify.gamma.checks import check_composite

    try:
        for name, ok, detail in check_composite(composite, exact_flows, exact_box, exact_halfspaces, exact_denominator,
                                              less_offset):
            report.add(name, ok, detail)
    except (KeyError, TypeError, ValueError, IndexError, StopIteration, np.linalg.LinAlgError) as error:
        report.add("composite: structure", False, f"the gamma section is malformed ({type(error).__name__}: {error})")
    check_regional_kappa(data, composite, report)


def check_regional_kappa(data, composite: dict, report: CheckReport, prefix: str = "") -> None:
    """A zero-dynamics proof of kappa >= 0 on {V <= rho} only does not cover the composite's region: the
    composite must then carry its own proof (``kappa_on_region``, re-proved by check_composite)."""
    if "kappa_nonnegative" in (data.get("proof") or {}) and composite.get("kappa_kind") != "saturated-polynomial" \
            and not composite.get("recast"):  # (the recast loop accepts only a kappa >= 0 by its form)
        report.add(f"{prefix}composite: kappa is proved >= 0 on {{V <= rho}} only, so the composite proves kappa >= 0 "
                   "on its own region (certify.gamma.composite._kappa_on_outer_set)",
                   isinstance(composite.get("kappa_on_region"), dict), "")


def check_no_equilibrium(data, report: CheckReport) -> None:
    """A structural refutation: the stored equations q = 0 (with the manifold) have no solution."""
    from certify.model.expressions import parse_expression

    zd = data["zero_dynamics"]
    names = {n: sympy.Symbol(n, real=True) for n in [*zd["eta"], *zd.get("leftover_states", []), "mu"]}
    equations = [parse_expression(e, names, key="proof.equations") for e in data["proof"]["equations"]]
    numerators = [sympy.numer(sympy.together(e)) for e in equations]
    solutions = sympy.solve(numerators, list(names.values()), dict=True)
    report.add("the zero dynamics have no equilibrium (sympy.solve of the stored equations)", solutions == [],
               f"{len(solutions)} solution(s)" if solutions else "no solution")


def _exact(matrix_rows) -> sympy.Matrix:
    return sympy.Matrix([[sympy.Rational(v) for v in row] for row in matrix_rows])


def _linear(data) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    zd = data["zero_dynamics"]
    return np.array(zd["A"], dtype=float), np.array(zd["b"], dtype=float), np.array(zd["d"], dtype=float)


def _check_quadratic(V: dict, A: np.ndarray, alpha4: float, report: CheckReport, label: str) -> sympy.Matrix:
    P_exact = _exact(V["P_exact"])
    P_float = np.array(V["P"], dtype=float)
    mismatch = float(np.abs(np.array(P_exact, dtype=float) - P_float).max())
    report.add(f"{label}: P matches its exact form", mismatch <= 1e-9 * max(1.0, np.abs(P_float).max()),
               f"max |P - P_exact| = {mismatch:.3g}")
    report.add(f"{label}: P > 0 (exact LDL')", lmi.exact_positive_definite(P_exact), "")
    A_exact = lmi.rational_matrix(A)
    L = -(A_exact.T * P_exact + P_exact * A_exact) - sympy.Rational(lmi.rational(alpha4)) * sympy.eye(A.shape[0])
    report.add(f"{label}: A'P + PA + alpha4 I < 0 (exact LDL')", alpha4 > 0 and lmi.exact_positive_definite(L),
               f"alpha4 = {alpha4:.6g}")
    return P_exact


def check_fixed_input(data, report: CheckReport) -> None:
    A, b, d = _linear(data)
    _check_quadratic(data["V"], A, float(data["V"]["alpha4"]), report, "Lyapunov")
    eta_e = np.array(data["eta_e"], dtype=float)
    residual = float(np.abs(A @ eta_e + b * float(data["mu_e"]) + d).max())
    report.add("equilibrium: A eta_e + b mu_e + d = 0", residual <= 1e-8 * max(1.0, np.abs(eta_e).max()),
               f"residual {residual:.3g}")
    report.add("mu_e >= 0", float(data["mu_e"]) >= 0, f"mu_e = {data['mu_e']}")


def check_saturated(data, report: CheckReport) -> None:
    A, b, d = _linear(data)
    kappa = data["kappa"]
    K, mu_e, eta_e = np.array(kappa["K"]), float(kappa["mu_e"]), np.array(kappa["eta_e"])
    constants = data["constants"]
    alpha4 = float(data["V"]["alpha4"])
    report.add("V.alpha4 is the unsaturated piece's decay", alpha4 == float(constants["alpha4_unsaturated"]), "")
    P_exact = _check_quadratic(data["V"], A - np.outer(b, K), alpha4, report, "unsaturated piece")
    residual = float(np.abs(A @ eta_e + b * mu_e + d).max())
    report.add("equilibrium: A eta_e + b mu_e + d = 0", residual <= 1e-8 * max(1.0, np.abs(eta_e).max()),
               f"residual {residual:.3g}")
    piece = data["proof"]["saturated_piece"]
    rho = float(data["region"]["rho"])
    eps, tau1, tau2 = float(piece["epsilon"]), float(piece["tau1"]), float(piece["tau2"])
    P = np.array(P_exact, dtype=float)
    touch = mu_e**2 / float(K @ np.linalg.solve(P, K))
    if rho < touch:
        report.add("saturated piece outside the region (its multipliers and Gram matrix are not needed)", True,
                   f"rho = {rho:.6g} < mu_e^2 / (K P^-1 K') = {touch:.6g}")
        for key in ("gram", "tau1", "tau2", "epsilon"):
            if hasattr(piece, "consume"):
                piece.consume(key)
        return
    # -V' - eps|e|^2 - tau1 (K e - mu_e) - tau2 (rho - e'Pe) as a quadratic form in (1, e)
    n = A.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[1:, 1:] = -(A.T @ P + P @ A) - eps * np.eye(n) + tau2 * P
    linear = 2 * mu_e * (P @ b) - tau1 * K
    M[0, 1:] = M[1:, 0] = linear / 2
    M[0, 0] = tau1 * mu_e - tau2 * rho
    gram = np.array(piece["gram"], dtype=float)
    mismatch = float(np.abs(gram - M).max())
    report.add("saturated piece: Gram matches the recomputed identity", mismatch <= 1e-6 * max(1.0, np.abs(M).max()),
               f"max |G - M| = {mismatch:.3g}")
    report.add("saturated piece: multipliers tau1, tau2 >= 0", tau1 >= 0 and tau2 >= 0, f"tau = ({tau1:.3g}, {tau2:.3g})")
    report.add("saturated piece: M > 0 (exact LDL')", lmi.exact_positive_definite(lmi.rational_matrix(M)),
               f"lambda_min = {np.linalg.eigvalsh(M).min():.3g}")


def check_refutation(data, report: CheckReport) -> None:
    """v'A = lambda v' with v'b >= 0 (real lambda >= 0), or a complex mode w'A = lambda w', w'b = 0, Re lambda >= 0."""
    A, b, d = _linear(data)
    proof = data["proof"]
    lam = complex(*proof["eigenvalue"])
    v = np.array(proof["left_eigenvector"], dtype=float)
    scale = max(1.0, float(np.abs(A).max()))
    if "left_eigenvector_imag" in proof:
        w = v + 1j * np.array(proof["left_eigenvector_imag"], dtype=float)
        residual = float(np.abs(w @ A - lam * w).max())
        report.add("w'A = lambda w' (a complex left eigenvector)", abs(lam.imag) > 1e-12 and residual <= 1e-8 * scale,
                   f"residual {residual:.3g}, lambda = {lam}")
        report.add("w'b = 0: mu cannot reach the mode", abs(complex(w @ b)) <= 1e-9 * max(1.0, float(np.linalg.norm(b))),
                   f"|w'b| = {abs(complex(w @ b)):.3g}")
        report.add("Re lambda >= 0", lam.real >= -1e-12, f"lambda = {lam}")
        report.add("w != 0", float(np.linalg.norm(w)) > 0.5, "")
        return
    residual = float(np.abs(v @ A - lam.real * v).max())
    report.add("v'A = lambda v'", abs(lam.imag) < 1e-12 and residual <= 1e-8 * scale,
               f"residual {residual:.3g}, lambda = {lam}")
    report.add("lambda >= 0", lam.real >= -1e-12, f"lambda = {lam.real:.6g}")
    report.add("v'b >= 0", float(v @ b) >= -1e-12, f"v'b = {float(v @ b):.6g}")
    report.add("v != 0", float(np.linalg.norm(v)) > 0.5, "")


def _check_sublevel(data, V: Polynomial, inequalities, equalities, names, report: CheckReport) -> None:
    """{V <= rho} lies inside the domain: rebuild V - rho_box + t_i g_i - sum l_ik e_k from the file and verify."""
    rho = data["region"].get("rho")
    if rho is None:
        report.add("region is global", not inequalities and data["proof"].get("sublevel") is None,
                   "no domain constraints" if not inequalities else
                   "a global region with domain constraints is not allowed")
        return
    proof = data["proof"].get("sublevel")
    if not inequalities and not proof:
        report.add("{V <= rho}: no domain inequality to stay inside (the decrease proof needs none)", True,
                   f"rho = {rho:.6g}")
        return
    if not proof:
        report.add("{V <= rho} inside the domain", False, "the certificate has no sublevel-set proof")
        return
    rho_box = float(proof["rho"])
    report.add("rho <= the proved sublevel bound", float(rho) <= rho_box * (1 + 1e-12), f"rho = {rho:.6g}, proved "
               f"{{V <= {rho_box:.6g}}} inside the domain")
    sos = proof["sos"]
    grams = {g["name"]: g for g in sos["grams"]}
    multipliers = {k: Polynomial.from_dict(v) for k, v in proof.get("multipliers", {}).items()}
    gaps: list[float] = []
    rebuilt = {}
    for i, g in enumerate(inequalities):
        expr = V - rho_box + gram_polynomial(grams[f"t{i}"], names) * g
        for k, e in enumerate(equalities):
            expr = expr - multipliers[f"l{i}_{k}"] * e
        for identity in sos["identities"]:
            if identity["name"] == f"sublevel{i}":
                gaps.append(replace_identity(identity, expr))
                rebuilt[identity["name"]] = expr
    report.add("{V <= rho} inside the domain: the stored identities are the rebuilt ones",
               max(gaps, default=0.0) <= IDENTITY_TOLERANCE, f"max relative gap {max(gaps, default=0.0):.3g}")
    if isinstance(sos.get("exact"), dict):  # the same identities in rational arithmetic: V as stored, t_i exact
        rebuilt = _exact_sublevel(data, proof, sos, len(names), rebuilt)
    passed, how, detail = check_certificate(sos, rebuilt)
    report.add(f"{{V <= rho}} inside the domain (SOS identities rebuilt from V, {how})", passed, detail)


def _exact_sublevel(data, proof, sos, n: int, names: dict) -> dict:
    """V - rho_box + t_i g_i - sum l_ik e_k per sublevel identity in rational arithmetic (V, rho_box, g_i, e_k, l_ik
    read exactly, t_i the exact Gram matrices whose PSD the multiplier line proves), for the identities in
    ``names``; the float rebuild's products of float Gram copies are not what the exact check should absorb."""
    exact_grams = {g["name"]: g for g in sos["exact"]["grams"]}
    V = RationalPolynomial.from_dict(data["V"]["polynomial"], n)
    rho = RationalPolynomial(n, {(0,) * n: Fraction(float(proof["rho"]))})
    equalities = [RationalPolynomial.from_dict(e, n) for e in data["region"].get("equalities", [])]
    multipliers = {k: RationalPolynomial.from_dict(v, n) for k, v in proof.get("multipliers", {}).items()}
    out = {}
    for i, g in enumerate(data["region"].get("constraints", [])):
        name = f"sublevel{i}"
        if name not in names:
            continue
        t = RationalPolynomial.from_gram(exact_grams[f"t{i}"]["basis"], exact_grams[f"t{i}"]["gram"])
        expr = V - rho + t * RationalPolynomial.from_dict(g, n)
        for k, e in enumerate(equalities):
            expr = expr - multipliers[f"l{i}_{k}"] * e
        out[name] = expr
    return out


def _exact_identities(data, sos, names, rho_multiplier, exact_flow=None) -> dict:
    """V_positive and V_decrease rebuilt in rational arithmetic from the file's numbers (each float read
    exactly): V, the flow, eps, the free multipliers, and the Gram multipliers' exact matrices.

    The same polynomials as ``check_sos``'s float rebuild, without its float rounding of the products,
    so the exact check proves the identities for V exactly as stored and for ``exact_flow`` (the flow
    rebuilt exactly from the problem, certify.certificate.exact_flow) where given, else for the stored flow.
    """
    n = len(names)
    exact_grams = {g["name"]: g for g in sos["exact"]["grams"]}

    def poly(d) -> RationalPolynomial:
        return RationalPolynomial.from_dict(d, n)

    def gram(name) -> RationalPolynomial:
        return RationalPolynomial.from_gram(exact_grams[name]["basis"], exact_grams[name]["gram"])

    proof = data["proof"]
    V = poly(data["V"]["polynomial"])
    flow = list(exact_flow) if exact_flow is not None else [poly(f) for f in proof["flow"]]
    eps = Fraction(float(proof["epsilon"]))
    inequalities = [poly(g) for g in data["region"].get("constraints", [])]
    equalities = [poly(e) for e in data["region"].get("equalities", [])]
    multipliers = {k: poly(v) for k, v in proof.get("multipliers", {}).items() if isinstance(v, dict)}
    norm2 = RationalPolynomial(n, {tuple(int(i == j) * 2 for j in range(n)): Fraction(1) for i in range(n)})
    positive = V - norm2 * eps
    for k, e in enumerate(equalities):
        positive = positive - multipliers[f"l{k}"] * e
    decrease = -RationalPolynomial.sum((V.diff(i) * f for i, f in enumerate(flow)), n) - norm2 * eps
    if rho_multiplier:
        rho = RationalPolynomial(n, {(0,) * n: Fraction(float(data["region"]["rho"]))})
        decrease = decrease - gram(rho_multiplier) * (rho - V)
    else:
        for i, g in enumerate(inequalities):
            decrease = decrease - gram(f"s{i}") * g
        for k, e in enumerate(equalities):
            decrease = decrease - multipliers[f"m{k}"] * e
    return {"V_positive": positive, "V_decrease": decrease}


def check_sos(data, report: CheckReport, exact_flow=None, less_offset: bool = False) -> None:
    """Rebuild both SOS identities from V, the flow and the region in the file, then run the exact test.

    ``exact_flow``: the flow rebuilt exactly from the problem (certify.certificate.exact_flow), which the
    exact identities then use in place of the stored float flow; None where it cannot be rebuilt.
    ``less_offset``: that flow is the true one less its constant F(0) at a Krawczyk-boxed equilibrium's rational
    shift (certify.certificate.robust_equilibrium proves the true flow), and the line says so.
    """
    V = Polynomial.from_dict(data["V"]["polynomial"])
    names = V.variables
    proof = data["proof"]
    flow = [Polynomial.from_dict(f) for f in proof["flow"]]
    inequalities = [Polynomial.from_dict(g) for g in data["region"].get("constraints", [])]
    equalities = [Polynomial.from_dict(e) for e in data["region"].get("equalities", [])]
    multipliers = {k: Polynomial.from_dict(v) for k, v in proof.get("multipliers", {}).items() if isinstance(v, dict)}
    eps = float(proof["epsilon"])
    sos = proof["sos"]
    grams = {g["name"]: g for g in sos["grams"]}
    zero = Polynomial.zero(names)
    w = Polynomial.variables_of(names)
    norm2 = sum((x * x for x in w), zero)
    positive = V - eps * norm2
    for k, e in enumerate(equalities):
        positive = positive - multipliers[f"l{k}"] * e
    V_dot = sum((V.diff(n) * f for n, f in zip(names, flow)), zero)
    decrease = -V_dot - eps * norm2
    rho_multiplier = proof.get("multipliers", {}).get("rho_multiplier")
    if rho_multiplier:  # region-of-attraction form: decrease on {V <= rho}, which lies inside the domain
        decrease = decrease - gram_polynomial(grams[rho_multiplier], names) * (float(data["region"]["rho"]) - V)
    else:
        for i, g in enumerate(inequalities):
            decrease = decrease - gram_polynomial(grams[f"s{i}"], names) * g
        for k, e in enumerate(equalities):
            decrease = decrease - multipliers[f"m{k}"] * e
    rebuilt = {"V_positive": positive, "V_decrease": decrease}
    if "V" in grams and isinstance(sos.get("exact"), dict):
        report.add("V (the claims' V, as stored) is its Gram form m'Q_V m with Q_V PSD (exact rational arithmetic)",
                   *gram_form(data["V"]["polynomial"], sos))
    elif "V" in grams:  # an older certificate without the exact section
        gap = (V - gram_polynomial(grams["V"], names)).coefficients
        report.add("V equals its Gram form m'Q_V m (float, 1e-8)", float(np.abs(gap).max(initial=0.0)) <= 1e-8,
                   f"max coefficient gap {float(np.abs(gap).max(initial=0.0)):.3g}")
    else:  # region-of-attraction form: V is a fixed quadratic form w'Pw
        P = lmi.rational_matrix(lmi.quadratic_matrix(V, names, strict=True))
        report.add("V = w'Pw is a quadratic form with P - eps I > 0 (exact LDL')", V.degree == 2 and
                   lmi.exact_positive_definite(P - sympy.Rational(lmi.rational(eps)) * sympy.eye(len(names))), "")
    gaps = [replace_identity(identity, rebuilt[identity["name"]]) for identity in sos["identities"]
            if identity["name"] in rebuilt]
    report.add("the stored SOS identities are the ones rebuilt from V", max(gaps, default=0.0) <= IDENTITY_TOLERANCE,
               f"max relative gap {max(gaps, default=0.0):.3g}")
    has_exact = isinstance(sos.get("exact"), dict)
    exact_rebuilt = _exact_identities(data, sos, names, rho_multiplier, exact_flow) if has_exact else rebuilt
    passed, how, detail = check_certificate(sos, exact_rebuilt)
    offset = LESS_OFFSET.replace("their", "its") if less_offset else ""
    flow_text = f"the flow rebuilt exactly from the problem{offset}" if has_exact and exact_flow is not None else \
        "the stored flow"
    report.add(f"SOS identities rebuilt from V and {flow_text} hold with PSD Gram matrices ({how})", passed, detail)
    _check_sublevel(data, V, inequalities, equalities, names, report)
    multiplier_grams = [g for name, g in grams.items() if name.startswith("s") and name[1:].isdigit()]
    report.add("inequality multipliers are SOS", *multipliers_psd(sos, [g["name"] for g in multiplier_grams]))
