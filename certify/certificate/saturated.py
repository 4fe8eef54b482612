"""Re-check of the saturated polynomial feedback kappa = max(0, p) (certify.synthesis.saturated_polynomial).

``check_saturated_polynomial`` (the proof): V is its Gram form (or, in the region-of-attraction form, a
fixed quadratic w'Pw with P - eps I > 0, exact LDL'); the identities V_positive (domain-wide form),
V_decrease_on and V_decrease_off are rebuilt from V, the flows, p, the region and the multipliers
and proved by the SOS engine's exact check (rebuilt in rational arithmetic from the exact Gram
multipliers, certify.certificate.exact_rebuild); {V <= rho} lies in the domain (as for check_sos).
``rebuild_pieces`` (issue 14): p, q(eta, p) and q(eta, 0) written exactly in the proof's coordinates
w = z(eta) - z_e, z_e the stored floats read as the exact rationals they are (certify.certificate.exact_flow's
``stored_coordinates``). p and flow_off need no rest point at w = 0 (the off piece p <= 0 excludes the
equilibrium), so the exact identities use them in place of the stored copies (the difference is absorbed into the
Gram matrices, exactly); flow_on does where it vanishes exactly at w = 0, else (an irrational equilibrium: no exact
shift exists, and no identity with eps > 0 can hold for a flow that vanishes at w* != 0) the stored flow_on stays.
``check_saturated_numbers`` (the numbers): the stored p and both flows are the exact ones' float form (per
coefficient; sampled only where the exact rebuild is impossible, and the line says why), and the certificate's
kappa is max(0, p).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import sympy

from certify.analysis.zero_dynamics import MU
from certify.certificate.check_report import CheckReport
from certify.certificate.exact_flow import STORED_SHIFT_ROUNDING, stored_coordinates, stored_shift_gap
from certify.certificate.exact_rebuild import gram_form, has_exact, multipliers_psd, saturated_identities
from certify.certificate.numbers import _eta_names, _sample_eta, kappa_of
from certify.certificate.proofs import _check_sublevel
from certify.certificate.provenance import Derived
from certify.gamma.loop import IDENTITY_TOLERANCE, gram_polynomial, replace_identity
from certify.model.expressions import parse_expression
from certify.sos import Polynomial, RationalPolynomial, check_certificate
from certify.synthesis import lmi


@dataclass(frozen=True)
class ExactPieces:
    """p, flow_on and flow_off of max(0, p) exactly in the proof's coordinates (module docstring), or why not."""

    p: RationalPolynomial | None
    flow_on: tuple[RationalPolynomial, ...] | None
    flow_off: tuple[RationalPolynomial, ...] | None
    reason: str
    boxed: bool = False  # proof.equilibrium is the closed loop's Krawczyk box (certify.certificate.equilibrium)

    def identities_data(self) -> dict:
        """The exact data the identities use: p and flow_off, and flow_on where it vanishes at w = 0; with a box,
        flow_on less its constant F_on(0) (certify.certificate.robust_equilibrium proves the true one about e*)."""
        if self.p is None:
            return {}
        on = self.flow_on if self.on_rest_point else self.on_less_offset() if self.boxed else None
        return {"p": self.p, "flow_off": self.flow_off, "flow_on": on}

    def on_less_offset(self) -> tuple[RationalPolynomial, ...]:
        return tuple(RationalPolynomial(f.nvars, {m: c for m, c in f.terms.items() if any(m)}) for f in self.flow_on)

    @property
    def on_rest_point(self) -> bool:
        return self.flow_on is not None and all(f.terms.get((0,) * f.nvars, 0) == 0 for f in self.flow_on)


def _saturated_p(data: dict[str, Any], derived: Derived) -> sympy.Expr | None:
    """p of the certificate's kappa = max(0, p), rebuilt from its data; None when kappa is not of that form."""
    kappa = kappa_of(data, derived)
    inner = [a for a in kappa.args if a != 0] if isinstance(kappa, sympy.Max) and len(kappa.args) == 2 else []
    return inner[0] if len(inner) == 1 else None


