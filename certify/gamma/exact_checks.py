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


def exact_identities(data: dict, flows=None, box=None, halfspaces=None,
                     denominator=None, lift=None, kappa_ref=None, equalities=None) -> dict[str, RationalPolynomial] | None:
    """{identity name: p} rebuilt exactly, or None when the data carry no exact W (or are recast).

    ``flows``: per piece, the flow rebuilt exactly from the problem (certify.certificate.exact_composite), used
    in place of the stored float flow; None: the stored flow read exactly. ``box`` likewise for the domain's
    box inequalities, ``halfspaces`` (per piece) for the pieces' half-spaces, ``denominator`` for a recast loop's D.
    ``lift`` (with ``flows``, ``box``, ``halfspaces`` and ``kappa_ref`` given as interval polynomials in u = z - z*):
    W, the multipliers and the outer/target forms read exactly and lifted to interval polynomials
    (certify.certificate.robust_composite: the identities about the true rest point z* of a Krawczyk box); a recast
    composite then also takes ``denominator`` and its circle ``equalities`` so (each zero at u = 0: z* on the circle).
    """
    sos = data["sos"]
    P_exact = data.get("P_exact")
    if not isinstance(sos.get("exact"), dict) or P_exact is None:
        return None
    n = len(data["variables"])
    L = lift or (lambda p: p)
    P = [[fraction(v) for v in row] for row in P_exact]
    W = L(_quadratic(P, 0, n))
    exact = sos["exact"]
    grams = {g["name"]: L(RationalPolynomial.from_gram(g["basis"], g["gram"])) for g in exact["grams"]}
    scalars = {k: fraction(v) for k, v in exact.get("scalars", {}).items()}
    box = list(box) if box is not None else [RationalPolynomial.from_dict(g, n) for g in data.get("box", [])]
    lam = Fraction(float(data["lambda"]))
    one = L(RationalPolynomial(n, {(0,) * n: Fraction(1)}))
    if data.get("recast"):
        if lift is not None and (equalities is None or denominator is None):
            raise ValueError("a recast composite about an interval rest point needs its shifted circles and D")
        return _recast_identities(data, W, grams, box, lam, flows, denominator, L, equalities)
    out: dict[str, RationalPolynomial] = {}
    zMz = None
    outer = data.get("outer")
    if outer:
        zMz = L(_quadratic([[Fraction(float(v)) for v in row] for row in outer["M"]], 0, n))
        out[outer["identity"]] = W - zMz
    target = data.get("target") or {}
    if target.get("identity"):
        Y = [[Fraction(float(v)) for v in row] for row in target["Y"]]
        r = n - len(Y)
        on_eta = type(W)(n, {e: c for e, c in W.terms.items() if not any(e[:r])})
        out[target["identity"]] = L(_quadratic(Y, r, n)) - on_eta
    region = data.get("kappa_on_region")
    if region and zMz is not None:  # kappa_ref - t (1 - z'Mz) SOS, the stored kappa_ref read exactly
        kappa = kappa_ref if kappa_ref is not None else RationalPolynomial.from_dict(data["kappa_ref"], n)
        out[region["identity"]] = kappa - grams[region["multiplier"]] * (one - zMz)
    for k, piece in enumerate(data["pieces"]):
        flow = list(flows[k]) if flows is not None else [RationalPolynomial.from_dict(f, n) for f in piece["flow"]]
        hss = list(halfspaces[k]) if halfspaces is not None else [RationalPolynomial.from_dict(h, n)
                                                                  for h in piece["halfspaces"]]
        p = W * (-lam)
        for i, f in enumerate(flow):
            p = p - W.diff(i) * f
        for name, hs in zip(piece["taus"], hss):
            p = p - hs * scalars[name]
        for name, g in zip(piece["multipliers"], box):
            p = p - grams[name] * g
        if piece["tau2"]:
            p = p - (one - W) * Fraction(float(data["tau2"]))
        if piece.get("outer_multiplier"):
            p = p - grams[piece["outer_multiplier"]] * (one - zMz)
        if piece.get("band"):
            if lift is not None:
                raise ValueError("a band piece is not rebuilt about an interval rest point")
            p = p - _band(W, piece, hss[0], scalars, one, n, out)
        if piece.get("halfspace_multipliers"):  # the polynomial pieces of kappa = max(0, p)
            for name, hs in zip(piece["halfspace_multipliers"], hss, strict=True):
                p = p - grams[name] * hs
        out[piece["identity"]] = p
    return out


