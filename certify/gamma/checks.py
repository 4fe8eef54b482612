"""Re-checks of a composite certificate from its stored numbers (``check_composite``) and the independent
check on the true closed loop (dense sampling + ipopt falsification) that a certified gamma must pass.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import sympy

from certify.gamma.loop import IDENTITY_TOLERANCE, replace_identity, ClosedLoop, gram_polynomial
from certify.gamma.recast_program import (
    circle_equalities,
    largest_recast_sublevel,
    rebuild_recast,
    recast_check,
)
from certify.gamma.exact_checks import exact_identities, recast_sublevel_in_box
from certify.errors import CertifyError
from certify.sos import Polynomial, check_certificate, verify
from certify.synthesis import falsification


def rebuild_identities(data: dict) -> tuple[Polynomial, dict[str, Polynomial]]:
    """W and each piece's claimed SOS polynomial, recomputed from the stored numbers."""
    names = tuple(data["variables"])
    n = len(names)
    z = Polynomial.variables_of(names)
    zero = Polynomial.zero(names)
    P = np.array(data["P"], dtype=float)
    W = sum((float(P[i, j]) * z[i] * z[j] for i in range(n) for j in range(n)), zero)
    grams = {g["name"]: g for g in data["sos"]["grams"]}
    scalars = data["sos"].get("scalars", {})
    box = [Polynomial.from_dict(g) for g in data.get("box", [])]
    lam = float(data["lambda"])
    out = {}
    outer = data.get("outer")
    zMz = None
    if outer:
        M = np.array(outer["M"], dtype=float)
        zMz = sum((float(M[i, j]) * z[i] * z[j] for i in range(n) for j in range(n)), zero)
        out[outer["identity"]] = W - zMz
    target = data.get("target") or {}
    if target.get("identity"):
        Y = np.array(target["Y"], dtype=float)
        r = n - len(Y)
        eYe = sum((float(Y[i, j]) * z[r + i] * z[r + j] for i in range(len(Y)) for j in range(len(Y))), zero)
        out[target["identity"]] = eYe - W.subs({v: 0.0 for v in names[:r]})
    if data.get("recast"):
        rebuild_recast(data, W, out)
        return W, out
    region = data.get("kappa_on_region")
    if region and zMz is not None:  # kappa_ref - t (1 - z'Mz) SOS (certify.gamma.composite._kappa_on_outer_set)
        t = gram_polynomial(grams[region["multiplier"]], names)
        out[region["identity"]] = Polynomial.from_dict(data["kappa_ref"]) - t * (1.0 - zMz)
    for piece in data["pieces"]:
        flow = [Polynomial.from_dict(f) for f in piece["flow"]]
        W_dot = sum((W.diff(names[i]) * f for i, f in enumerate(flow)), zero)
        p = -1.0 * W_dot - lam * W
        for name, hs in zip(piece["taus"], piece["halfspaces"]):
            p = p - float(scalars[name]) * Polynomial.from_dict(hs)
        for name, g in zip(piece["multipliers"], box):
            p = p - gram_polynomial(grams[name], names) * g
        if piece["tau2"]:
            p = p - float(data["tau2"]) * (1.0 - W)
        if piece.get("outer_multiplier"):
            p = p - gram_polynomial(grams[piece["outer_multiplier"]], names) * (1.0 - zMz)
        if piece.get("band"):
            p = p - _band_identities(W, piece, scalars, out)
        if piece.get("halfspace_multipliers"):  # the polynomial pieces of kappa = max(0, p)
            for name, hs in zip(piece["halfspace_multipliers"], piece["halfspaces"], strict=True):
                p = p - gram_polynomial(grams[name], names) * Polynomial.from_dict(hs)
        out[piece["identity"]] = p
    return W, out


def band_direction(hs: Polynomial) -> Polynomial:
    """a'z = (h - h(0)) / |h(0)| of a saturated half-space h >= 0 with h(0) < 0, so that g = h / |h(0)| = a'z - 1
    (no constant term left by rounding); refused when h(0) >= 0."""
    b = float(hs.evaluate(np.zeros(hs.nvars)))
    if not b < 0:
        raise CertifyError(f"a band needs h(0) < 0 (the equilibrium unsaturated), got h(0) = {b:.6g}")
    return (1.0 / abs(b)) * (hs - b)


