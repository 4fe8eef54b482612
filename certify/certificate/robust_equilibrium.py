"""An SOS proof about an irrational equilibrium, proved for the true one over its Krawczyk box (issue 14, item 1).

When the equilibrium e* of eta' = q(eta, mu_e) is irrational (sqrt(2), a Cardano root, asin(3/10)), the
certificate carries a box B proved to hold exactly one zero of q (certify.certificate.equilibrium), and the
SOS proof (paper eq. min-phase-lyap, via -V'(w) . F(w) - eps |w|^2 - ... = SOS) is in w = z(eta) - c with c
the stored shift z_e read as the exact rationals its floats are. F_exact(w) (certify.certificate.exact_flow)
is exactly the true flow in w, but c is not z(e*): F_exact(0) != 0, so V(w) itself cannot decrease to 0.

What is proved here, from the file alone: let w* = z(e*) - c. It lies in the interval box W = z(B) - c
(outward-rounded interval arithmetic on the stored box). In u = z(eta) - z(e*) = w - w* the true flow is

    G(u) = F_exact(u + w*) - F_exact(w*)        (F_exact(w*) = 0: e* is an equilibrium; G(0) = 0 exactly)

the domain constraints are g_i(u + w*) >= 0 (the same states), and a circle relation s^2 + c^2 = 1 of a
recast angle is u_s^2 + u_c^2 + 2 z_s* u_s + 2 z_c* u_c = 0 (z* on the circle). Each identity of the proof
(V_positive, V_decrease, sublevel_i) is rebuilt with these in place of the float-shift data: a polynomial
in u whose coefficients are intervals over every w* in W. Its difference to the stored exact p = m'Qm is
written as m' dQ m, each coefficient spread evenly over its Gram slots, so ||dQ||_2 <= ||dQ||_F <= tau with
tau^2 = sum_g e_g^2 / N_g (e_g the coefficient's interval magnitude, N_g its slots). An exact LDL' of Q - tau I
(on the rows that are not facially reduced) proves Q + dQ PSD for every such w*, in particular the true one.
So V(z(eta) - z(e*)), the certificate's V centred at the TRUE equilibrium, satisfies the alpha conditions
with the stored eps for the true zero dynamics, on the stated domain: the claim "the zero dynamics converge
to e* (the equilibrium in the box)" holds exactly, and no float shift enters it.

The saturated feedback max(0, p) (paper Def. 4, certify.synthesis.saturated_polynomial) at an irrational rest point
is proved the same way (``check_robust_saturated``): its box holds the one zero e* of the closed loop q(., p(.)), with
p > 0 on it (certify.certificate.equilibrium); in u the on piece is F_on(u + w*) - F_on(w*) (F_on(w*) = 0 exactly), the
off piece F_off(u + w*) and the sign constraint p(u + w*), each exact in the stored coordinates
(certify.certificate.saturated.rebuild_pieces), and V_decrease_on/off (V_positive, the sublevel identities) are
absorbed as above. A polynomial positive feedback kappa (sos-positive-feedback) at an irrational rest point stores the
closed loop's box (one zero e* of q(., kappa(.))): its flow is F_exact with kappa read exactly, proved as above
(``check_robust_sos``), and its kappa >= 0 proof on {V <= rho} is rebuilt about the same e* (``check_robust_kappa``:
kappa(u + w*), the region's constraints g(u + w*) and circle relations in u), so the region of the claim, its
sublevel set and kappa's sign are all centred at the true rest point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import mpmath

from certify.analysis.enclosure import PRECISION_BITS, Enclosure, box_intervals, exact_of, interval_precision, \
    interval_value
from certify.certificate.check_report import CheckReport
from certify.model.expressions import parse_expression
from certify.sos import RationalPolynomial
from certify.sos.exact import verify_exact
from certify.sos.rational import fraction, psd_by_ldl


class IntervalPolynomial:
    """A polynomial in u whose coefficients are mpmath.iv intervals (``terms``: exponent tuple -> interval)."""

    def __init__(self, nvars: int, terms: dict | None = None) -> None:
        self.nvars, self.terms = nvars, dict(terms or {})

    @classmethod
    def exact(cls, p: RationalPolynomial) -> IntervalPolynomial:
        return cls(p.nvars, {m: point_interval(c) for m, c in p.terms.items()})

    def __add__(self, other: IntervalPolynomial) -> IntervalPolynomial:
        terms = dict(self.terms)
        for m, c in other.terms.items():
            terms[m] = terms[m] + c if m in terms else c
        return IntervalPolynomial(self.nvars, terms)

    def __neg__(self) -> IntervalPolynomial:
        return IntervalPolynomial(self.nvars, {m: -c for m, c in self.terms.items()})

    def __sub__(self, other: IntervalPolynomial) -> IntervalPolynomial:
        return self + (-other)

    def __mul__(self, other: IntervalPolynomial | Fraction | int) -> IntervalPolynomial:
        if not isinstance(other, IntervalPolynomial):  # a rational scalar
            factor = point_interval(Fraction(other))
            return IntervalPolynomial(self.nvars, {m: c * factor for m, c in self.terms.items()})
        terms: dict = {}
        for m1, c1 in self.terms.items():
            for m2, c2 in other.terms.items():
                m = tuple(a + b for a, b in zip(m1, m2))
                terms[m] = terms[m] + c1 * c2 if m in terms else c1 * c2
        return IntervalPolynomial(self.nvars, terms)

    def diff(self, index: int) -> IntervalPolynomial:
        """d/du_index (exact: integer multiples of the intervals)."""
        terms: dict = {}
        for m, c in self.terms.items():
            if m[index]:
                key = m[:index] + (m[index] - 1,) + m[index + 1:]
                terms[key] = terms[key] + c * m[index] if key in terms else c * m[index]
        return IntervalPolynomial(self.nvars, terms)

    def shifted(self, shift: list, keep_constant: bool = True) -> IntervalPolynomial:
        """p(u + s) for the interval vector s (binomial expansion); ``keep_constant=False`` drops p(s)."""
        terms: dict = {}
        for m, c in self.terms.items():
            parts = [{(0,) * self.nvars: c}]
            for i, k in enumerate(m):
                factor = {tuple(j if l == i else 0 for l in range(self.nvars)): math.comb(k, j) * shift[i] ** (k - j)
                          for j in range(k + 1)}
                parts = [{tuple(a + b for a, b in zip(e1, e2)): v1 * v2 for e1, v1 in p.items() for e2, v2 in
                          factor.items()} for p in parts]
            for e, v in parts[0].items():
                terms[e] = terms[e] + v if e in terms else v
        if not keep_constant:
            terms.pop((0,) * self.nvars, None)
        return IntervalPolynomial(self.nvars, terms)

    def magnitudes(self) -> dict[tuple[int, ...], Fraction]:
        """Each coefficient's largest |value| over its interval, as an exact rational upper bound."""
        return {m: max(abs(exact_of(c.a)), abs(exact_of(c.b))) for m, c in self.terms.items()}


