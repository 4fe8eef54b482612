"""The composite certificate's identities rebuilt in exact rational arithmetic (for ``check_composite``).

The same polynomials as :func:`certify.gamma.checks.rebuild_identities`, from the same stored
numbers (each float read as the exact rational it is) but with W = z' P_exact z from the exact
Gram matrix and every multiplier from the exact section of the SOS certificate, and without the
float rounding of the products. The exact SOS check then proves W' <= -lambda W exactly for the
W that the claims use. Recast (trigonometric) composites likewise (``_recast_identities``): their
identities are exact for the stored flow, whose trigonometric constants are float roundings.
"""

from __future__ import annotations

from fractions import Fraction

from certify.sos import RationalPolynomial
from certify.sos.rational import fraction


def exact_identities(data: dict) -> dict[str, RationalPolynomial] | None:
    """{identity name: p} rebuilt exactly, or None when the data carry no exact W (or are recast)."""
    sos = data["sos"]
    P_exact = data.get("P_exact")
    if not isinstance(sos.get("exact"), dict) or P_exact is None:
        return None
    n = len(data["variables"])
    P = [[fraction(v) for v in row] for row in P_exact]
    W = _quadratic(P, 0, n)
    exact = sos["exact"]
    grams = {g["name"]: RationalPolynomial.from_gram(g["basis"], g["gram"]) for g in exact["grams"]}
    scalars = {k: fraction(v) for k, v in exact.get("scalars", {}).items()}
    box = [RationalPolynomial.from_dict(g, n) for g in data.get("box", [])]
    lam = Fraction(float(data["lambda"]))
    one = RationalPolynomial(n, {(0,) * n: Fraction(1)})
    if data.get("recast"):
        return _recast_identities(data, W, grams, box, lam)
    out: dict[str, RationalPolynomial] = {}
    zMz = None
    outer = data.get("outer")
    if outer:
        zMz = _quadratic([[Fraction(float(v)) for v in row] for row in outer["M"]], 0, n)
        out[outer["identity"]] = W - zMz
    target = data.get("target") or {}
    if target.get("identity"):
        Y = [[Fraction(float(v)) for v in row] for row in target["Y"]]
        r = n - len(Y)
        on_eta = RationalPolynomial(n, {e: c for e, c in W.terms.items() if not any(e[:r])})
        out[target["identity"]] = _quadratic(Y, r, n) - on_eta
    for piece in data["pieces"]:
        flow = [RationalPolynomial.from_dict(f, n) for f in piece["flow"]]
        p = -RationalPolynomial.sum((W.diff(i) * f for i, f in enumerate(flow)), n) - W * lam
        for name, hs in zip(piece["taus"], piece["halfspaces"]):
            p = p - RationalPolynomial.from_dict(hs, n) * scalars[name]
        for name, g in zip(piece["multipliers"], box):
            p = p - grams[name] * g
        if piece["tau2"]:
            p = p - (one - W) * Fraction(float(data["tau2"]))
        if piece.get("outer_multiplier"):
            p = p - grams[piece["outer_multiplier"]] * (one - zMz)
        if piece.get("band"):
            p = p - _band(W, piece, scalars, one, n, out)
        if piece.get("halfspace_multipliers"):  # the polynomial pieces of kappa = max(0, p)
            for name, hs in zip(piece["halfspace_multipliers"], piece["halfspaces"], strict=True):
                p = p - grams[name] * RationalPolynomial.from_dict(hs, n)
        out[piece["identity"]] = p
    return out


def _band(W: RationalPolynomial, piece: dict, scalars: dict, one: RationalPolynomial, n: int, out: dict):
    """The band identity W - (a'z)^2 / (H + 1)^2 exactly into ``out`` (g = h/|h(0)| = a'z - 1, h(0) < 0);
    returns tau3 g (H - g) (as checks.py)."""
    hs = RationalPolynomial.from_dict(piece["halfspaces"][0], n)
    b = hs.terms.get((0,) * n, Fraction(0))
    if not b < 0:
        raise ValueError("a band needs h(0) < 0")
    az = (hs - one * b) * (1 / abs(b))
    g = az - one
    H = Fraction(float(piece["band"]["H"]))
    out[piece["band"]["identity"]] = W - az * az * (1 / (H + 1) ** 2)
    return g * (one * H - g) * scalars[piece["band"]["tau"]]


def _recast_identities(data: dict, W: RationalPolynomial, grams: dict, box: list, lam: Fraction) -> dict:
    """The recast composite's identities exactly (as ``certify.gamma.recast_program.rebuild_recast``):
    -W' - lambda D W - sum sigma_i g_i - sum l_k e_k per piece and D - sum tau_i g_i - sum m_k e_k, with the
    circles e_k = s^2 + c^2 + 2 c rebuilt from the angles (integer coefficients), W from P_exact, the Gram
    multipliers exact, and the stored flow, D and free multipliers read as the exact rationals they are.

    The flow's trigonometric constants (sin/cos of eta_e) are float roundings in the file: the identity
    is exact for the stored flow; that flow is the true closed loop is the sampled ``recast_check``.
    """
    names = tuple(data["variables"])
    n = len(names)
    rc = data["recast"]
    index = {name: i for i, name in enumerate(names)}
    equalities = []
    for _, sv, cv in rc["angles"]:
        s, c = (tuple(2 * int(j == index[v]) for j in range(n)) for v in (sv, cv))
        equalities.append(RationalPolynomial(n, {s: Fraction(1), c: Fraction(1), tuple(int(j == index[cv]) for j in
                                                                                        range(n)): Fraction(2)}))
    D = RationalPolynomial.from_dict(rc["denominator"], n)
    free = {k: RationalPolynomial.from_dict(v, n) for k, v in rc["equality_multipliers"].items()}
    out: dict[str, RationalPolynomial] = {}
    for piece in data["pieces"]:
        flow = [RationalPolynomial.from_dict(f, n) for f in piece["flow"]]
        p = -RationalPolynomial.sum((W.diff(i) * f for i, f in enumerate(flow)), n) - D * W * lam
        for name, g in zip(piece["multipliers"], box, strict=True):
            p = p - grams[name] * g
        for name, e in zip(piece["equality_multipliers"], equalities, strict=True):
            p = p - free[name] * e
        out[piece["identity"]] = p
    positive = D
    for name, g in zip(rc["denominator_multipliers"], box, strict=True):
        positive = positive - grams[name] * g
    for m, e in zip(rc["denominator_equality_multipliers"].values(), equalities, strict=True):
        positive = positive - RationalPolynomial.from_dict(m, n) * e
    out[rc["denominator_identity"]] = positive
    return out


def _quadratic(M: list[list[Fraction]], offset: int, n: int) -> RationalPolynomial:
    """z' M z over the variables offset, offset + 1, ... of n."""
    terms: dict[tuple[int, ...], Fraction] = {}
    for i, row in enumerate(M):
        for j, value in enumerate(row):
            if value:
                e = [0] * n
                e[offset + i] += 1
                e[offset + j] += 1
                terms[tuple(e)] = terms.get(tuple(e), Fraction(0)) + value
    return RationalPolynomial(n, terms)