def _band(W: RationalPolynomial, piece: dict, hs: RationalPolynomial, scalars: dict, one: RationalPolynomial, n: int,
          out: dict):
    """The band identity W - (a'z)^2 / (H + 1)^2 exactly into ``out`` (g = h/|h(0)| = a'z - 1, h(0) < 0);
    returns tau3 g (H - g) (as checks.py)."""
    b = hs.terms.get((0,) * n, Fraction(0))
    if not b < 0:
        raise ValueError("a band needs h(0) < 0")
    az = (hs - one * b) * (1 / abs(b))
    g = az - one
    H = Fraction(float(piece["band"]["H"]))
    out[piece["band"]["identity"]] = W - az * az * (1 / (H + 1) ** 2)
    return g * (one * H - g) * scalars[piece["band"]["tau"]]


def _recast_identities(data: dict, W: RationalPolynomial, grams: dict, box: list, lam: Fraction, flows=None,
                       denominator=None, lift=None, equalities=None) -> dict:
    """The recast composite's identities exactly (as ``certify.gamma.recast_program.rebuild_recast``):
    -W' - lambda D W - sum sigma_i g_i - sum l_k e_k per piece and D - sum tau_i g_i - sum m_k e_k, with the
    circles e_k = s^2 + c^2 + 2 c rebuilt from the angles (integer coefficients), W from P_exact, the Gram
    multipliers exact, and the stored flow, D and free multipliers read as the exact rationals they are.

    The flow's trigonometric constants (sin/cos of eta_e) are float roundings in the file; ``flows`` and
    ``denominator``, when given (certify check's exact link: sin/cos of the exact eta_e = 2 atan(t) are rational),
    are the loop rebuilt exactly and replace the stored F and D; without them the identity is exact for the stored
    flow, tied to the true closed loop by the sampled ``recast_check``. ``lift`` and ``equalities``: as for
    ``exact_identities`` (interval polynomials in u = z - z*, the circles given shifted).
    """
    names = tuple(data["variables"])
    n = len(names)
    rc = data["recast"]
    L = lift or (lambda p: p)
    equalities = list(equalities) if equalities is not None else circles(rc["angles"], names)
    D = denominator if denominator is not None else RationalPolynomial.from_dict(rc["denominator"], n)
    free = {k: L(RationalPolynomial.from_dict(v, n)) for k, v in rc["equality_multipliers"].items()}
    out: dict[str, RationalPolynomial] = {}
    for k, piece in enumerate(data["pieces"]):
        flow = list(flows[k]) if flows is not None else [RationalPolynomial.from_dict(f, n) for f in piece["flow"]]
        p = D * W * (-lam)
        for i, f in enumerate(flow):
            p = p - W.diff(i) * f
        for name, g in zip(piece["multipliers"], box, strict=True):
            p = p - grams[name] * g
        for name, e in zip(piece["equality_multipliers"], equalities, strict=True):
            p = p - free[name] * e
        out[piece["identity"]] = p
    positive = D
    for name, g in zip(rc["denominator_multipliers"], box, strict=True):
        positive = positive - grams[name] * g
    for m, e in zip(rc["denominator_equality_multipliers"].values(), equalities, strict=True):
        positive = positive - L(RationalPolynomial.from_dict(m, n)) * e
    out[rc["denominator_identity"]] = positive
    return out


def circles(angles: list, names: tuple) -> list[RationalPolynomial]:
    """The circle s^2 + c^2 + 2c = 0 (c = cos - 1) of each recast angle (x, s, c), in the variables ``names``."""
    n = len(names)
    index = {name: i for i, name in enumerate(names)}
    out = []
    for _, sv, cv in angles:
        s, c = (tuple(2 * int(j == index[v]) for j in range(n)) for v in (sv, cv))
        out.append(RationalPolynomial(n, {s: Fraction(1), c: Fraction(1), tuple(int(j == index[cv]) for j in
                                                                                 range(n)): Fraction(2)}))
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


