"""Outcome of an SOS solve: status, timings, numeric values, verification, certificate data.

After an "optimal" solver status the numeric solution is post-processed (Löfberg 2009):
multiplier Gram matrices with lambda_min below a tiny floor are lifted to it (eigenvalue
clipping), then the decision vector is projected in least squares onto the stacked coefficient
identities A z + b = 0 moving only absorbing-Gram entries and free-polynomial coefficients.
The certificate is built from the projected values and re-checked by :func:`verify`; the result
is "feasible" only if that check passes.
"""

from __future__ import annotations

import dataclasses
import json
import re
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from certify.errors import CertifyError

from .basis import triu
from .outcome import PROVED_SOLVERS
from .polynomial import Polynomial
from .verify import CERTIFICATE_FORMAT, VerificationReport, verify

__all__ = ["SOSResult", "make_result"]

FEASIBLE, INFEASIBLE, UNKNOWN = "feasible", "infeasible", "unknown"


@dataclass(frozen=True, eq=False)
class SOSResult:
    """Result of ``SOSProgram.solve``.

    status: "feasible" (solver optimal AND verification passed), "infeasible" (solver proved the
    program, with its bases and margins, infeasible), or "unknown" (anything else; never feasible).
    solve_time: the solver's own time (s); build_time: assembly + cvxpy compilation of this call (s).
    solver_choice: which solver ran and why (:class:`certify.sos.portfolio.SolverChoice`);
    solver_log: the solver's captured console output (never printed).
    """

    status: str
    solver_status: str
    message: str
    objective: float | None
    solve_time: float
    build_time: float
    verification: VerificationReport | None
    margin: float
    timings: dict[str, float] = field(default_factory=dict)
    solver_choice: Any = None
    solver_log: str = field(default="", repr=False)
    _z: np.ndarray | None = field(default=None, repr=False)
    _theta: np.ndarray | None = field(default=None, repr=False)
    _certificate: dict[str, Any] | None = field(default=None, repr=False)
    _program: Any = field(default=None, repr=False)
    _exact: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def feasible(self) -> bool:
        return self.status == FEASIBLE

    def _require_values(self) -> None:
        if self._z is None:
            raise CertifyError(f"no numeric solution: status {self.status} ({self.solver_status}): {self.message}")

    def value(self, x):
        """Numeric value: Polynomial -> numeric Polynomial (degree 0 -> float); GramHandle -> list of
        Gram matrices; GramBlock -> matrix (N, N)."""
        from .handles import GramBlock, GramHandle

        self._require_values()
        if isinstance(x, GramHandle):
            return self.gram(x)
        if isinstance(x, GramBlock):
            return x.matrix(self._z)
        if isinstance(x, (int, float, np.number)):
            return float(x)
        if not isinstance(x, Polynomial):
            raise CertifyError(f"cannot take the value of {type(x).__name__}")
        num = x.numeric(self._z, self._theta)
        if x.degree == 0:
            return float(num.coefficients.sum()) if num.nterms else 0.0
        return num

    def gram(self, handle) -> list[np.ndarray]:
        """Numeric Gram matrices (each (N_b, N_b)) of a GramHandle."""
        self._require_values()
        return [b.matrix(self._z) for b in handle.blocks]

    def certificate_data(self, exact: bool = True) -> dict[str, Any]:
        """Plain JSON-ready certificate (bases, Gram matrices, multipliers, identities); see :func:`verify`.

        With ``exact`` (the default) a feasible result's data carry the ``"exact"`` section of
        :meth:`exact_certificate` when the rational rounding succeeds (see :func:`verify_exact`).
        """
        if self._certificate is None:
            raise CertifyError(f"no certificate: status {self.status} ({self.solver_status}): {self.message}")
        if exact and self.feasible:
            self.exact_certificate()
        data = json.loads(json.dumps(self._certificate, default=_plain))
        if self._exact.get("section") is not None:
            data["exact"] = json.loads(json.dumps(self._exact["section"]))
        return data

    def exact_certificate(self) -> dict[str, Any] | None:
        """The exact rational certificate (:mod:`certify.sos.exact`: rounding, projection, exact LDL'),
        computed once; None when the rounding did not give PSD rational Gram matrices (``exact_report``
        says why)."""
        self._require_values()
        if "report" not in self._exact:
            from .exact import exact_certificate

            section, report = exact_certificate(self._program, self._z, self._theta)
            self._exact.update(section=section, report=report)
        return self._exact["section"]

    @property
    def exact_report(self):
        """The :class:`certify.sos.exact.ExactReport` of :meth:`exact_certificate` (None before it ran)."""
        return self._exact.get("report")

    def with_message(self, message: str, **timings: float) -> "SOSResult":
        """A copy with another message (and extra timing entries)."""
        return dataclasses.replace(self, message=message, timings={**self.timings, **timings})

    def to_json(self) -> dict[str, Any]:
        return {
            "status": self.status,
            "solver_status": self.solver_status,
            "message": self.message,
            "objective": self.objective,
            "solve_time": self.solve_time,
            "build_time": self.build_time,
            "margin": self.margin,
            "timings": dict(self.timings),
            "verification": None if self.verification is None else self.verification.to_json(),
            "solver_choice": None if self.solver_choice is None else self.solver_choice.to_json(),
        }


