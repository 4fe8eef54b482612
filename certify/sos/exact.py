"""Exact SOS certificates: rational rounding and projection (Peyrl and Parrilo 2008), and their check.

From a solved program's decision vector z (floats):

1. round every entry to a rational (:func:`certify.sos.rational.round_rational`; a solver's 1e-24
   noise becomes 0);
2. facial reduction (optional): basis monomials whose Gram diagonal is numerically 0 get exactly
   zero rows, and no identity may use them (a polynomial on the boundary of the SOS cone);
3. the identities' monomials that no usable absorbing Gram entry produces ("uncovered") are made
   to hold exactly by a least-norm correction of the other decision values (free coefficients,
   multiplier Grams, scalars), solved in exact rational arithmetic (a small system: one row per
   uncovered monomial);
4. every other monomial of every identity is made to hold exactly by moving only one of that
   monomial's absorbing Gram entries (a diagonal one when there is one): the identities are sparse,
   each absorbing entry appears in one monomial of one identity, so this is a diagonal system. One
   entry rather than the least-norm spread keeps the denominators dyadic (the data are floats), which
   keeps the exact LDL' cheap; the residuals moved are ~1e-12, far below the Gram margins;
5. an exact LDL' of every Gram matrix proves it PSD; nonnegative scalars and inequalities are
   checked exactly.

The result is the ``"exact"`` section of the certificate data: rationals as strings "p/q".
:func:`verify_exact` re-checks that section from the data alone. No floating-point number enters
the check: float data (the identities' g, e) are read as the exact rationals they are.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

import numpy as np

from certify.errors import CertifyError

from .exact_rows import EXACT_FORMAT, _block_matrix, _rows_of, _section, _solve_least_norm, _zero_rows
from .handles import KIND_FREE, KIND_GRAM_ABS, KIND_GRAM_MULT, KIND_NONNEG, KIND_SCALAR
from .rational import RationalPolynomial, fraction, fraction_text, psd_by_ldl, round_rational

__all__ = ["EXACT_FORMAT", "ExactReport", "check_certificate", "exact_certificate", "rational_of", "solve_exact",
           "verify_exact"]

DROP_TOLERANCES = (None, 1e-9, 1e-7)
"""Facial-reduction thresholds tried in order (relative to the block's largest diagonal); None: none."""
GRID_BITS = (40, 20)
"""Rounding grids 2^-bits tried in order: fine first (an interior solution), then coarse (a boundary one)."""


@dataclass
class ExactReport:
    """Outcome of :func:`verify_exact` (or of the rounding): passed, the failures, the time taken."""

    passed: bool
    failures: list[str] = field(default_factory=list)
    seconds: float = 0.0
    checked: list[str] = field(default_factory=list)
    z: list[float] | None = None  # the projected decision values, when they moved beyond rounding (kernel projection)

    def to_json(self) -> dict[str, Any]:
        return {"passed": self.passed, "failures": list(self.failures), "seconds": self.seconds,
                "checked": list(self.checked)}


# ----------------------------------------------------------------------------------------
# rounding and projection (from a program)



def exact_certificate(prog, z_float: np.ndarray, theta: np.ndarray) -> tuple[dict[str, Any] | None, ExactReport]:
    """The exact section for a solved program (steps of the module docstring), or None and why not.

    Facial reduction thresholds are tried in order (:data:`DROP_TOLERANCES`); the first that gives
    PSD rational Gram matrices wins.
    """
    start = time.perf_counter()
    failures: list[str] = []
    for bits in GRID_BITS:
        for tolerance in DROP_TOLERANCES:
            data, why = _round_and_project(prog, np.asarray(z_float, dtype=float), theta, tolerance, bits)
            if data is not None:
                seconds = time.perf_counter() - start
                data["seconds"] = seconds
                return data, ExactReport(True, [], seconds, [f"rounded to 2^-{bits} and projected (facial reduction: "
                                                             f"{tolerance})"])
            failures.append(f"grid 2^-{bits}, facial reduction {tolerance}: {why}")
    from .kernel_facial import faces, project_on_face

    for face in faces(prog, np.asarray(z_float, dtype=float)):  # non-coordinate kernels, then rational closures
        for bits in GRID_BITS:
            data, why = project_on_face(prog, np.asarray(z_float, dtype=float), theta, bits, face)
            if data is not None:
                seconds = time.perf_counter() - start
                data["seconds"] = seconds
                projected = data.pop("_z")
                return data, ExactReport(True, [], seconds, [f"rounded to 2^-{bits} and projected with Q v = 0 on "
                                                             f"{face.how} (facial reduction)"], projected)
            failures.append(f"grid 2^-{bits}, Q v = 0 on {face.how}: {why}")
    return None, ExactReport(False, failures, time.perf_counter() - start)


def _round_and_project(prog, z_float, theta, tolerance, bits):
    """One attempt: (exact section, "") or (None, why). Long because: it is the five steps of the module
    docstring on one shared state (z and the identity rows), which splitting would only pass around."""
    kinds = prog.kinds
    z = [round_rational(v, bits) for v in z_float[: kinds.size]]
    th = [Fraction(1)] + [Fraction(float(t)) for t in theta]
    fixed, notes = _zero_rows(prog, z_float, tolerance)
    for k in fixed:
        z[k] = Fraction(0)
    rows = []  # (identity name, exponent row, constant, {var: coefficient})
    for ident in prog._identities:
        constant, linear = _rows_of(ident.expr, z, th)
        for r in range(len(constant)):
            rows.append((ident.name, ident.expr.exponents[r], constant[r], linear[r]))
    appearances: dict[int, int] = {}
    for *_, lin in rows:
        for k in lin:
            appearances[k] = appearances.get(k, 0) + 1
    absorbing = {k for k in appearances if kinds[k] == KIND_GRAM_ABS and appearances[k] == 1 and k not in fixed}
    movable = {KIND_FREE, KIND_GRAM_MULT, KIND_SCALAR, KIND_NONNEG}

    def residual(constant, lin):
        return constant + sum((a * z[k] for k, a in lin.items()), Fraction(0))

    uncovered = [(name, e, c, lin) for name, e, c, lin in rows if not (set(lin) & absorbing)]
    system, rhs = [], []
    for name, e, c, lin in uncovered:
        moving = {k: a for k, a in lin.items() if kinds[k] in movable and k not in fixed}
        r = residual(c, lin)
        if not moving:
            if r != 0:
                return None, (f"identity {name}: the monomial {list(map(int, e))} has the exact residual {float(r):.3g} "
                              "and no decision value can absorb it")
            continue
        system.append(moving)
        rhs.append(-r)
    if system and any(rhs):
        dz = _solve_least_norm(system, rhs)
        if dz is None:
            return None, "the uncovered monomials' identities are inconsistent in exact arithmetic"
        for k, d in dz.items():
            z[k] += d
    diagonal = _diagonal_entries(prog)
    for name, e, c, lin in rows:
        own = {k: a for k, a in lin.items() if k in absorbing}
        if not own:
            continue
        r = residual(c, lin)
        if r:
            # all of the residual on one entry, a diagonal one when there is one (as the float test does):
            # its coefficient is 1 or 2, so dyadic data keep dyadic (cheap) denominators
            k = next((k for k in own if k in diagonal), next(iter(own)))
            z[k] -= r / own[k]
    for name, e, c, lin in rows:
        if residual(c, lin) != 0:
            return None, f"identity {name}: the monomial {list(map(int, e))} does not hold after projection"
    for k in np.flatnonzero(kinds == KIND_NONNEG).tolist():
        if z[k] < 0:
            return None, f"the nonnegative scalar z{k} is {float(z[k]):.3g} < 0 after projection"
    grams = []
    for block in prog._blocks:
        q = _block_matrix(block, z)
        lam = _clearly_negative(q)
        if lam is not None:  # the exact LDL' would only confirm it, at the cost of seconds on a large block
            return None, f"Gram {block.name}: not PSD after rounding (float lambda_min {lam:.3g})"
        ok, why = psd_by_ldl(q)
        if not ok:
            return None, f"Gram {block.name}: not PSD in exact arithmetic ({why})"
        grams.append({"name": block.name, "basis": block.basis.tolist(),
                      "gram": [[fraction_text(v) for v in row] for row in q]})
    return _section(prog, z, th, grams, notes, bits), ""


def _clearly_negative(q: list[list[Fraction]]) -> float | None:
    """The float smallest eigenvalue of the rational matrix ``q`` when it is negative beyond the
    eigen-solver's and the conversion's error (10 n u ||Q||_F, the bound the float sound test uses),
    else None. Only the search for a rounding uses it: the exact check always runs the exact test."""
    n = len(q)
    if n < 2:
        return None
    f = np.array([[float(v) for v in row] for row in q])
    lam = float(np.linalg.eigvalsh(f)[0])
    return lam if lam < -10 * n * 2.0**-53 * float(np.linalg.norm(f)) else None


def _diagonal_entries(prog) -> set[int]:
    """Decision indices of the Gram matrices' diagonal entries."""
    indices = set()
    for block in prog._blocks:
        n, k = block.size, block.offset
        for i in range(n):
            indices.add(k)
            k += n - i
    return indices



def exact_objective(prog, section: dict[str, Any]) -> Fraction | None:
    """The objective at the exact certificate's values (its scalars and parameters), or None when the
    program has no objective or the objective reads a decision value that is not a named scalar.
    A bound read off a float solution can exceed what the exact certificate proves (a maximised
    gamma of 2e-10 where the exact gamma is <= 0): this is the bound to report."""
    if prog._objective is None:
        return None
    th = [Fraction(1)] + [fraction(section["parameters"][n]) for n in prog._param_names]
    values = {i: fraction(section["scalars"][name]) for i, name in prog._scalar_names.items()}
    constant, linear = _rows_of(prog._objective, [], th)
    if any(k not in values for lin in linear for k in lin):
        return None
    return sum(constant, Fraction(0)) + sum((a * values[k] for lin in linear for k, a in lin.items()), Fraction(0))

# ----------------------------------------------------------------------------------------
# the exact check (from the data alone)


def verify_exact(data: dict[str, Any], rebuilt: dict[str, RationalPolynomial] | None = None) -> ExactReport:
    """Re-check a certificate's ``"exact"`` section in rational arithmetic.

    For each "sos" identity p - sum_i s_i g_i - sum_j l_j e_j = sum_b m_b' Q_b m_b must hold exactly,
    with s_i, Q_b the exact Gram matrices (each PSD by an exact LDL'), l_j the exact free multipliers
    and g_i, e_j the identity's data read exactly. ``rebuilt`` may give p for some identities as the
    caller re-derived it exactly from its own data; then the difference to the stored exact p (the
    float rounding of the program's products, ~1e-16 relative) is absorbed exactly into the absorbing
    Gram entries of each monomial, and the corrected Gram must still pass the exact LDL'. "equal"
    identities must hold exactly; inequalities must be >= 0 exactly.
    """
    start = time.perf_counter()
    failures: list[str] = []
    checked: list[str] = []
    exact = data.get("exact")
    if not isinstance(exact, dict) or exact.get("format") != EXACT_FORMAT:
        return ExactReport(False, ["the certificate has no exact section"], 0.0)
    try:
        _verify_exact(data, exact, rebuilt or {}, failures, checked)
    except (KeyError, TypeError, ValueError, IndexError, CertifyError) as error:
        failures.append(f"the exact section is malformed ({type(error).__name__}: {error})")
    return ExactReport(not failures, failures, time.perf_counter() - start, checked)


def _verify_exact(data, exact, rebuilt, failures, checked) -> None:
    nvars = len(data["variables"])
    grams = {g["name"]: g for g in exact["grams"]}
    for g in exact["grams"]:
        ok, why = psd_by_ldl([[fraction(v) for v in row] for row in g["gram"]])
        if not ok:
            failures.append(f"Gram {g['name']}: not PSD ({why})")
    float_grams = {g["name"]: g for g in data["grams"]}
    for g in exact["grams"]:
        rows = {tuple(map(int, row)): i for i, row in enumerate(g["basis"])}
        copy = float_grams.get(g["name"])
        if copy is None or not all(tuple(map(int, row)) in rows for row in copy["basis"]):
            failures.append(f"Gram {g['name']}: its exact basis does not contain the stored basis")
            continue
        _same_gram(copy, g, rows, failures)
    stored = {i["name"]: i for i in exact["identities"]}
    for identity in data["identities"]:
        name = identity["name"]
        own = stored.get(name)
        if own is None or own["kind"] != identity["kind"]:
            failures.append(f"identity {name}: no exact data")
            continue
        if identity["kind"] == "equal":
            lhs, rhs = RationalPolynomial.from_dict(own["lhs"], nvars), RationalPolynomial.from_dict(own["rhs"], nvars)
            if not (lhs - rhs).is_zero():
                failures.append(f"identity {name}: lhs != rhs exactly")
            for side, exact_side in (("lhs", lhs), ("rhs", rhs)):
                _same_copy(identity[side], exact_side, nvars, f"identity {name}: {side}", failures)
            checked.append(name)
            continue
        p = RationalPolynomial.from_dict(own["p"], nvars)
        _same_copy(identity["p"], p, nvars, f"identity {name}: p", failures)
        rest = RationalPolynomial(nvars)
        for term in identity["ineq_terms"]:
            g = RationalPolynomial.from_dict(term["g"], nvars)
            for block in term["grams"]:
                rest = rest + RationalPolynomial.from_gram(grams[block]["basis"], grams[block]["gram"]) * g
        if len(own["l"]) != len(identity["eq_terms"]):
            failures.append(f"identity {name}: {len(own['l'])} exact equality multipliers for "
                            f"{len(identity['eq_terms'])} equalities")
            continue
        for term, l_exact in zip(identity["eq_terms"], own["l"]):
            rest = rest + RationalPolynomial.from_dict(l_exact, nvars) * RationalPolynomial.from_dict(term["e"], nvars)
        absorbing = [grams[b] for b in identity["grams"]]
        square = RationalPolynomial.sum((RationalPolynomial.from_gram(g["basis"], g["gram"]) for g in absorbing), nvars)
        gap = p - rest - square
        if not gap.is_zero():
            failures.append(f"identity {name}: p - sum s_i g_i - sum l_j e_j - m'Qm has {len(gap.terms)} nonzero "
                            f"coefficient(s) in exact arithmetic")
            continue
        if name in rebuilt:
            why = _absorb(rebuilt[name] - p, absorbing)
            if why:
                failures.append(f"identity {name} (p rebuilt from the caller's data): {why}")
                continue
        checked.append(name)
    for item in exact["inequalities"]:
        if fraction(item["value"]) < 0:
            failures.append(f"inequality {item['name']}: {item['value']} < 0")
    floats = data.get("scalars", {})
    for name, value in exact.get("scalars", {}).items():
        x = float(floats.get(name, float("nan")))
        if not abs(float(fraction(value)) - x) <= 1e-6 * max(1.0, abs(x)):
            failures.append(f"scalar {name}: the exact value {value} is not the stored {x:.6g}")
    for name, value in exact.get("parameters", {}).items():
        if fraction(value) != fraction(data.get("parameters", {}).get(name, float("nan"))):
            failures.append(f"parameter {name}: the exact value {value} is not the stored one")


def _same_gram(copy: dict, exact: dict, rows: dict, failures: list[str]) -> None:
    """The file's float Gram matrix must be the exact one up to the projection's change (1e-6 relative)."""
    index = [rows[tuple(map(int, row))] for row in copy["basis"]]
    q = [[float(fraction(v)) for v in row] for row in exact["gram"]]
    scale = max([1.0] + [abs(v) for row in q for v in row])
    for a, i in enumerate(index):
        for b, j in enumerate(index):
            if not abs(float(copy["gram"][a][b]) - q[i][j]) <= 1e-6 * scale:
                failures.append(f"Gram {exact['name']}: the stored float copy differs from the exact matrix at "
                                f"({a}, {b})")
                return


def _same_copy(stored: dict, exact: RationalPolynomial, nvars: int, label: str, failures: list[str]) -> None:
    """The file's float copy of an exact polynomial must be that polynomial up to rounding (1e-9 relative):
    an edited copy is a claim the proof does not support."""
    gap = RationalPolynomial.from_dict(stored, nvars) - exact
    scale = max([1.0] + [abs(float(c)) for c in exact.terms.values()])
    worst = max((abs(float(c)) for c in gap.terms.values()), default=0.0)
    if worst > 1e-9 * scale:
        failures.append(f"{label}: the stored float copy differs from the exact polynomial by {worst:.3g}")


def _absorb(difference: RationalPolynomial, absorbing: list[dict]) -> str:
    """Add the exact difference to the absorbing Grams (least norm, per monomial) and re-run the LDL'."""
    if difference.is_zero():
        return ""
    matrices = [[[fraction(v) for v in row] for row in g["gram"]] for g in absorbing]
    slots: dict[tuple[int, ...], list[tuple[int, int, int]]] = {}
    for b, g in enumerate(absorbing):
        basis = [tuple(int(e) for e in m) for m in g["basis"]]
        for i, mi in enumerate(basis):
            for j, mj in enumerate(basis):
                if any(matrices[b][i][i] == 0 or matrices[b][j][j] == 0 for _ in (0,)):
                    continue  # a zero row stays zero (facial reduction)
                slots.setdefault(tuple(x + y for x, y in zip(mi, mj)), []).append((b, i, j))
    for monomial, value in difference.terms.items():
        pairs = slots.get(monomial)
        if not pairs:
            return f"the monomial {list(monomial)} differs by {float(value):.3g} and no Gram entry can absorb it"
        share = value / len(pairs)
        for b, i, j in pairs:
            matrices[b][i][j] += share
    for g, q in zip(absorbing, matrices):
        ok, why = psd_by_ldl(q)
        if not ok:
            return f"Gram {g['name']} after absorbing the difference: not PSD ({why})"
    return ""


def rational_of(poly) -> RationalPolynomial:
    """A numeric :class:`~certify.sos.polynomial.Polynomial` as the exact rational polynomial its floats are."""
    poly = poly.numeric() if hasattr(poly, "numeric") else poly
    terms: dict[tuple[int, ...], Fraction] = {}
    for exps, c in zip(poly.exponents.tolist(), poly.coefficients.tolist()):
        key = tuple(int(e) for e in exps)
        terms[key] = terms.get(key, Fraction(0)) + Fraction(c)
    return RationalPolynomial(poly.exponents.shape[1], terms)


def check_certificate(data: dict[str, Any], rebuilt: dict[str, Any] | None = None) -> tuple[bool, str, str]:
    """The one check of a stored SOS certificate: (passed, how, detail).

    With an ``"exact"`` section, :func:`verify_exact` decides (``rebuilt``: the caller's own numeric
    polynomials p per identity, read exactly and absorbed exactly); the float sound test is then only
    reported. Without one (an older certificate), the float sound test decides.
    """
    from .verify import verify

    if isinstance(data.get("exact"), dict):
        report = verify_exact(data, {k: v if isinstance(v, RationalPolynomial) else rational_of(v)
                                     for k, v in (rebuilt or {}).items()})
        float_test = verify(data)
        detail = ("; ".join(report.failures) if report.failures else
                  f"{len(report.checked)} identities exact, Gram matrices PSD by exact LDL' ({report.seconds * 1e3:.0f} ms)")
        detail += f"; float sound test {'passed' if float_test.passed else 'failed (not needed)'}"
        return report.passed, "exact rational arithmetic", detail
    outcome = verify(data)
    return outcome.passed, "sound float test", "; ".join(outcome.failures) if outcome.failures else outcome.criterion


MARGINS = (1e-7, 1e-5)
"""Gram margins of the re-solve when a solution on the boundary of the cone has no exact certificate."""


def solve_exact(prog, margins: tuple[float, ...] = MARGINS, **solve_options):
    """Solve ``prog`` and return a result with an exact certificate when one is found.

    First the plain solve (its exact rounding, with facial reduction, is tried by
    ``certificate_data``/the rescue); when that gives no exact certificate, the program is re-solved
    with every absorbing Gram matrix required to be >= margin * I (Q - margin I in the cone), which
    moves a boundary solution strictly inside the cone where rounding keeps it PSD. The margins of the
    program are restored afterwards; the returned result's ``message`` says which margin was used.
    A margin can make a feasible program infeasible (a polynomial exactly on the boundary): then,
    unless the caller chose a solver, the other installed solvers are tried in turn (their rounding
    likewise): a program with no strictly feasible point can stop one interior-point method at an
    inaccurate solution and not another (Clarabel and CVXOPT on (x^3 - 2 x y^2 + y^3)^2 + 1, whose
    unique Gram SCS and SDPA reach). Else the plain result is returned.
    """
    import dataclasses

    result = prog.solve(**solve_options)
    if result.feasible and result.exact_certificate() is not None:
        return result
    original = list(prog._blocks)
    try:
        for margin in margins:
            prog._blocks = [dataclasses.replace(b, margin=max(b.margin, margin)) if b.role == "absorbing" else b
                            for b in original]
            prog._version += 1
            retry = prog.solve(**solve_options)
            if retry.feasible and retry.exact_certificate() is not None:
                return retry.with_message(f"{retry.message}; exact after a re-solve with Gram margin {margin:g}")
    finally:
        prog._blocks = original
        prog._version += 1
    if solve_options.get("solver", "auto") != "auto":
        return result
    from .lowering import available_solvers

    first = result.solver_choice.solver if result.solver_choice is not None else ""
    for solver in (s for s in available_solvers() if s != first):
        retry = prog.solve(**{**solve_options, "solver": solver})
        if retry.feasible and retry.exact_certificate() is not None:
            return retry.with_message(f"{retry.message}; exact from {solver} after {first or 'the first solve'}: "
                                      f"{result.message}")
    return result