def rebuild_pieces(data: dict[str, Any], derived: Derived | None) -> ExactPieces | None:
    """The exact pieces of the module docstring; None when the file is no certified max(0, p) certificate."""
    if (derived is None or (data.get("kappa") or {}).get("kind") != "saturated-polynomial"
            or data.get("verdict") != "certified"):
        return None
    p_expr = _saturated_p(data, derived)
    if p_expr is None or p_expr.has(sympy.Float):
        return ExactPieces(None, None, None, "p is not an expression with exact rationals")
    zd = derived.zd
    coordinates = stored_coordinates(data, zd)
    if isinstance(coordinates, str):
        return ExactPieces(None, None, None, coordinates)
    p = coordinates.polynomial(p_expr)
    on = coordinates.flow([q.subs(MU, p_expr) for q in zd.q])
    off = coordinates.flow([q.subs(MU, 0) for q in zd.q])
    if p is None or on is None or off is None:
        return ExactPieces(None, None, None, "p or q is not a rational polynomial in the stored coordinates")
    boxed = ((data.get("proof") or {}).get("equilibrium") or {}).get("closed_loop") is not None
    return ExactPieces(p, on, off, "p and q at the stored z_e read exactly", boxed)


def check_saturated_polynomial(data: dict[str, Any], report: CheckReport, pieces: ExactPieces | None = None) -> None:
    """The two-piece SOS certificate of max(0, p), rebuilt from the file (module docstring; ``pieces``: p and the
    flows rebuilt exactly from the problem, ``rebuild_pieces``)."""
    V = Polynomial.from_dict(data["V"]["polynomial"])
    names = V.variables
    proof = data["proof"]
    p = Polynomial.from_dict(proof["p"])
    flows = {piece: [Polynomial.from_dict(f) for f in proof[f"flow_{piece}"]] for piece in ("on", "off")}
    inequalities = [Polynomial.from_dict(g) for g in data["region"].get("constraints", [])]
    equalities = [Polynomial.from_dict(e) for e in data["region"].get("equalities", [])]
    multipliers = {k: Polynomial.from_dict(v) for k, v in proof.get("multipliers", {}).items() if isinstance(v, dict)}
    roa = proof.get("multipliers", {}).get("rho_multiplier") == "r"
    eps = float(proof["epsilon"])
    sos = proof["sos"]
    grams = {g["name"]: g for g in sos["grams"]}
    zero = Polynomial.zero(names)
    norm2 = sum((x * x for x in Polynomial.variables_of(names)), zero)
    rebuilt = {}
    if roa:
        P = lmi.rational_matrix(lmi.quadratic_matrix(V, names, strict=True))
        report.add("max(0, p): V = w'Pw with P - eps I > 0 (exact LDL')", V.degree == 2 and lmi.exact_positive_definite(
            P - sympy.Rational(lmi.rational(eps)) * sympy.eye(len(names))), "")
        rho = float(data["region"]["rho"])
    else:
        if has_exact(sos):
            report.add("max(0, p): V (as stored) is its Gram form with a PSD Gram (exact rational arithmetic)",
                       *gram_form(data["V"]["polynomial"], sos))
        else:
            gap = float(np.abs((V - gram_polynomial(grams["V"], names)).coefficients).max(initial=0.0))
            report.add("max(0, p): V equals its Gram form (float, 1e-8)", gap <= 1e-8, f"max coefficient gap {gap:.3g}")
        positive = V - eps * norm2
        for k, e in enumerate(equalities):
            positive = positive - multipliers[f"l{k}"] * e
        rebuilt["V_positive"] = positive
    for piece, sign in (("on", 1.0), ("off", -1.0)):
        expr = -sum((V.diff(n) * f for n, f in zip(names, flows[piece])), zero) - eps * norm2
        expr = expr - sign * gram_polynomial(grams[f"{piece}_p"], names) * p
        if roa:
            expr = expr - gram_polynomial(grams[f"{piece}_r"], names) * (rho - V)
        else:
            for i, g in enumerate(inequalities):
                expr = expr - gram_polynomial(grams[f"{piece}_s{i}"], names) * g
            for k, e in enumerate(equalities):
                expr = expr - multipliers[f"{piece}_m{k}"] * e
        rebuilt[f"V_decrease_{piece}"] = expr
    gaps = [replace_identity(identity, rebuilt[identity["name"]]) for identity in sos["identities"]
            if identity["name"] in rebuilt]
    report.add("max(0, p): the stored identities are the ones rebuilt (V, both pieces)",
               len(gaps) == len(rebuilt) and max(gaps, default=0.0) <= IDENTITY_TOLERANCE,
               f"{len(gaps)} of {len(rebuilt)}, max relative gap {max(gaps, default=0.0):.3g}")
    exact = pieces.identities_data() if pieces is not None and has_exact(sos) else {}
    passed, how, detail = check_certificate(sos, saturated_identities(data, exact) if has_exact(sos) else rebuilt)
    used = ("" if not exact else "; for p and both flows rebuilt exactly from the problem, flow_on less its constant "
            "F_on(0) at the Krawczyk-boxed rest point, which the robust line proves about" if pieces.boxed and
            not pieces.on_rest_point else "; for p and both flows rebuilt exactly from the problem"
            if exact["flow_on"] is not None
            else "; for p and flow_off rebuilt exactly from the problem, the stored flow_on: w = 0 (the stored z_e) is "
                 "not an exact rest point of the on piece, so no exact shift exists")
    report.add(f"max(0, p): decrease on p >= 0 (mu = p) and on p <= 0 (mu = 0), SOS with PSD Gram matrices ({how}"
               f"{used})", passed, detail)
    report.add("max(0, p): the multipliers are SOS", *multipliers_psd(sos, [name for name in grams if name != "V"]))
    _check_sublevel(data, V, inequalities, equalities, names, report)