def point_interval(value: Fraction):
    """The narrowest mpmath.iv interval holding the rational value (outward-rounded division)."""
    return mpmath.iv.mpf(value.numerator) / value.denominator


def robust_absorb(difference: IntervalPolynomial, absorbing: list[dict]) -> str:
    """'' when m'(Q + dQ)m = p + d is SOS for every d in ``difference`` (module docstring), else why not."""
    matrices = [[[fraction(v) for v in row] for row in g["gram"]] for g in absorbing]
    slots: dict[tuple[int, ...], int] = {}
    for b, g in enumerate(absorbing):
        basis = [tuple(int(e) for e in m) for m in g["basis"]]
        for i, mi in enumerate(basis):
            for j, mj in enumerate(basis):
                if matrices[b][i][i] != 0 and matrices[b][j][j] != 0:  # a facially reduced row stays zero
                    key = tuple(x + y for x, y in zip(mi, mj))
                    slots[key] = slots.get(key, 0) + 1
    tau2 = Fraction(0)
    for monomial, bound in difference.magnitudes().items():
        if bound == 0:
            continue
        if monomial not in slots:
            return f"the monomial {list(monomial)} moves by up to {float(bound):.3g} and no Gram entry can absorb it"
        tau2 += bound * bound / slots[monomial]
    tau = Fraction(math.sqrt(float(tau2))) * Fraction(1 + 2**-30) + Fraction(1, 2**1074)
    while tau * tau < tau2:  # float sqrt rounded down: make tau an exact upper bound
        tau *= 2
    for g, q in zip(absorbing, matrices):
        active = [i for i in range(len(q)) if q[i][i] != 0]
        shifted = [[q[i][j] - (tau if i == j else 0) for j in active] for i in active]
        ok, why = psd_by_ldl(shifted) if active else (True, "")
        if not ok:
            return f"Gram {g['name']} minus tau = {float(tau):.3g} times I: not PSD ({why})"
    return ""


