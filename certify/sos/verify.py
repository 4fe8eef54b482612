"""Solver-free re-verification of SOS certificates (plain-number data).

Criterion (Löfberg 2009, "Pre- and post-processing sum-of-squares programs in practice", with
the residual absorbed explicitly). For an "sos" identity

    p - sum_i sigma_i g_i - sum_j l_j e_j = sum_b m_b' Q_b m_b,      sigma_i = sum m' Q m,

all numbers float64 as stored, the checker

1. computes the coefficient residual r (one entry per monomial alpha) of the identity and a
   rounding bound delta_alpha = 2 (L + 2) u a_alpha, where a_alpha is the same sum with every
   term replaced by its absolute value, L the number of summands and u = 2^-53; set
   rho_alpha = |r_alpha| + delta_alpha;
2. assigns every monomial alpha with rho_alpha > 0 to one entry (i, j) of one absorbing Gram
   block with m_i + m_j = alpha (a diagonal entry when 2 m_i = alpha, else a symmetric
   off-diagonal pair carrying rho_alpha / 2 each); this defines E_b with
   m' (Q + E) m = p exactly and ||E_b||_2 <= ||E_b||_F <= N_b max_alpha rho_alpha;
   a monomial that no entry can absorb must have |r_alpha| <= delta_alpha (zero up to rounding);
3. accepts block b iff  lambda_min(Q_b) - s_b > ||E_b||_F,  with s_b = 10 N_b u ||Q_b||_F the
   eigen-solver's error bound; then Q_b + E_b is positive definite, so the identity holds with
   a PSD Gram matrix and the left side is SOS.

Every multiplier Gram matrix (role "multiplier") must satisfy lambda_min(Q) - s > 0.
"equal" identities (definitions p == q with no Gram matrix to absorb into) pass when
max |p - q| <= equal_tol * max(1, max|coefficients|); scalar inequalities when value >= -ineq_tol.
A negative eigenvalue, an unabsorbable residual, or a broken identity fails verification.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from certify.errors import CertifyError

from .basis import gram_pairs
from .polynomial import Polynomial, monomial_keys

__all__ = ["VerificationReport", "verify", "CERTIFICATE_FORMAT", "CRITERION", "NUMERICAL_CRITERION"]

CERTIFICATE_FORMAT = "certify.sos.certificate/1"
U = 2.0**-53
CRITERION = (
    "for each absorbing Gram block: lambda_min(Q) - 10*N*u*||Q||_F > ||E||_F, where E places each "
    "coefficient residual |r_a| + rounding bound on one Gram entry producing monomial a "
    "(||E||_F <= N*max|r|, Löfberg 2009); multiplier Grams: lambda_min(Q) - 10*N*u*||Q||_F > 0; "
    "unabsorbable residuals must be at rounding level"
)
NUMERICAL_CRITERION = (
    "NOT a proof: lambda_min(Q) >= -tol*max(1, ||Q||_2) for every Gram and max coefficient residual <= tol*max(1, scale)"
)


@dataclass(frozen=True)
class VerificationReport:
    """Outcome of re-checking a certificate.

    gram_min_eigenvalues: block name -> lambda_min(Q) of the stored (projected) Gram matrix.
    gram_required: block name -> the lower bound lambda_min had to exceed (||E||_F + s, or s).
    identity_residuals: identity name -> max_alpha |r_alpha| (coefficient residual).
    margin: the largest Gram margin (Q - margin*I in the cone) used when solving.
    """

    passed: bool
    gram_min_eigenvalues: dict[str, float]
    gram_required: dict[str, float]
    identity_residuals: dict[str, float]
    margin: float
    failures: tuple[str, ...] = ()
    criterion: str = CRITERION
    notes: tuple[str, ...] = field(default=())
    level: str = "sound"
    sound_passed: bool = False
    numerical_passed: bool = False

    @property
    def min_eigenvalue(self) -> float:
        return min(self.gram_min_eigenvalues.values(), default=float("inf"))

    @property
    def max_residual(self) -> float:
        return max(self.identity_residuals.values(), default=0.0)

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["failures"], d["notes"] = list(self.failures), list(self.notes)
        return d

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> VerificationReport:
        d = dict(d)
        d["failures"], d["notes"] = tuple(d.get("failures", ())), tuple(d.get("notes", ()))
        return cls(**d)


def _empty(d: dict[str, Any]) -> bool:
    """True for the zero polynomial written with no terms at all (what :func:`_poly` would read as 0)."""
    return len(d["exponents"]) == 0 and len(d["coefficients"]) == 0


def _poly(d: dict[str, Any], variables) -> Polynomial:
    return Polynomial.from_terms(np.array(d["exponents"], dtype=np.int64).reshape(-1, len(variables)), d["coefficients"], variables)


def verify(data: dict[str, Any], *, level: str = "sound", equal_tol: float = 1e-8, ineq_tol: float = 1e-9,
           numerical_tol: float = 1e-7) -> VerificationReport:
    """Re-check a certificate dict (from ``SOSResult.certificate_data()``) without any solver.

    ``level="sound"`` (default) applies the criterion of the module docstring. ``level="numerical"``
    is the usual tolerance test of SOS toolboxes and is NOT a proof: every Gram lambda_min >=
    -numerical_tol * max(1, ||Q||_2) and every identity residual <= numerical_tol * max(1, scale).
    It exists because a polynomial on the boundary of the SOS cone (every Gram matrix singular,
    e.g. p with real zeros such as (x^2 - y^2)^2 + 1) can never pass the sound test in floating
    point. Both verdicts are always reported (``sound_passed``, ``numerical_passed``).

    Long because it is the criterion of the module docstring written out step by step (residuals
    with their rounding bounds, absorption into Gram entries, the eigenvalue test per block, the
    multiplier, equality and scalar checks), in the order a reader checks it against the proof.
    """
    if level not in ("sound", "numerical"):
        raise CertifyError(f"verification level must be 'sound' or 'numerical', got {level!r}")
    if isinstance(data, str):
        data = json.loads(data)
    if data.get("format") != CERTIFICATE_FORMAT:
        raise CertifyError(f"not an SOS certificate (format {data.get('format')!r}, expected {CERTIFICATE_FORMAT!r})")
    variables = tuple(data["variables"])
    failures: list[str] = []
    notes: list[str] = []
    grams: dict[str, tuple[np.ndarray, np.ndarray, dict]] = {}
    min_eig: dict[str, float] = {}
    eig_scale: dict[str, float] = {}  # max(1, |lambda|_max) of the numerical test, from the same spectrum
    slack: dict[str, float] = {}
    for g in data["grams"]:
        basis = np.array(g["basis"], dtype=np.int64).reshape(-1, len(variables))
        q = np.array(g["gram"], dtype=float).reshape(basis.shape[0], basis.shape[0])
        if not np.all(np.isfinite(q)):
            failures.append(f"Gram {g['name']}: non-finite entries")
            q = np.nan_to_num(q)
        asym = float(np.abs(q - q.T).max(initial=0.0))
        if asym > 0:
            notes.append(f"Gram {g['name']}: asymmetry {asym:.2e} removed by symmetrising")
        q = 0.5 * (q + q.T)
        grams[g["name"]] = (basis, q, g)
        n = basis.shape[0]
        w = np.linalg.eigvalsh(q) if n else None
        min_eig[g["name"]] = float(w[0]) if n else float("inf")
        eig_scale[g["name"]] = max(1.0, float(np.abs(w).max(initial=0.0))) if n else 1.0
        slack[g["name"]] = 10.0 * n * U * float(np.linalg.norm(q))
    required: dict[str, float] = {name: slack[name] for name in grams}
    residuals: dict[str, float] = {}
    scales: dict[str, float] = {}
    hard_failures: list[str] = []

    absorbing = set()
    for ident in data["identities"]:
        name = ident["name"]
        if ident["kind"] == "equal":
            if _empty(ident["lhs"]) and _empty(ident["rhs"]):  # 0 == 0 (rows facial reduction emptied): no parse
                residuals[name], scales[name] = 0.0, 1.0
                continue
            lhs, rhs = _poly(ident["lhs"], variables), _poly(ident["rhs"], variables)
            r = lhs - rhs
            scale = max(1.0, lhs.max_abs_coefficient(), rhs.max_abs_coefficient())
            residuals[name] = r.max_abs_coefficient()
            scales[name] = scale
            if residuals[name] > equal_tol * scale:
                hard_failures.append(f"identity {name}: residual {residuals[name]:.3e}")
                failures.append(f"identity {name}: max coefficient residual {residuals[name]:.3e} > {equal_tol:.1e} * {scale:.3g}")
            continue
        if ident["kind"] != "sos":
            raise CertifyError(f"identity {name}: unknown kind {ident['kind']!r}")
        terms = _IdentityTerms(len(variables))
        terms.add(*_arrays(ident["p"], len(variables)))
        for term in ident.get("ineq_terms", []):
            ge, gc = _arrays(term["g"], len(variables))
            for bname in term["grams"]:
                basis, q, _ = _gram(grams, bname, name)
                terms.add_product(ge, gc, *_gram_terms(basis, q), sign=-1.0)
        for term in ident.get("eq_terms", []):
            terms.add_product(*_arrays(term["e"], len(variables)), *_arrays(term["l"], len(variables)), sign=-1.0)
        blocks = []
        for bname in ident["grams"]:
            basis, q, _ = _gram(grams, bname, name)
            absorbing.add(bname)
            blocks.append((bname, basis, q))
            pe, pv = _gram_terms(basis, q)
            terms.add(pe, -pv)
        mono_exps, r, a, nsum = terms.totals()
        residuals[name] = float(np.abs(r).max(initial=0.0))
        scales[name] = float(a.max(initial=0.0))
        # Rounding bound of the float64 evaluation of every coefficient: nsum is the number of raw
        # summands (products of at most three stored numbers) over the whole identity.
        rho = 2.0 * (nsum + 2) * U * a
        exact = np.abs(r)
        _absorb(name, mono_exps, exact + rho, exact, rho, blocks, min_eig, slack, required, failures)

    for name, (basis, q, g) in grams.items():
        if name in absorbing:
            continue
        if not min_eig[name] - slack[name] > 0:
            failures.append(f"multiplier Gram {name}: lambda_min {min_eig[name]:.3e} is not > {slack[name]:.1e}")

    for ineq in data.get("inequalities", []):
        val = float(ineq["value"])
        if val < -ineq_tol * max(1.0, abs(val)):
            failures.append(f"inequality {ineq['name']}: value {val:.3e} < 0")
            hard_failures.append(failures[-1])

    margin = max([float(g.get("margin", 0.0)) for _, _, g in grams.values()] + [float(data.get("margin", 0.0))])
    sound = not failures
    num_fail = list(hard_failures)
    for name in grams:
        scale = eig_scale[name]
        if min_eig[name] < -numerical_tol * scale:
            num_fail.append(f"Gram {name}: lambda_min {min_eig[name]:.3e} < -{numerical_tol:.1e} * {scale:.3g}")
    for name, res in residuals.items():
        if res > numerical_tol * max(1.0, scales.get(name, 1.0)):
            num_fail.append(f"identity {name}: residual {res:.3e} > {numerical_tol:.1e}")
    numerical = not num_fail
    if not sound and numerical:
        notes.append(
            "the Gram matrices are numerically PSD but fail the sound test: the polynomial is probably on the "
            "boundary of the SOS cone (singular Gram, e.g. real zeros), which floating point cannot certify; "
            "use a Gram margin or a positive-definite formulation (or level='numerical', which is not a proof)"
        )
    if level == "numerical":
        return VerificationReport(numerical, min_eig, required, residuals, margin, tuple(num_fail), NUMERICAL_CRITERION,
                                  tuple(notes), "numerical", sound, numerical)
    return VerificationReport(sound, min_eig, required, residuals, margin, tuple(failures), CRITERION, tuple(notes),
                              "sound", sound, numerical)


def _gram(grams, bname, ident):
    if bname not in grams:
        raise CertifyError(f"identity {ident} refers to unknown Gram block {bname!r}")
    return grams[bname]


def _arrays(d: dict[str, Any], n: int) -> tuple[np.ndarray, np.ndarray]:
    """(exponents (M, n), coefficients (M,)) of a stored polynomial."""
    return np.array(d["exponents"], dtype=np.int64).reshape(-1, n), np.array(d["coefficients"], dtype=float).reshape(-1)


def _gram_terms(basis: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Raw terms of m' Q m: exponents m_i + m_j and values (2 - [i == j]) Q_ij over i <= j."""
    i, j, exps = gram_pairs(basis)
    return exps, np.where(i == j, 1.0, 2.0) * q[i, j]