def _objective_value(prog, z, theta) -> float | None:
    """The objective (degree 0, affine in z, data affine in theta) at z, theta: sum_k c_k z[v_k] theta[p_k]."""
    obj = prog._objective
    if obj is None:
        return None
    z1 = np.concatenate([[1.0], np.asarray(z, dtype=float)])
    th1 = np.concatenate([[1.0], np.asarray(theta, dtype=float)])
    return float(np.sum(obj._c * z1[obj._v] * th1[obj._p]))


def make_result(prog, outcome, theta: np.ndarray, wall: float, choice=None) -> SOSResult:
    """Interpret a SolverOutcome: map statuses, post-process, verify."""
    import time

    t0 = time.perf_counter()
    comp = prog._compiled
    first = comp.solves == 1
    build = (outcome.assemble_time if first else 0.0) + outcome.compile_time
    timings = {
        "assemble": outcome.assemble_time if first else 0.0,
        "compile": outcome.compile_time,
        "solver": outcome.solver_time,
        "solver_call": outcome.extra.get("solver_call_time", outcome.solver_time),
    }
    margin = max([prog.margin] + [b.margin for b in prog._blocks])
    st, raw = outcome.cvx_status, outcome.solver_status
    log = outcome.extra.get("log", "")
    common = dict(solver_status=raw, solve_time=outcome.solver_time, build_time=build, margin=margin, _program=prog,
                  _theta=theta, solver_choice=choice, solver_log=log)

    def finish(status, message, objective=None, verification=None, z=None, cert=None):
        timings["postprocess"] = time.perf_counter() - t0
        timings["total"] = wall + timings["postprocess"]
        return SOSResult(status, message=message, objective=objective, verification=verification, timings=timings, _z=z, _certificate=cert, **common)

    if st == "optimal" and outcome.z is not None:
        z, cert, report = _best_candidate(prog, comp, outcome.z, theta)
        obj = cert["objective"]  # _objective_value at this z, theta (the certificate was written there)
        if report.passed:
            return finish(FEASIBLE, f"solved and verified ({report.level})", obj, report, z, cert)
        rescued = None
        if report.level == "sound":  # the exact rounding of the chosen candidate, then of the raw solution
            rescued = _exact_rescue(prog, z, theta, report)
            if rescued is None:  # post-processing can spoil a good solution (issue 17): start from the raw one
                raw, kept = _on_face(comp, outcome.z)[: prog.kinds.size].copy(), prog._kept_basis
                prog._kept_basis = dict(comp.reduction.kept)
                raw_cert = certificate(prog, raw, theta)
                rescued = _exact_rescue(prog, raw, theta, verify(raw_cert, level=prog.verification_level))
                if rescued is not None:
                    z, cert, obj = raw, raw_cert, raw_cert["objective"]
                else:
                    prog._kept_basis = kept
        if rescued is not None:
            if rescued[2].z is not None:  # a kernel projection moved the solution onto its face: keep the float copy
                z = np.asarray(rescued[2].z, dtype=float)  # of the exact certificate (certify.sos.exact)
                cert = certificate(prog, z, theta)
            obj = _exact_objective(prog, rescued[0], obj)
            result = finish(FEASIBLE, "solved and verified (exact: the float test failed, the rounded rational "
                                      "certificate passed)", obj, rescued[1], z, cert)
            result._exact.update(section=rescued[0], report=rescued[2])
            return result
        msg = "solver reported optimal but the certificate failed verification: " + "; ".join(report.failures[:3])
        if report.notes:
            msg += ". " + report.notes[-1]
        return finish(UNKNOWN, msg, obj, report, z, cert)
    if st == "infeasible":
        msg = "solver proved infeasibility"
        if margin > 0:
            msg += f" of the program with Gram margin {margin:g} (Q - margin*I in the cone); a smaller margin may be feasible"
        return finish(INFEASIBLE, msg)
    if st == "user_limit":
        if "time" in raw.lower():
            msg = f"time limit of {outcome.time_limit:g} s reached"
        else:
            msg = f"solver stopped at its iteration limit ({raw})"
        return finish(UNKNOWN, msg)
    messages = {
        "optimal_inaccurate": "solver stopped at an inaccurate solution",
        "infeasible_inaccurate": "solver found the program almost infeasible (inaccurate)",
        "unbounded": "objective unbounded (dual infeasible): add bounds on the objective variables",
        "unbounded_inaccurate": "objective probably unbounded (inaccurate)",
        "solver_error": "solver failed with a numerical error",
    }
    msg = messages.get(st, f"solver status {st}")
    if outcome.error:
        msg += f": {outcome.error}"
    if log and st == "solver_error":
        msg += " [solver output: " + solver_log_summary(log) + "]"
    return finish(UNKNOWN, msg)