def absorb_identities(identities: dict[str, IntervalPolynomial], sos: dict, section: str) -> tuple[list[str], list[str]]:
    """(failures, proved names): each SOS identity of ``sos`` named in ``identities`` holds for every polynomial its
    interval p allows (``robust_absorb`` against the stored exact p = m'Qm, which ``verify_exact`` re-proves first)."""
    stored = verify_exact(sos)  # p = m'Qm exactly, Q PSD, for the stored data
    failures, done = [f"{section}: {why}" for why in stored.failures], []
    exact = {i["name"]: i for i in sos["exact"]["identities"]}
    grams = {g["name"]: g for g in sos["exact"]["grams"]}
    for identity in sos["identities"]:
        name = identity["name"]
        if identity["kind"] != "sos" or name not in identities:
            continue
        p = IntervalPolynomial.exact(RationalPolynomial.from_dict(exact[name]["p"], len(sos["variables"])))
        why = robust_absorb(identities[name] - p, [grams[b] for b in identity["grams"]])
        failures += [f"{name}: {why}"] if why else []
        done += [] if why else [name]
    return failures, done


def _rational(d: dict, n: int) -> IntervalPolynomial:
    return IntervalPolynomial.exact(RationalPolynomial.from_dict(d, n))


def _gram(sos: dict, name: str) -> IntervalPolynomial:
    block = next(g for g in sos["exact"]["grams"] if g["name"] == name)
    return IntervalPolynomial.exact(RationalPolynomial.from_gram(block["basis"], block["gram"]))


def _true_equalities(data: dict, z_star: list, n: int) -> list[IntervalPolynomial] | str:
    """Each stored equality as the circle relation of its sin/cos pair in u (zero at u = 0), or why not."""
    names = list(data["V"]["z_of_eta"])
    texts = [str(data["V"]["z_of_eta"][w]).replace(" ", "") for w in names]
    out = []
    for e in data["region"].get("equalities", []):
        squares = [i for i in range(n) if any(int(x[i]) == 2 and sum(map(int, x)) == 2 for x in e["exponents"])]
        pair = sorted(texts[i][:4] for i in squares)
        if len(squares) != 2 or pair != ["cos(", "sin("] or texts[squares[0]][3:] != texts[squares[1]][3:]:
            return "an equality is not the circle relation of a sin/cos pair of one eta"
        unit = [tuple(int(i == j) for j in range(n)) for i in squares]
        terms = {tuple(2 * x for x in m): mpmath.iv.mpf(1) for m in unit}
        terms.update({m: 2 * z_star[i] for m, i in zip(unit, squares)})
        out.append(IntervalPolynomial(n, terms))
    return out


def equilibrium_shift(data: dict, derived, box: Enclosure) -> tuple[list, list]:
    """(z(e*), z(e*) - z_e) as interval vectors over every e* of the box, in the proof's coordinates w (call inside
    ``interval_precision``)."""
    V_data = data["V"]
    names = list(V_data["z_of_eta"])
    eta = {str(s): s for s in derived.zd.eta}
    z = [parse_expression(V_data["z_of_eta"][w], eta, key="V.z_of_eta") for w in names]
    c = [Fraction(float(x)) for x in V_data["z_e"]]
    z_star = [interval_value(zi, box_intervals(box, derived.zd.eta)) for zi in z]
    return z_star, [zs - mpmath.iv.mpf(ci.numerator) / ci.denominator for zs, ci in zip(z_star, c)]