def _band_identities(W: Polynomial, piece: dict, scalars: dict, out: dict) -> Polynomial:
    """Rebuild the band's identity W - (a'z)^2 / (H + 1)^2 into ``out``; return tau3 g (H - g) (composite._band)."""
    az = band_direction(Polynomial.from_dict(piece["halfspaces"][0]))
    g = az - 1.0
    H = float(piece["band"]["H"])
    out[piece["band"]["identity"]] = W - (1.0 / (H + 1.0) ** 2) * (az * az)
    return float(scalars[piece["band"]["tau"]]) * (g * (H - g))


LESS_OFFSET = (" less their constant F(0) at the stored rational shift (a Krawczyk box: the robust line proves the "
               "true flow about the true equilibrium)")
"""Said of an exact flow from which the constant at a boxed equilibrium was taken apart."""


def _exact_note(rebuilt_exactly: bool, has_exact: bool, recast: bool, exact_flows=None, less_offset=False) -> str:
    """What the exact check's p rests on, for its detail (``exact_flows``: the loop was rebuilt exactly)."""
    if not rebuilt_exactly:
        return " (p rebuilt in float64 and read exactly: no exact W stored)" if has_exact else ""
    if recast and exact_flows is not None and less_offset:
        return (" (p rebuilt exactly from W = z' P_exact z and the recast loop rebuilt exactly from the problem at a "
                "rational point on the circle near the float eta_e: flow less its offset, denominator and box)")
    if recast and exact_flows is not None:
        return (" (p rebuilt exactly from W = z' P_exact z and the recast loop rebuilt exactly from the problem: flow, "
                "denominator and box, sin/cos of the exact eta_e rational)")
    return (" (p rebuilt exactly from W = z' P_exact z and the stored flow read exactly; the flow's sin/cos "
            "constants are float roundings, tied to the true loop by the sampled check)") if recast else ""


def _W_positive(data: dict) -> tuple[str, bool, str]:
    """W > 0: P_exact positive definite by exact LDL' when stored, else the float eigenvalue test."""
    eig = float(np.linalg.eigvalsh(np.array(data["P"], dtype=float)).min())
    if data.get("P_exact") is None:
        return "composite: W > 0", eig > 0, f"lambda_min(P) = {eig:.3g}"
    from certify.synthesis import lmi

    P = sympy.Matrix([[sympy.Rational(Fraction(v).numerator, Fraction(v).denominator) for v in row]
                      for row in data["P_exact"]])
    return "composite: W > 0 (P_exact positive definite, exact LDL')", lmi.exact_positive_definite(P), \
        f"lambda_min(P) = {eig:.3g}"