def _exact_objective(prog, section, fallback: float | None) -> float | None:
    """The objective the exact certificate proves (:func:`certify.sos.exact.exact_objective`), else ``fallback``."""
    from .exact import exact_objective

    value = exact_objective(prog, section)
    return fallback if value is None else float(value)


def _exact_rescue(prog, z: np.ndarray, theta: np.ndarray, report):
    """(exact section, report marked exact, exact report) when rational rounding proves what the float
    sound test could not (a boundary-of-cone Gram, a solver's 1e-24 noise on a monomial no Gram entry
    can absorb); None otherwise. The exact LDL' is a proof, so the result may be called feasible."""
    from .exact import exact_certificate

    section, exact_report = exact_certificate(prog, z, theta)
    if section is None:
        return None
    marked = dataclasses.replace(report, passed=True, level="exact",
                                 notes=(*report.notes, "float sound test failed: " + "; ".join(report.failures[:2]),
                                        "exact rational certificate passed (rounding, projection, exact LDL')"))
    return section, marked, exact_report


def solver_log_summary(log: str, limit: int = 240) -> str:
    """The informative lines of a captured solver log, on one line: a Rust panic's message, not its backtrace.

    With RUST_BACKTRACE set, a panic prints "thread ... panicked at FILE:", the message, then stack frames
    ("  12: clarabel::..." and "at /path/file.rs:1:2") and a "note:" line; only the first two are kept.
    """
    lines = [line.strip() for line in log.strip().splitlines() if line.strip()]
    panic = next((i for i, line in enumerate(lines) if "panicked at" in line), None)
    if panic is not None:
        kept = lines[panic:panic + 2]
    else:
        frame = re.compile(r"^(\d+:|at |stack backtrace:|note: )")
        kept = [line for line in lines if not frame.match(line)][-3:]
    text = " | ".join(kept)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _best_candidate(prog, comp, z_raw: np.ndarray, theta: np.ndarray):
    """(z, certificate, report) of the first candidate that passes verification, else the least bad.

    Soundness comes from verify(); post-processing is heuristic and can make a good solution worse
    (a ROA program's raw residual 3e-9 / lambda_min -9e-9 once became 1.1e-4 / -3e-4: zeroing the
    rows of a multiplier Gram's ~0 diagonal moves its off-diagonal mass), so the solver's raw numbers
    come first when they pass the sound test, and the least bad candidate is kept when none passes
    (never worse than the raw one). Candidates after the raw numbers, in order: full post-processing
    with a strict and a more aggressive zero-row threshold, the projection onto the identities alone.
    """
    # The solver's own numbers first: when they already pass the sound test (an interior solution with
    # a margin, the common case) post-processing can only cost time (2-4 projections) and change them.
    z_raw = _on_face(comp, z_raw)
    z = z_raw[: prog.kinds.size].copy()
    prog._kept_basis = dict(comp.reduction.kept)
    cert = certificate(prog, z, theta)
    report = verify(cert, level=prog.verification_level)
    if report.sound_passed:
        return z, cert, report
    if (report.passed and prog.verification_level == "numerical" and report.max_residual <= RAW_RESIDUAL
            and comp.solver not in PROVED_SOLVERS):
        # The level asked for is met by the solver's own numbers, identities to RAW_RESIDUAL: what is left
        # is the Gram eigenvalues of a boundary optimum, which a projection onto the identities does not
        # lift. Post-processing would cost 2-4 projections, certificates and verifications (most of a
        # small program's time) for a candidate that passes the same test. Not for the solvers whose
        # solution the portfolio must still prove (PROVED_SOLVERS): their exact rounding starts from this
        # candidate, and it succeeded from post-processed SCS numbers where it failed from the raw ones.
        return z, cert, report
    best = raw = (_badness(report), z, {}, cert, report)
    for kind in (1e-10, 1e-7, "projected"):
        if kind == "projected":
            z, keep = _project_identities(prog, comp, z_raw, theta), {}
        else:
            z = _postprocess(prog, comp, z_raw, theta, kind)
            keep = prog._kept_basis
        prog._kept_basis = keep
        cert = certificate(prog, z, theta)
        report = verify(cert, level=prog.verification_level)
        if report.passed:
            return z, cert, report
        bad = _badness(report)
        if best is None or bad < best[0]:
            best = (bad, z, keep, cert, report)
    _, z, keep, cert, report = raw if raw[4].passed else best  # raw passing the numerical level: as before
    prog._kept_basis = keep
    return z, cert, report