@dataclass(frozen=True)
class ShiftFrame:
    """The data every robust identity shares: n variables, the interval shift w* = z(e*) - c over the box, V and
    eps |u|^2, the domain constraints g(u + w*) and the circle relations in u (module docstring)."""

    n: int
    shift: list
    V: IntervalPolynomial
    eps: IntervalPolynomial
    g_u: list[IntervalPolynomial]
    e_u: list[IntervalPolynomial]

    def size(self) -> str:
        width = max(max(abs(exact_of(s.a)), abs(exact_of(s.b))) for s in self.shift)
        return f"|z(e*) - z_e| <= {float(width):.2g}"


def shift_frame(data: dict, derived, box: Enclosure) -> ShiftFrame:
    """The ShiftFrame of a zero-dynamics proof in w = z(eta) - z_e about the one zero e* of ``box`` (raises
    ValueError where an equality is not a circle relation)."""
    V_data, region = data["V"], data["region"]
    n = len(V_data["z_of_eta"])
    z_star, shift = equilibrium_shift(data, derived, box)
    epsilon = point_interval(Fraction(float(data["proof"]["epsilon"])))
    eps = IntervalPolynomial(n, {tuple(2 * int(i == j) for j in range(n)): epsilon for i in range(n)})
    e_u = _true_equalities(data, z_star, n)
    if isinstance(e_u, str):
        raise ValueError(e_u)
    g_u = [_rational(g, n).shifted(shift) for g in region.get("constraints", [])]
    return ShiftFrame(n, shift, _rational(V_data["polynomial"], n), eps, g_u, e_u)


def _sublevel_identities(data: dict, frame: ShiftFrame) -> dict[str, tuple[IntervalPolynomial, str]]:
    """{V <= rho} inside the domain, about e*: V - rho + t_i g_i(u + w*) - sum l e = SOS, one per constraint."""
    sub = data["proof"].get("sublevel")
    if not sub:
        return {}
    n = frame.n
    rho_box = IntervalPolynomial(n, {(0,) * n: point_interval(Fraction(float(sub["rho"])))})
    sub_multipliers = {k: _rational(v, n) for k, v in sub.get("multipliers", {}).items()}
    out = {}
    for i, g in enumerate(frame.g_u):
        expr = frame.V - rho_box + _gram(sub["sos"], f"t{i}") * g
        for k, e in enumerate(frame.e_u):
            expr = expr - sub_multipliers[f"l{i}_{k}"] * e
        out[f"sublevel{i}"] = (expr, "proof.sublevel.sos")
    return out


def robust_identities(data: dict, derived, flow: tuple[RationalPolynomial, ...], box: Enclosure
                      ) -> tuple[dict[str, tuple[IntervalPolynomial, str]], str]:
    """{identity name: (its p rebuilt in u over every w* of the box, the proof section)} and the box W's size."""
    frame = shift_frame(data, derived, box)
    V_data, proof, region, n = data["V"], data["proof"], data["region"], frame.n
    G = [IntervalPolynomial.exact(f).shifted(frame.shift, keep_constant=False) for f in flow]
    multipliers = {k: _rational(v, n) for k, v in proof.get("multipliers", {}).items() if isinstance(v, dict)}
    sos = proof["sos"]
    positive = frame.V - frame.eps
    for k, e in enumerate(frame.e_u):
        positive = positive - multipliers[f"l{k}"] * e
    decrease = IntervalPolynomial(n) - frame.eps
    for i, Gi in enumerate(G):
        decrease = decrease - _diff(V_data["polynomial"], n, i) * Gi
    rho_multiplier = proof.get("multipliers", {}).get("rho_multiplier")
    if rho_multiplier:
        rho = IntervalPolynomial(n, {(0,) * n: point_interval(Fraction(float(region["rho"])))})
        decrease = decrease - _gram(sos, rho_multiplier) * (rho - frame.V)
    else:
        for i, g in enumerate(frame.g_u):
            decrease = decrease - _gram(sos, f"s{i}") * g
        for k, e in enumerate(frame.e_u):
            decrease = decrease - multipliers[f"m{k}"] * e
    out = {"V_decrease": (decrease, "proof.sos")} | ({} if rho_multiplier else {"V_positive": (positive, "proof.sos")})
    return out | _sublevel_identities(data, frame), frame.size()  # (V = w'Pw of a rho form: P - eps I > 0 in any u)


