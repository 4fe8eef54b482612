"""The composite certificate's identities rebuilt in exact rational arithmetic (for ``check_composite``).

The same polynomials as :func:`certify.gamma.checks.rebuild_identities`, from the same stored
numbers (each float read as the exact rational it is) but with W = z' P_exact z from the exact
Gram matrix and every multiplier from the exact section of the SOS certificate, and without the
float rounding of the products. The exact SOS check then proves W' <= -lambda W exactly for the
W that the claims use. Recast (trigonometric) composites keep the float rebuild (stated in the check).
"""

from __future__ import annotations

from fractions import Fraction

from certify.sos import RationalPolynomial
from certify.sos.rational import fraction


def exact_identities(data: dict) -> dict[str, RationalPolynomial] | None:
    """{identity name: p} rebuilt exactly, or None when the data carry no exact W (or are recast)."""
    sos = data["sos"]
    P_exact = data.get("P_exact")
    if data.get("recast") or not isinstance(sos.get("exact"), dict) or P_exact is None:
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
        out[piece["identity"]] = p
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