def recast_sublevel_in_box(P_rows, rho, box: list[dict], n: int) -> tuple[bool, str]:
    """Whether {y' P y <= rho} lies in every box inequality g >= 0, decided in exact rational arithmetic.

    P (``P_exact`` when stored), rho and each g's coefficients are read as the exact rationals they are.
    With y'Py <= rho, a'y ranges over [-R, R], R^2 = rho a'P^-1 a (P positive definite). An affine g = a'y + b
    holds on the ellipsoid iff b > 0 and rho a'P^-1 a <= b^2. A quadratic g = -y'Hy... with -H = a a' of rank
    one and the linear part l = beta a is -t^2 + beta t + g0 in t = a'y, concave: it holds on [-R, R] iff
    g0 >= R^2 and (g0 - R^2)^2 >= beta^2 R^2, where R^2 = rho trace(P^-1 (-H)) and beta^2 = l'l / trace(-H),
    all rational, so no square root is taken. Polynomials of degree > 2 (recast.py's Taylor ties of a bare
    angle) hold wherever the angle's own bound does, which is a box inequality itself, and are skipped
    (as ``largest_recast_sublevel`` does). Any other quadratic fails the check. (passed, detail).
    """
    P = [[fraction(v) for v in row] for row in P_rows]
    rho = fraction(rho)
    P_inv = _inverse(P)
    if P_inv is None:
        return False, "P is singular"
    worst = None
    for k, g in enumerate(box):
        degree = max((sum(e) for e in g["exponents"]), default=0)
        if degree > 2:
            continue
        constant, linear, H = _quadratic_parts(g, n)
        if degree <= 1:
            ok = constant > 0 and rho * _form(P_inv, linear) <= constant * constant
        else:
            minus_H = [[-v for v in row] for row in H]
            trace = sum(minus_H[i][i] for i in range(n))
            if not _rank_one_psd(minus_H) or trace <= 0 or not _parallel(linear, minus_H, trace):
                return False, f"box inequality {k} is not of the form -(a'y - t1)(a'y - t2)"
            R2 = rho * sum(P_inv[i][j] * minus_H[j][i] for i in range(n) for j in range(n))
            beta2 = sum(v * v for v in linear) / trace
            ok = constant >= R2 and (constant - R2) ** 2 >= beta2 * R2
        if not ok:
            return False, f"box inequality {k} is violated on the ellipsoid"
        worst = k
    return True, "every affine and rank-one quadratic box inequality holds on {y'Py <= rho} (exact)" + (
        "" if worst is not None else "; no inequality of degree <= 2")


def _quadratic_parts(g: dict, n: int):
    """(constant, linear coefficients, symmetric H with g = y'Hy + l'y + g0) of a degree-2 polynomial, exactly."""
    constant, linear = Fraction(0), [Fraction(0)] * n
    H = [[Fraction(0)] * n for _ in range(n)]
    for exponent, c in zip(g["exponents"], g["coefficients"]):
        c = fraction(c)
        idx = [i for i in range(n) for _ in range(int(exponent[i]))]
        if not idx:
            constant += c
        elif len(idx) == 1:
            linear[idx[0]] += c
        elif idx[0] == idx[1]:
            H[idx[0]][idx[0]] += c
        else:
            H[idx[0]][idx[1]] += c / 2
            H[idx[1]][idx[0]] += c / 2
    return constant, linear, H


def _rank_one_psd(M) -> bool:
    """M = a a' for some real a: nonnegative diagonal and every 2 x 2 minor zero (exact)."""
    n = len(M)
    return all(M[i][i] >= 0 for i in range(n)) and all(
        M[i][i] * M[j][j] == M[i][j] * M[j][i] and M[i][j] == M[j][i] and M[i][k] * M[j][l] == M[i][l] * M[j][k]
        for i in range(n) for j in range(n) for k in range(n) for l in range(n))


def _parallel(linear, M, trace) -> bool:
    """l = beta a for M = a a': l l' trace(M) = (l'l) M entrywise (exact)."""
    ll = sum(v * v for v in linear)
    return all(linear[i] * linear[j] * trace == ll * M[i][j] for i in range(len(M)) for j in range(len(M)))


def _form(M, v) -> Fraction:
    return sum(v[i] * M[i][j] * v[j] for i in range(len(v)) for j in range(len(v)))


def _inverse(M):
    """The exact inverse of a square rational matrix (Gauss-Jordan), or None when singular."""
    n = len(M)
    A = [list(row) + [Fraction(int(i == j)) for j in range(n)] for i, row in enumerate(M)]
    for col in range(n):
        pivot = next((r for r in range(col, n) if A[r][col] != 0), None)
        if pivot is None:
            return None
        A[col], A[pivot] = A[pivot], A[col]
        inv = 1 / A[col][col]
        A[col] = [v * inv for v in A[col]]
        for r in range(n):
            if r != col and A[r][col] != 0:
                factor = A[r][col]
                A[r] = [a - factor * b for a, b in zip(A[r], A[col])]
    return [row[n:] for row in A]