def check_composite(data: dict, exact_flows=None, exact_box=None, exact_halfspaces=None, exact_denominator=None,
                    less_offset: bool = False) -> list[tuple[str, bool, str]]:
    """Re-verify a stored composite certificate from its numbers alone (no solver).

    ``exact_flows``: per piece, the flow rebuilt exactly from the problem (certify check's exact link), which
    the exact identities then use in place of the stored flow; ``exact_box`` likewise for the domain's box and
    ``exact_halfspaces`` (per piece) for the pieces' half-spaces, ``exact_denominator`` for a recast loop's D;
    ``less_offset``: those flows are the loop's less its constant at a Krawczyk-boxed rest point (the line says so).
    """
    checks = []
    names = tuple(data["variables"])
    W, claims = rebuild_identities(data)
    W_gram = gram_polynomial(next(g for g in data["sos"]["grams"] if g["name"] == "W"), names)
    gap = float(np.abs((W - W_gram).coefficients).max(initial=0.0))
    checks.append(("composite: W equals its Gram form", gap <= 1e-8 * max(1.0, np.abs(data["P"]).max()),
                   f"max gap {gap:.3g}"))
    sos = data["sos"]
    gaps = [replace_identity(identity, claims[identity["name"]]) for identity in sos["identities"]
            if identity["name"] in claims]
    checks.append(("composite: the stored identities are the rebuilt ones", max(gaps, default=0.0) <=
                   IDENTITY_TOLERANCE, f"max relative gap {max(gaps, default=0.0):.3g}"))
    target = data.get("target") or {}
    if target and not target.get("identity"):
        checks.append(("composite: a target without an identity (x0 in {W <= 1}) states no matrix Y",
                       target.get("Y") is None, ""))
    exact = exact_identities(data, exact_flows, exact_box, exact_halfspaces, exact_denominator)
    if data.get("P_exact") is not None:
        copy = float(np.abs(np.array([[float(Fraction(v)) for v in row] for row in data["P_exact"]]) -
                            np.array(data["P"], dtype=float)).max())
        checks.append(("composite: P is the float copy of the exact W = z' P_exact z", copy <= 1e-12 * max(
            1.0, float(np.abs(np.array(data["P"], dtype=float)).max())), f"max |P - P_exact| = {copy:.3g}"))
        exact_W = next((g["gram"] for g in (sos.get("exact") or {}).get("grams", []) if g["name"] == "W"), None)
        same = exact_W is not None and [[Fraction(v) for v in row] for row in exact_W] == \
            [[Fraction(v) for v in row] for row in data["P_exact"]]
        checks.append(("composite: P_exact is W's exact Gram matrix (exact rational arithmetic)", same, ""))
    passed, how, detail = check_certificate(sos, exact if exact is not None else claims)
    detail += _exact_note(exact is not None, isinstance(sos.get("exact"), dict), bool(data.get("recast")), exact_flows,
                          less_offset)
    flow_text = "the flow, half-spaces and box rebuilt exactly from the problem" if exact is not None and \
        exact_flows is not None else "the flow"
    if less_offset and exact is not None and exact_flows is not None:
        flow_text += f" (the flows{LESS_OFFSET})"
    checks.append((f"composite: W' <= -lambda W identities rebuilt from W and {flow_text}, PSD Gram matrices ({how})",
                   passed, detail))
    scalars = data["sos"].get("scalars", {})
    taus = [float(scalars[name]) for piece in data["pieces"] for name in piece.get("taus") or []]
    checks.append(("composite: the S-procedure multipliers of the half-spaces are >= 0 (the values the identities use)",
                   all(tau >= 0 for tau in taus), f"taus = {taus}"))
    if any(piece.get("tau2") for piece in data["pieces"]):
        checks.append(("composite: tau2 >= 0", float(data["tau2"]) >= 0, f"tau2 = {data['tau2']}"))
    checks.extend(_band_checks(data, sos, claims))
    checks.append(_W_positive(data))
    if data.get("z0") is not None:
        z0 = np.array(data["z0"], dtype=float)
        value = float(W.evaluate(z0))
        checks.append(("composite: x0 in {W <= 1}", value <= 1 + 1e-9, f"W(z0) = {value:.6g}"))
    if data.get("outer"):
        checks.append(_outer_identities_rebuilt(data, sos, claims))
    if data.get("recast"):
        rebuilt = {identity["name"] for identity in sos["identities"]} & set(claims)
        needed = {data["recast"]["denominator_identity"], *[p["identity"] for p in data["pieces"]]}
        checks.append(("composite (recast): decrease and denominator > 0 identities all rebuilt from the stored "
                       "numbers (W, F, D, domain inequalities, circle equalities, multipliers)", needed <= rebuilt,
                       f"missing {sorted(needed - rebuilt)}" if needed - rebuilt else ""))
        stored = [Polynomial.from_dict(e) for e in data["recast"]["equalities"]]
        rebuilt_eq = circle_equalities(data["recast"], names)
        same = len(stored) == len(rebuilt_eq) and all(
            float(np.abs((a - b).coefficients).max(initial=0.0)) == 0.0 for a, b in zip(stored, rebuilt_eq))
        checks.append(("composite (recast): the equalities are exactly the circles sin^2 + cos^2 = 1 of the recast "
                       "angles (rebuilt from the angle list; the identities use the rebuilt ones)", same,
                       ", ".join(f"{x}: ({sv}, {cv})" for x, sv, cv in data["recast"]["angles"])))
        box = [Polynomial.from_dict(g) for g in data.get("box", [])]
        checks.append(_recast_region_in_domain(data, box, names))
    if data.get("kappa_ref") is not None:
        proved = ({identity["name"] for identity in sos["identities"]} & set(claims)) if passed else set()
        checks.append(_check_kappa_nonnegative(data, proved))
    independent = independent_check_data(data, samples=4000, falsify=False)
    checks.append(("composite: sampled W' + lambda W <= 0 on the region", independent["passed"],
                   f"{independent['samples']} samples, max {independent['max_sampled']:.3g}"))
    return checks