def robust_saturated_identities(data: dict, derived, pieces, box: Enclosure
                                ) -> tuple[dict[str, tuple[IntervalPolynomial, str]], str]:
    """max(0, p)'s identities (certify.synthesis.saturated_polynomial) rebuilt in u about the closed loop's one rest
    point e* in ``box`` (paper Def. 4): p(u + w*), flow_off(u + w*) and flow_on(u + w*) - flow_on(w*), flow_on(w*) = 0
    exactly (e* is a zero of q(., p(.)), certify.certificate.equilibrium), with the exact pieces of
    certify.certificate.saturated.rebuild_pieces; the same V, multipliers and Gram matrices."""
    frame = shift_frame(data, derived, box)
    V_data, proof, region, n = data["V"], data["proof"], data["region"], frame.n
    multipliers = {k: _rational(v, n) for k, v in proof.get("multipliers", {}).items() if isinstance(v, dict)}
    roa = proof.get("multipliers", {}).get("rho_multiplier") == "r"
    sos = proof["sos"]
    p_u = IntervalPolynomial.exact(pieces.p).shifted(frame.shift)
    out: dict[str, tuple[IntervalPolynomial, str]] = {}
    if not roa:
        positive = frame.V - frame.eps
        for k, e in enumerate(frame.e_u):
            positive = positive - multipliers[f"l{k}"] * e
        out["V_positive"] = (positive, "proof.sos")
    for piece, flow, sign in (("on", pieces.flow_on, 1), ("off", pieces.flow_off, -1)):
        G = [IntervalPolynomial.exact(f).shifted(frame.shift, keep_constant=piece == "off") for f in flow]
        expr = IntervalPolynomial(n) - frame.eps
        for i, Gi in enumerate(G):
            expr = expr - _diff(V_data["polynomial"], n, i) * Gi
        expr = expr - _gram(sos, f"{piece}_p") * p_u * sign
        if roa:
            rho = IntervalPolynomial(n, {(0,) * n: point_interval(Fraction(float(region["rho"])))})
            expr = expr - _gram(sos, f"{piece}_r") * (rho - frame.V)
        else:
            for i, g in enumerate(frame.g_u):
                expr = expr - _gram(sos, f"{piece}_s{i}") * g
            for k, e in enumerate(frame.e_u):
                expr = expr - multipliers[f"{piece}_m{k}"] * e
        out[f"V_decrease_{piece}"] = (expr, "proof.sos")
    return out | _sublevel_identities(data, frame), frame.size()


def _diff(d: dict, n: int, i: int) -> IntervalPolynomial:
    return IntervalPolynomial.exact(RationalPolynomial.from_dict(d, n).diff(i))


def check_robust_sos(data: dict[str, Any], derived, link, report: CheckReport) -> None:
    """The module docstring's proof, for a certificate whose ``proof.equilibrium`` is a Krawczyk box."""
    record = (data.get("proof") or {}).get("equilibrium") or {}
    if record.get("kind") != "enclosure" or link is None or link.flow is None or link.offset is None:
        return
    _check_robust(data, lambda box: robust_identities(data, derived, link.flow, box), report,
                  "SOS identities hold for the true flow about the true equilibrium e* in the Krawczyk box, for "
                  "every shift the box allows (V centred at e*; interval coefficients, exact LDL' of Q - tau I)")


SATURATED_LINE = ("max(0, p): V_decrease_on/off (and V_positive, {V <= rho} in the domain) hold for the true pieces "
                  "about the closed loop's one rest point e* in the Krawczyk box, for every shift the box allows (V "
                  "centred at e*; interval coefficients, exact LDL' of Q - tau I)")