_MEMO_LIMIT = 256
_TOTALS_MEMO: dict[bytes, tuple[np.ndarray, np.ndarray, np.ndarray, int]] = {}
_SLOT_MEMO: dict[bytes, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}


def _memo_put(memo: dict, key: bytes, value):
    if len(memo) >= _MEMO_LIMIT:
        memo.clear()
    memo[key] = value
    return value


def _exps_key(arrays) -> bytes:
    """Structural key of a list of exponent arrays (shapes and entries)."""
    parts = []
    for a in arrays:
        a = np.ascontiguousarray(a, dtype=np.int64)
        parts.append(np.array(a.shape, dtype=np.int64).tobytes())
        parts.append(a.tobytes())
    return b"|".join(parts)


class _IdentityTerms:
    """Raw terms (exponent, value) of one identity, summed per monomial in ONE pass at the end.

    Products of two stored polynomials are expanded term by term (outer sums of exponents, outer
    products of values), never canonicalised piece by piece, so the summand count used by the
    rounding bound is the true one. Which raw term lands on which monomial depends only on the
    exponents, so that map is memoised by their bytes (re-solves of one structure re-verify
    new numbers on the same exponents).
    """

    def __init__(self, n: int) -> None:
        self.n = n
        self.structure: list[np.ndarray] = []  # exponent arrays: one per plain piece, two per product
        self.kinds: list[str] = []
        self.vals: list[np.ndarray] = []

    def add(self, exps: np.ndarray, vals: np.ndarray) -> None:
        self.structure.append(exps)
        self.kinds.append("a")
        self.vals.append(vals)

    def add_product(self, e1, c1, e2, c2, sign: float) -> None:
        self.structure += [e1, e2]
        self.kinds.append("p")
        self.vals.append(sign * np.outer(c1, c2).reshape(-1))

    def _expanded(self) -> np.ndarray:
        out, k = [], 0
        for kind in self.kinds:
            if kind == "a":
                out.append(self.structure[k])
                k += 1
            else:
                e1, e2 = self.structure[k], self.structure[k + 1]
                out.append((e1[:, None, :] + e2[None, :, :]).reshape(-1, self.n))
                k += 2
        return np.concatenate(out) if out else np.zeros((0, self.n), dtype=np.int64)

    def totals(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
        """(monomials (M, n), residual r (M,), absolute sum a (M,), number of raw summands)."""
        key = "".join(self.kinds).encode() + b"#" + _exps_key(self.structure)
        hit = _TOTALS_MEMO.get(key)
        if hit is None:
            exps = self._expanded()
            mk = monomial_keys(exps)
            if mk is None:
                _, first, inv = np.unique(exps, axis=0, return_index=True, return_inverse=True)
            else:
                _, first, inv = np.unique(mk, return_index=True, return_inverse=True)
            hit = _memo_put(_TOTALS_MEMO, key, (exps[first], inv.reshape(-1), first, int(exps.shape[0])))
        mono, inv, first, count = hit
        vals = np.concatenate(self.vals) if self.vals else np.zeros(0)
        if not np.all(np.isfinite(vals)):
            vals = np.nan_to_num(vals, nan=np.inf)
        r = np.bincount(inv, weights=vals, minlength=first.size)
        a = np.bincount(inv, weights=np.abs(vals), minlength=first.size)
        return mono, r, a, count


def _slot_keys(mono_exps: np.ndarray, blocks) -> tuple[np.ndarray, list[tuple[np.ndarray, np.ndarray]]]:
    """Common integer keys (or row tuples) for the monomials and every block's Gram entries."""
    pair_exps = [gram_pairs(b)[2] for _, b, _ in blocks]
    base = int(max([int(mono_exps.max(initial=0))] + [int(e.max(initial=0)) for e in pair_exps])) + 1
    mk = monomial_keys(mono_exps, base)
    if mk is not None:
        pk = [monomial_keys(e, base) for e in pair_exps]
        if all(k is not None for k in pk):
            return mk, [(k, gram_pairs(b)[0] == gram_pairs(b)[1]) for k, (_, b, _) in zip(pk, blocks)]
    # Too many variables / degrees for an int64 key: rank the rows jointly instead.
    allrows = np.concatenate([mono_exps] + pair_exps)
    _, inv = np.unique(allrows, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    out, pos = [], mono_exps.shape[0]
    for e, (_, b, _) in zip(pair_exps, blocks):
        i, j, _ = gram_pairs(b)
        out.append((inv[pos:pos + e.shape[0]], i == j))
        pos += e.shape[0]
    return inv[: mono_exps.shape[0]], out


def _slot_table(mono_exps: np.ndarray, bases: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per monomial: (has a Gram entry, that entry is diagonal, its block index); memoised by the exponents."""
    key = _exps_key([mono_exps] + bases)
    hit = _SLOT_MEMO.get(key)
    if hit is not None:
        return hit
    mk, block_keys = _slot_keys(mono_exps, [(None, b, None) for b in bases])
    keys = np.concatenate([k for k, _ in block_keys])
    diag = np.concatenate([d for _, d in block_keys])
    owner = np.concatenate([np.full(k.size, bi) for bi, (k, _) in enumerate(block_keys)])
    order = np.lexsort((np.arange(keys.size), ~diag, keys))  # by key, diagonal first, then first in order
    keys, diag, owner = keys[order], diag[order], owner[order]
    first = np.ones(keys.size, dtype=bool)
    first[1:] = keys[1:] != keys[:-1]
    slot_keys, slot_diag, slot_owner = keys[first], diag[first], owner[first]
    if slot_keys.size == 0:
        none = np.zeros(mk.size, dtype=bool)
        return _memo_put(_SLOT_MEMO, key, (none, none, np.zeros(mk.size, dtype=np.int64)))
    pos = np.minimum(np.searchsorted(slot_keys, mk), slot_keys.size - 1)
    has = slot_keys[pos] == mk
    return _memo_put(_SLOT_MEMO, key, (has, slot_diag[pos] & has, np.where(has, slot_owner[pos], 0)))


def _absorb(name, mono_exps, rho_total, exact, rho, blocks, min_eig, slack, required, failures) -> None:
    """Assign residual monomials to Gram entries and check lambda_min - slack > ||E||_F per block.

    Each monomial goes to the first diagonal entry producing it (blocks and entries in order), or
    if none, to the first off-diagonal pair (carrying rho/2 on each of its two entries).
    """
    if not blocks:
        bad = exact > rho
        if np.any(bad):
            failures.append(f"identity {name}: residual {exact.max():.3e} and no Gram matrix to absorb it")
        return
    has, diag, owner = _slot_table(mono_exps, [b for _, b, _ in blocks])
    active = rho_total > 0.0
    lost = active & ~has & (exact > rho)
    if np.any(lost):
        failures.append(f"identity {name}: residual {float(exact[lost].max()):.3e} on a monomial no Gram entry can absorb")
    take = active & has
    weight = np.where(diag[take], 1.0, 0.5) * rho_total[take] ** 2
    e2 = np.bincount(owner[take], weights=weight, minlength=len(blocks))
    for bi, (bname, basis, _) in enumerate(blocks):
        need = float(np.sqrt(e2[bi])) + slack[bname]
        required[bname] = need
        if not min_eig[bname] > need:
            failures.append(f"Gram {bname} of identity {name}: lambda_min {min_eig[bname]:.3e} is not > required {need:.3e}")