def _outer_identities_rebuilt(data: dict, sos: dict, claims: dict) -> tuple[str, bool, str]:
    """Every identity of the outer-ellipsoid program (outer set, decrease, target, kappa >= 0 on B) was rebuilt."""
    rebuilt = {identity["name"] for identity in sos["identities"]} & set(claims)
    needed = {data["outer"]["identity"], *[p["identity"] for p in data["pieces"]]}
    if data.get("kappa_on_region"):
        needed.add(data["kappa_on_region"]["identity"])
    if (data.get("target") or {}).get("identity"):
        needed.add(data["target"]["identity"])
    return ("composite: outer-set, decrease and target identities all rebuilt from the stored numbers",
            needed <= rebuilt, f"missing {sorted(needed - rebuilt)}" if needed - rebuilt else "")


def _recast_region_in_domain(data: dict, box: list[Polynomial], names) -> tuple[str, bool, str]:
    """{W <= rho} inside the domain's box inequalities, in exact rational arithmetic (global: none bounds it)."""
    rho = data.get("rho")
    if rho is None:
        bound = largest_recast_sublevel(np.array(data["P"], dtype=float), box, names)
        return ("composite (recast): no domain inequality bounds the region (global)", not np.isfinite(bound),
                f"largest = {bound:.6g}")
    inside, detail = recast_sublevel_in_box(data.get("P_exact") or data["P"], rho, data.get("box", []), len(names))
    return ("composite (recast): the region {W <= rho} lies in the domain inequalities (exact rational arithmetic, "
            "W = z' P_exact z)", float(rho) > 0 and inside, f"rho = {rho}; {detail}")


def _band_checks(data: dict, sos: dict, claims: dict) -> list[tuple[str, bool, str]]:
    """A band {g <= H} is used soundly: H > -1 (so W >= (a'z)^2 / (H + 1)^2 puts {W <= 1} in {g <= H}),
    tau3 >= 0 (the value the identity uses), and the band identity was rebuilt and proved."""
    out = []
    scalars = sos.get("scalars", {})
    proved = {identity["name"] for identity in sos["identities"]} & set(claims)
    for piece in data["pieces"]:
        if not piece.get("band"):
            continue
        if len(piece.get("halfspaces") or []) != 1:
            out.append((f"composite: {piece['name']}: a band needs exactly one half-space", False, ""))
            continue
        H = float(piece["band"]["H"])
        tau3 = float(scalars[piece["band"]["tau"]])
        out.append((f"composite: {piece['name']}: the band {{g <= H}} (g = h/|h(0)| = a'z - 1) contains the region "
                    "(H > -1, W - (a'z)^2/(H + 1)^2 SOS rebuilt and proved) and its multiplier tau3 >= 0",
                    H > -1 and tau3 >= 0 and piece["band"]["identity"] in proved, f"H = {H:.6g}, tau3 = {tau3:.3g}"))
    return out


def _check_kappa_on_region(data: dict, proved: set) -> tuple[str, bool, str]:
    """A kappa >= 0 on a region only: the identity kappa_ref - t (1 - z'Mz) was rebuilt from the stored kappa_ref,
    the multiplier t and the outer set's M and proved SOS with the others (t a Gram form, so t >= 0), and the
    outer-set identity W - z'Mz puts {W <= 1} inside B = {z'Mz <= 1}: kappa >= 0 on {W <= 1}."""
    region = data["kappa_on_region"]
    outer = (data.get("outer") or {}).get("identity")
    ok = region.get("identity") in proved and outer in proved and region.get("multiplier") in {
        g["name"] for g in data["sos"]["grams"]}
    return ("composite: kappa >= 0 on {W <= 1} (kappa - t (1 - z'Mz) SOS with t SOS, and {W <= 1} inside "
            "{z'Mz <= 1}; the zero-dynamics proof covers {V <= rho} only)", bool(ok),
            f"identities {region.get('identity')!r} and {outer!r}" + ("" if ok else " not both rebuilt and proved"))