def check_robust_saturated(data: dict[str, Any], derived, pieces, report: CheckReport) -> None:
    """The module docstring's proof for max(0, p) with a closed-loop box (``pieces``: the exact p and flows in the
    stored coordinates, certify.certificate.saturated.rebuild_pieces)."""
    record = (data.get("proof") or {}).get("equilibrium") or {}
    if record.get("kind") != "enclosure" or record.get("closed_loop") is None:
        return
    if pieces is None or pieces.p is None:
        report.add(SATURATED_LINE, False, f"p and the flows are not rebuilt exactly ({getattr(pieces, 'reason', '')})")
        return
    _check_robust(data, lambda box: robust_saturated_identities(data, derived, pieces, box), report, SATURATED_LINE)


def robust_kappa_identities(data: dict, derived, kappa_w: RationalPolynomial, box: Enclosure
                            ) -> tuple[dict[str, tuple[IntervalPolynomial, str]], str]:
    """kappa >= 0 on {V <= rho} about the closed loop's rest point e* (paper Def. 4; certify.synthesis.region_kappa):
    kappa(u + w*) - t (rho - V(u)) - sum s_i g_i(u + w*) - sum l_k e_k(u), e_k the circle relations in u, with
    kappa(w) exact in the stored coordinates (certify.certificate.exact_flow) and the stored multipliers."""
    frame = shift_frame(data, derived, box)
    record, n = data["proof"]["kappa_nonnegative"], frame.n
    sos = record["sos"]
    rho = IntervalPolynomial(n, {(0,) * n: point_interval(Fraction(float(record["rho"])))})
    expr = IntervalPolynomial.exact(kappa_w).shifted(frame.shift) - _gram(sos, "kappa_t") * (rho - frame.V)
    for i, g in enumerate(frame.g_u):
        expr = expr - _gram(sos, f"kappa_s{i}") * g
    for k, e in enumerate(frame.e_u):
        expr = expr - _rational(record["multipliers"][f"kappa_l{k}"], n) * e
    return {"kappa_nonnegative": (expr, "proof.kappa_nonnegative.sos")}, frame.size()


KAPPA_LINE = ("kappa >= 0 on {V <= rho} about the closed loop's one rest point e* in the Krawczyk box (V centred at "
              "e*, kappa exact in the stored coordinates, for every shift the box allows; interval coefficients, exact "
              "LDL' of Q - tau I)")


def check_robust_kappa(data: dict[str, Any], derived, link, report: CheckReport) -> None:
    """The module docstring's proof for proof.kappa_nonnegative of a positive feedback whose ``proof.equilibrium`` is
    the closed loop's box (``link``: certify.certificate.exact_flow's rebuild, whose ``kappa`` is kappa(w) exactly)."""
    record = (data.get("proof") or {}).get("equilibrium") or {}
    if record.get("kind") != "enclosure" or record.get("closed_loop") != "kappa":
        return
    if link is None or link.kappa is None:
        report.add(KAPPA_LINE, False, f"kappa(w) is not rebuilt exactly ({getattr(link, 'reason', 'no flow')})")
        return
    _check_robust(data, lambda box: robust_kappa_identities(data, derived, link.kappa, box), report, KAPPA_LINE)


def _check_robust(data: dict[str, Any], build, report: CheckReport, line: str) -> None:
    """Absorb every identity ``build(box)`` gives (per proof section) and report ``line``."""
    box = Enclosure.from_dict(data["proof"]["equilibrium"]["enclosure"])
    with interval_precision(PRECISION_BITS):
        try:
            identities, size = build(box)
        except (ValueError, KeyError, StopIteration) as error:
            report.add(line, False, str(error))
            return
        sections = {"proof.sos": data["proof"]["sos"],
                    "proof.sublevel.sos": (data["proof"].get("sublevel") or {}).get("sos"),
                    "proof.kappa_nonnegative.sos": (data["proof"].get("kappa_nonnegative") or {}).get("sos")}
        failures, done = [], []
        for section, sos in sections.items():
            if sos is not None:
                more, proved = absorb_identities({k: p for k, (p, where) in identities.items() if where == section},
                                                 sos, section)
                failures, done = failures + more, done + proved
        missing = [name for name in identities if name not in done and not any(name in f for f in failures)]
        failures += [f"{name}: no such identity in the proof" for name in missing]
    report.add(line, not failures, "; ".join(failures) if failures else f"{', '.join(done)}; {size}")