RAW_RESIDUAL = 1e-9
"""Largest identity residual of a raw solution that skips post-processing under verification="numerical"."""


def _on_face(comp, z: np.ndarray) -> np.ndarray:
    """z with the entries facial reduction fixed at 0 (certify.sos.facial) exactly 0, not the solver's ~1e-12."""
    fixed = comp.reduction.fixed
    if fixed.size == 0:
        return z
    z = z.copy()
    z[fixed] = 0.0
    return z


def _badness(report) -> float:
    """How far a failed certificate is from passing: the worst identity residual or negative eigenvalue."""
    eig = min(report.gram_min_eigenvalues.values(), default=0.0)
    return max(report.max_residual, -eig, 0.0)


def _identity_system(prog, comp, theta):
    a, b = comp.form.identity_system(theta)
    if a.shape[1] != prog.kinds.size:
        a = a[:, : prog.kinds.size]
    if _dense_projection(a.shape):
        a = a.toarray()  # small system: every projection below is dense
    return a, b


def _project_identities(prog, comp, z: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """z projected onto the identities, moving Gram and free entries (multipliers 100x less); nothing else."""
    z = z[: prog.kinds.size].copy()
    a, b = _identity_system(prog, comp, theta)
    if a.shape[0] == 0:
        return z
    return _project(a, b, z, _identity_weights(prog.kinds))


def _identity_weights(kinds: np.ndarray) -> np.ndarray:
    """Projection weights: Gram and free entries move freely, multiplier Grams 100x less, nothing else."""
    from .handles import KIND_FREE, KIND_GRAM_ABS, KIND_GRAM_MULT

    weights = np.zeros(kinds.size)
    weights[(kinds == KIND_FREE) | (kinds == KIND_GRAM_ABS)] = 1.0
    weights[kinds == KIND_GRAM_MULT] = 1e-2
    return weights


def _postprocess(prog, comp, z: np.ndarray, theta: np.ndarray, drop_tol: float = 1e-10) -> np.ndarray:
    """Project onto the identities, drop zero Gram rows, clip multipliers, re-project.

    Sets ``prog._kept_basis`` (block index -> boolean mask of kept basis rows).
    """
    from .handles import KIND_FREE, KIND_GRAM_MULT, KIND_NONNEG

    z = z.copy()
    prog._kept_basis = {}
    kinds = prog.kinds
    if z.size > kinds.size:
        z = z[: kinds.size]
    a, b = _identity_system(prog, comp, theta)
    if a.shape[0] == 0:
        return z
    # 1. all Gram and free entries may move (multipliers 100x less).
    weights = _identity_weights(kinds)
    z = _project(a, b, z, weights)
    projected = z.copy()
    weights[kinds == KIND_GRAM_MULT] = 0.0
    keep: dict[int, np.ndarray] = {}
    for block in prog._blocks:
        if block.size == 0:
            continue
        q = block.matrix(z)
        i, j = triu(block.size)
        # 2. Structural Newton bases can exceed the numeric support: a basis monomial whose Gram
        # diagonal is (numerically) zero has a zero row in every PSD Gram; make it exactly zero.
        d = np.diag(q)
        drop = d <= drop_tol * max(1.0, float(np.abs(d).max()))
        if np.any(drop) and not np.all(drop):
            before = q.copy()
            q[drop, :] = 0.0
            q[:, drop] = 0.0
            weights[block.offset + np.flatnonzero(drop[i] | drop[j])] = 0.0
            keep[block.index] = ~drop
            if block.role == "multiplier":
                # A row with a ~0 diagonal can still carry off-diagonal entries up to
                # sqrt(Q_jj * |lambda_min|) (1e-4 for a Gram PSD up to 1e-8); zeroing them moves the
                # multiplier polynomial by that much, and a multiplier is fixed from here on, so the
                # identity could not absorb it. Put what they produced back on the kept entries.
                q = _keep_polynomial(block.basis, before, q, ~drop)
        # 3. Multipliers are fixed from now on: lift lambda_min to a tiny floor on the kept rows.
        if block.role == "multiplier":
            k = ~drop if (np.any(drop) and not np.all(drop)) else np.ones(block.size, dtype=bool)
            sub = q[np.ix_(k, k)]
            lam, vec = np.linalg.eigh(sub)
            floor = max(1e3 * sub.shape[0] * 2.0**-52 * max(1.0, float(np.abs(lam).max())), block.margin)
            if lam[0] < floor:
                q[np.ix_(k, k)] = (vec * np.maximum(lam, floor)) @ vec.T
        z[block.offset : block.offset + block.nentries] = q[i, j]
    # 4. Snap negligible free coefficients to exactly 0 (structurally absent terms).
    free = kinds == KIND_FREE
    if np.any(free):
        scale = max(1.0, float(np.abs(z[free]).max()))
        tiny = free & (np.abs(z) < 1e-12 * scale)
        z[tiny] = 0.0
        weights[tiny] = 0.0
    # 5. Nonnegative scalars a first-order solver left slightly negative (-1e-10) become exactly 0.
    below = (kinds == KIND_NONNEG) & (z < 0)
    z[below] = 0.0
    weights[below] = 0.0
    prog._kept_basis = keep
    if np.array_equal(z, projected):  # steps 2-4 changed nothing: z is already projected
        return z
    # 6. Final projection moving only absorbing-Gram and free entries.
    return _project(a, b, z, weights)


_DENSE_PROJECTION = 20_000_000
"""Largest rows^2 x columns (the flops of the dense normal equations A_J A_J') of a projection done densely.
Above it the sparse path: an identity system has about one entry per Gram column, so A_J A_J' is nearly
diagonal; the dense product cost the dense 84x84 program (455 x 3571) 0.4-2.7 s, the sparse path 2 ms
(the same z to the last bit). It was rows x columns <= 4e6, which admitted that program."""


def _dense_projection(shape: tuple[int, int]) -> bool:
    """True when a projection with a system of this shape is done densely (:data:`_DENSE_PROJECTION`)."""
    rows, cols = shape
    return rows * rows * cols <= _DENSE_PROJECTION


def _keep_polynomial(basis: np.ndarray, before: np.ndarray, q: np.ndarray, kept: np.ndarray) -> np.ndarray:
    """q with its kept x kept entries corrected (least norm) so that m'qm matches m'(before)m where it can."""
    from .basis import gram_pairs

    i, j, exps = gram_pairs(basis)
    factor = np.where(i == j, 1.0, 2.0)
    _, mono = np.unique(exps, axis=0, return_inverse=True)
    mono = mono.ravel()
    p = sp.csr_matrix((factor, (mono, np.arange(i.size))), shape=(int(mono.max()) + 1, i.size))
    target = p @ before[i, j]
    if np.abs(p @ q[i, j] - target).max(initial=0.0) == 0.0:  # zeroing removed nothing that mattered
        return q
    movable = (kept[i] & kept[j]).astype(float)
    if _dense_projection(p.shape):
        p = p.toarray()
    entries = _project(p, -target, q[i, j].copy(), movable)
    out = np.zeros_like(q)
    out[i, j] = entries
    out[j, i] = entries
    return out


def _project(a: np.ndarray | sp.csc_matrix, b: np.ndarray, z: np.ndarray, weights: np.ndarray, passes: int = 3) -> np.ndarray:
    """Weighted least-norm correction dz (dz_j = w_j y_j) with a (z + dz) + b = 0.

    Normal equations G = A_J A_J' (R x R; diagonal for a pure Gram identity) on the rows that
    have movable entries, a 1e-14 relative ridge for redundant rows, and a few refinement passes.
    ``a`` dense (small systems: dense LU, microseconds) or sparse (sparse LU). Keeps the best
    iterate (max residual), so it never makes z worse.
    """
    cols = np.flatnonzero(weights)
    best = z
    best_res = float(np.abs(a @ z + b).max(initial=0.0))
    if cols.size == 0 or best_res == 0.0:
        return z
    w = weights[cols]
    if isinstance(a, np.ndarray):
        aj = a[:, cols] * w
        diag = np.einsum("ij,ij->i", aj, aj)
        rows = np.flatnonzero(diag > 0)
        if rows.size == 0:
            return z
        ajr = aj[rows]
        g = ajr @ ajr.T
        g[np.diag_indices_from(g)] += 1e-14 * float(diag.max())
        try:
            factor = sla.lu_factor(g, check_finite=False)
        except (ValueError, np.linalg.LinAlgError):
            return z

        def solve(rhs):
            return sla.lu_solve(factor, rhs, check_finite=False)
    else:
        aj = sp.csr_matrix(a[:, cols] @ sp.diags(w))
        gram = sp.csc_matrix(aj @ aj.T)
        diag = gram.diagonal()
        rows = np.flatnonzero(diag > 0)
        if rows.size == 0:
            return z
        g = gram[rows][:, rows]
        ridge = 1e-14 * float(diag.max())
        ajr = aj[rows]
        try:
            # G is symmetric positive (semi)definite: a symmetric ordering keeps the factor sparse
            # (measured: 0.04 s against COLAMD's 0.8 s at 3,481 rows, 0.1 s against 13 s at 8,988)
            solve = spla.splu(sp.csc_matrix(g + ridge * sp.identity(rows.size)), permc_spec="MMD_AT_PLUS_A",
                              options={"SymmetricMode": True}).solve
        except RuntimeError:
            def solve(rhs):
                return spla.lsqr(g, rhs, atol=1e-16, btol=1e-16, iter_lim=10 * rows.size)[0]
    cur = z.copy()
    for _ in range(passes):
        r = a @ cur + b
        y = ajr.T @ solve(-r[rows])
        cur = cur.copy()
        cur[cols] += w * y
        res = float(np.abs(a @ cur + b).max(initial=0.0))
        if res < best_res:
            best, best_res = cur.copy(), res
        if res == 0.0:
            break
    return best


def _plain(value):
    """json.dumps fallback: numpy arrays become (nested) lists of Python numbers."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def certificate(prog, z: np.ndarray, theta: np.ndarray) -> dict[str, Any]:
    """Plain-number certificate of the program at decision values z (D,) and parameters theta (K,).

    Numbers are kept as float64 / int64 arrays here (verify reads them as they are);
    ``SOSResult.certificate_data()`` turns them into JSON lists.
    """

    def pd(p: Polynomial) -> dict[str, Any]:
        exponents, coefficients = p.numeric_terms(z, theta)
        return {"exponents": exponents, "coefficients": coefficients}

    keep = getattr(prog, "_kept_basis", {})
    grams = []
    for b in prog._blocks:
        basis, q = b.basis, b.matrix(z)
        k = keep.get(b.index)
        if k is not None:  # zero rows removed by post-processing
            basis, q = basis[k], q[k][:, k]
        grams.append({"name": b.name, "cone": b.cone, "role": b.role, "margin": b.margin, "basis": basis, "gram": q})
    identities = []
    for ident in prog._identities:
        if ident.kind == "equal":
            identities.append({"name": ident.name, "kind": "equal", "lhs": pd(ident.lhs), "rhs": pd(ident.rhs)})
            continue
        identities.append({
            "name": ident.name,
            "kind": "sos",
            "p": pd(ident.p),
            "ineq_terms": [{"g": pd(g), "grams": [b.name for b in h.blocks]} for g, h in ident.ineq_terms],
            "eq_terms": [{"e": pd(e), "l": pd(lj)} for e, lj in ident.eq_terms],
            "grams": [b.name for b in ident.absorbing.blocks],
        })
    kinds = prog.kinds
    inequalities = [{"name": prog._scalar_names.get(int(i), f"z{i}"), "value": float(z[i])} for i in np.flatnonzero(kinds == 1)]
    for name, expr in prog._ineqs:
        inequalities.append({"name": name, "value": float(expr.numeric(z, theta).coefficients.sum())})
    return {
        "format": CERTIFICATE_FORMAT,
        "variables": list(prog.variables),
        "margin": prog.margin,
        "parameters": {n: float(v) for n, v in zip(prog._param_names, theta)},
        "scalars": {name: float(z[i]) for i, name in prog._scalar_names.items()},
        "objective": _objective_value(prog, z, theta),
        "grams": grams,
        "identities": identities,
        "inequalities": inequalities,
    }