def _check_kappa_nonnegative(data: dict, proved: set = frozenset()) -> tuple[str, bool, str]:
    """kappa >= 0 on the region: exactly for the designed square (rebuilt from mu_e, K), by the composite's own
    S-procedure identity for a kappa >= 0 on a region only (``proved``: the identities rebuilt and proved), else
    sampled."""
    names = tuple(data["variables"])
    kappa = Polynomial.from_dict(data["kappa_ref"])
    if data.get("kappa_kind") == "saturated-polynomial":
        return _check_saturated_pieces(data, kappa)
    if data.get("recast"):
        return _check_recast_kappa(data["recast"], kappa)
    if data.get("kappa_on_region") is not None:
        return _check_kappa_on_region(data, proved)
    square = data.get("kappa_square")
    if square:
        n, N = len(names), len(square["K"])
        z = Polynomial.variables_of(names)
        mu_e = float(square["mu_e"])
        affine = 2.0 * mu_e - sum((float(k) * z[n - N + j] for j, k in enumerate(square["K"])),
                                  Polynomial.zero(names))
        gap = float(np.abs((kappa - affine * affine / (4.0 * mu_e)).coefficients).max(initial=0.0))
        ok = gap <= 1e-9 * max(1.0, float(np.abs(kappa.coefficients).max())) and mu_e > 0
        return ("composite: kappa = (2 mu_e - K e)^2 / (4 mu_e) >= 0 everywhere", ok, f"max coefficient gap {gap:.3g}")
    P = np.array(data["P"], dtype=float)
    rng = np.random.default_rng(9)
    d = rng.normal(size=(20000, len(names)))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    points = np.linalg.solve(np.linalg.cholesky(P).T, (d * rng.uniform(0, 1, (20000, 1)) ** (1 / len(names))).T).T
    low = float(kappa.evaluate(points).min())
    return ("composite: kappa >= 0 on {W <= 1} (sampled, 20000 points; the zero-dynamics certificate proves it on the "
            "domain)", low >= 0, f"min sampled kappa {low:.3g}")


def _check_recast_kappa(recast: dict, kappa: Polynomial) -> tuple[str, bool, str]:
    """A recast feedback kappa_ref >= 0 at every state, from its stored form (certify.gamma.closed_loop
    .nonnegative_by_form): c a^2 with c > 0 (float coefficient identity), or affine in one angle's
    (s, c) = (sin e, cos e - 1): a + b s + d c = (a - d) + b sin e + d cos e >= 0 on the circle iff a - d >= 0
    and (a - d)^2 >= b^2 + d^2, decided in exact rationals of the stored coefficients."""
    form = recast.get("kappa_nonnegative") or {}
    if form.get("form") == "square":
        c, root = float(form["c"]), Polynomial.from_dict(form["root"])
        gap = float(np.abs((kappa - c * (root * root)).coefficients).max(initial=0.0))
        ok = c > 0 and gap <= 1e-9 * max(1.0, float(np.abs(kappa.coefficients).max(initial=0.0)))
        return ("composite (recast): kappa_ref = c a^2 with c > 0, so kappa >= 0 at every state", ok,
                f"c = {c:.6g}, max coefficient gap {gap:.3g}")
    if form.get("form") == "circle-affine":
        angle = list(form["angle"])
        ok = angle in [list(a) for a in recast["angles"]] and kappa.degree <= 1
        names = list(kappa.variables)
        coefficient = {}
        for exponent, value in zip(kappa.exponents, kappa.coefficients):
            used = [names[i] for i, k in enumerate(exponent) if k]
            ok = ok and set(used) <= set(angle[1:])
            coefficient[used[0] if used else "1"] = Fraction(float(value))
        a, b, d = (coefficient.get(k, Fraction(0)) for k in ("1", angle[1], angle[2]))
        ok = ok and a - d >= 0 and (a - d) ** 2 >= b * b + d * d
        return ("composite (recast): kappa_ref = a + b sin e + d (cos e - 1) with a - d >= 0 and (a - d)^2 >= b^2 + "
                "d^2 (exact), so kappa >= 0 at every state", bool(ok), f"a - d = {float(a - d):.6g}, "
                f"b = {float(b):.6g}, d = {float(d):.6g}")
    return ("composite (recast): a feedback kappa states why it is >= 0", False, "no kappa_nonnegative form")