def check_saturated_numbers(data: dict[str, Any], derived: Derived, report: CheckReport,
                            pieces: ExactPieces | None = None) -> None:
    """p and the two flows are the system's in w (exact per coefficient where ``pieces`` holds them, else sampled),
    and kappa is max(0, p)."""
    if (data.get("kappa") or {}).get("kind") != "saturated-polynomial" or data.get("verdict") != "certified":
        return
    p_expr = _saturated_p(data, derived)
    report.add("max(0, p): the kappa expression is max(0, p) with p polynomial after recasting", p_expr is not None, "")
    if p_expr is None:
        return
    proof = data["proof"]
    if pieces is not None and pieces.p is not None:
        gap, _ = stored_shift_gap([proof["p"], *proof["flow_off"]], (pieces.p, *pieces.flow_off), drop_constant=False)
        on_gap, residual = stored_shift_gap(proof["flow_on"], pieces.flow_on, drop_constant=False)
        gap = max(gap, on_gap)
        same = list(Polynomial.from_dict(proof["p"]).variables) == list(data["V"]["z_of_eta"])
        report.add("max(0, p): p and the flows of both pieces are the float form of the re-derived zero dynamics, "
                   f"rebuilt exactly in the proof's coordinates from {pieces.reason} (exact, per coefficient)",
                   same and gap <= STORED_SHIFT_ROUNDING,
                   f"max coefficient gap {gap:.3g} of its component's largest (allowed {STORED_SHIFT_ROUNDING:.2g}); "
                   f"flow_on(0) = {residual:.3g} of its largest" + ("" if pieces.on_rest_point else
                                                                    " (w = 0 is not an exact rest point)"))
        return
    _sampled_pieces(data, derived, p_expr, report, pieces)


def _sampled_pieces(data: dict[str, Any], derived: Derived, p_expr, report: CheckReport, pieces) -> None:
    """p and both flows against the re-derived zero dynamics at 64 points of w (where no exact rebuild exists)."""
    V, proof = data["V"], data["proof"]
    names = _eta_names(derived)
    eta = list(derived.zd.eta)
    w_names = list(V["z_of_eta"])
    z_exprs = [parse_expression(V["z_of_eta"][w], names, key="V.z_of_eta") for w in w_names]
    z_e = np.array(V["z_e"], dtype=float)
    jac = sympy.Matrix(z_exprs).jacobian(eta)
    q_pieces = {"on": [q.subs(MU, p_expr) for q in derived.zd.q], "off": [q.subs(MU, 0) for q in derived.zd.q]}
    functions = {piece: sympy.lambdify(eta, list(jac * sympy.Matrix(q)), modules="numpy")
                 for piece, q in q_pieces.items()}
    z_fun = sympy.lambdify(eta, z_exprs, modules="numpy")
    p_fun = sympy.lambdify(eta, p_expr, modules="numpy")
    p_w = Polynomial.from_dict(proof["p"])
    flows = {piece: [Polynomial.from_dict(f) for f in proof[f"flow_{piece}"]] for piece in ("on", "off")}
    worst = 0.0
    for point in _sample_eta(data, derived, 64):
        w = np.array(z_fun(*point), dtype=float) - z_e
        want = float(p_fun(*point))
        worst = max(worst, abs(float(p_w.evaluate(w)) - want) / max(1.0, abs(want)))
        for piece, function in functions.items():
            expected = np.array(function(*point), dtype=float).ravel()
            got = np.array([f.evaluate(w) for f in flows[piece]], dtype=float)
            worst = max(worst, float(np.max(np.abs(got - expected) / np.maximum(1.0, np.abs(expected)))))
    why = f"; not exact: {pieces.reason}" if pieces is not None else ""
    report.add("max(0, p): p and the flows of both pieces are the re-derived zero dynamics in the proof's coordinates "
               f"(sampled, 64 points{why})", list(p_w.variables) == w_names and worst <= 1e-6,
               f"max relative gap {worst:.3g}")