def _check_saturated_pieces(data: dict, p: Polynomial) -> tuple[str, bool, str]:
    """kappa = max(0, p) >= 0 by construction, provided the two pieces are exactly {p >= 0} and {p <= 0}, each
    with its multiplier (so the identities prove the decrease where the piece's flow is the true one)."""
    pieces = data["pieces"]
    ok = len(pieces) == 2
    for piece, sign in zip(pieces, (1.0, -1.0)):
        hs = [Polynomial.from_dict(h) for h in piece.get("halfspaces") or []]
        ok = ok and len(hs) == 1 and float(np.abs((hs[0] - sign * p).coefficients).max(initial=0.0)) == 0.0
        ok = ok and len(piece.get("halfspace_multipliers") or []) == 1
    return ("composite: kappa = max(0, p) >= 0 by construction; the pieces are {p >= 0} and {p <= 0}, each with "
            "an SOS multiplier of its half-set", bool(ok), f"{len(pieces)} piece(s)")


def independent_check(loop: ClosedLoop, data: dict) -> dict:
    if loop.is_recast:
        return recast_check(data, 20000, True, loop.recast.true_flow, loop.recast.true_sympy)
    return independent_check_data(data)


def independent_check_data(data: dict, samples: int = 20000, falsify: bool = True) -> dict:
    """Sample {W <= rho} (and the box) for W' + lambda W <= 0 under the piece that is active, and
    search each piece with ipopt (certify.synthesis.falsification.falsify) for a violation.

    A recast certificate is sampled in the original coordinates (``recast_check``; from the numbers
    alone, so with the stored flow F / D at the true sin/cos of each state, no ipopt)."""
    if data.get("recast"):
        return recast_check(data, samples, False)
    names = tuple(data["variables"])
    n = len(names)
    P = np.array(data["P"], dtype=float)
    z = Polynomial.variables_of(names)
    zero = Polynomial.zero(names)
    W = sum((float(P[i, j]) * z[i] * z[j] for i in range(n) for j in range(n)), zero)
    lam = float(data["lambda"])
    rho = data["rho"] if data["rho"] is not None else 1.0
    box = [Polynomial.from_dict(g) for g in data.get("box", [])]
    rng = np.random.default_rng(3)
    L = np.linalg.cholesky(P)
    directions = rng.normal(size=(samples, n))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    radii = rng.uniform(0, 1, size=(samples, 1)) ** (1 / n)
    points = np.linalg.solve(L.T, (directions * radii * np.sqrt(rho)).T).T
    inside = np.ones(samples, dtype=bool)
    for g in box:
        inside &= g.evaluate(points) >= 0
    points = points[inside]
    worst, failure, worst_falsified = -np.inf, None, np.inf
    for piece in data["pieces"]:
        flow = [Polynomial.from_dict(f) for f in piece["flow"]]
        W_dot = sum((W.diff(names[i]) * f for i, f in enumerate(flow)), zero)
        claim = W_dot + lam * W
        halfspaces = [Polynomial.from_dict(h) for h in piece["halfspaces"]]
        mask = np.ones(len(points), dtype=bool)
        for h in halfspaces:
            mask &= h.evaluate(points) >= 0
        if mask.any():
            values = claim.evaluate(points[mask])
            scale = W.evaluate(points[mask])
            worst = max(worst, float(np.max(values)))
            if np.any(values > 1e-9 * np.maximum(1.0, scale)):
                failure = f"{piece['name']}: W' + lambda W = {values.max():.3g} > 0 at a sampled point"
        if falsify:
            radius = float(np.sqrt(rho / np.linalg.eigvalsh(P).min())) * 1.01
            # around the equilibrium the claim vanishes to second order: with a tiny excluded ball every ipopt run
            # ends inside it (infeasible, no value); pieces through the origin exclude 5% of the radius instead
            # (the neighbourhood of 0 is the linearisation's, covered by the samples and the SOS identity)
            ball = (0.05 if piece.get("contains_origin") and piece.get("outer_multiplier") else 1e-4) * radius
            value, where = falsification.falsify(-1.0 * claim, names, [*halfspaces, *box], W, rho, radius,
                                                exclude_ball=ball)
            worst_falsified = min(worst_falsified, value)
            if value < -1e-7:
                failure = f"{piece['name']}: ipopt found W' + lambda W = {-value:.3g} > 0 at {np.round(where, 6).tolist()}"
    return {"passed": failure is None, "failure": failure, "samples": int(len(points)), "max_sampled": worst,
            "falsification_min": (worst_falsified if np.isfinite(worst_falsified) else None) if falsify else None,
            "falsification_converged": bool(np.isfinite(worst_falsified)) if falsify else None,
            "method": f"{len(points)} samples of the region" + (", ipopt multi-start per piece" if falsify else "")}
