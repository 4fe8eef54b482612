"""Solver back ends of an SOSProgram: Clarabel called directly, cvxpy, and the dispatch to CVXOPT / SCS.

All read the program's :class:`~certify.sos.conic.ConicForm`, assembled once per structure; what a
back end prepares from it (Clarabel's cone list, the cvxpy problem, SCS's row order, CVXOPT's cone
map) is cached on the compiled program, so switching solvers never re-assembles.

* ``backend="clarabel"`` (default for ``solver="clarabel"``): the conic data go straight to
  ``clarabel.DefaultSolver``. A re-solve after a parameter change forms
  ``A(theta) = A_0 + sum_k theta_k A_k`` on the shared sparsity pattern (one small matrix product)
  and calls the solver; there is no modelling layer in between.
* ``backend="cvxpy"`` (Clarabel or SCS): one cvxpy problem with few vectorised constraints (one
  equality, one inequality, one vectorised second-order cone, one PSD constraint per Gram block of
  size >= 3). Parameters theta_k are cvxpy Parameters entering as theta_k * (b_k - A_k x), which is
  DPP, so cvxpy caches the compiled problem and re-solves only re-apply parameter values.
* ``backend="cvxopt"`` / ``"scs"``: :mod:`certify.sos.backends` (moment form / Gram form).

Which solver runs is decided in :mod:`certify.sos.portfolio`. Every outcome carries a
cvxpy-style status string, which :func:`certify.sos.result.make_result` maps to feasible /
infeasible / unknown.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field
from typing import Any

import clarabel
import numpy as np
import scipy.sparse as sp

from certify.errors import CertifyError

from .backends import captured_output
from .outcome import SolverOutcome
from .conic import SQRT2, ConicForm, _svec_order, conic_form
from .facial import Reduction, reduce_form

__all__ = ["compile_program", "run_solver", "SolverOutcome", "BACKENDS", "SOLVERS", "IPM_SOLVERS"]

_CVXPY_SOLVERS = {"clarabel": "CLARABEL", "scs": "SCS"}  # cvxpy is imported only when its back end runs (~0.9 s)
SOLVERS = ("clarabel", "cvxopt", "scs", "sdpa")
BACKENDS = {"clarabel": ("clarabel", "cvxpy"), "cvxopt": ("cvxopt",), "scs": ("scs", "cvxpy"), "sdpa": ("sdpa",)}
"""Per solver, its back ends (the first is the default): the solver called directly on the conic
(or moment) form, or through a cvxpy problem."""
IPM_SOLVERS = ("clarabel", "cvxopt")  # interior point: their infeasibility certificates are trusted

# Clarabel's statuses in cvxpy's vocabulary (as cvxpy's own Clarabel interface maps them).
_CLARABEL_STATUS = {
    "Solved": "optimal",
    "PrimalInfeasible": "infeasible",
    "DualInfeasible": "unbounded",
    "AlmostSolved": "optimal_inaccurate",
    "AlmostPrimalInfeasible": "infeasible_inaccurate",
    "AlmostDualInfeasible": "unbounded_inaccurate",
    "MaxIterations": "user_limit",
    "MaxTime": "user_limit",
    "NumericalError": "solver_error",
    "InsufficientProgress": "solver_error",
}


@dataclass
class _Compiled:
    """The conic form of one program structure and what each back end prepared from it (lazily)."""

    version: int
    form: ConicForm
    assemble_time: float
    solver: str = ""  # of the last call
    backend: str = ""
    cache: dict[str, Any] = field(default_factory=dict)  # per back end: cones, cvxpy problem, permutations
    param_names: list[str] = field(default_factory=list)
    problem: Any = None  # the cvxpy back end's objects, once prepared
    x: Any = None  # cp.Variable
    params: list[Any] = field(default_factory=list)  # cp.Parameter
    compiled: bool = False
    solves: int = 0
    reduction: Reduction = field(default_factory=Reduction)  # Gram rows the identities force to zero (facial.py)
    warm_start: bool = False  # SCS starts from the last SCS solution of this structure (certify.sos.family)

    @property
    def eq_mats(self) -> list[tuple[sp.csr_matrix, np.ndarray]]:
        return self.form.eq_mats


def available_solvers() -> tuple[str, ...]:
    """The solvers installed here (SDPA is optional)."""
    from .sdpa import sdpa_available

    return tuple(s for s in SOLVERS if s != "sdpa" or sdpa_available())


def default_backend(solver: str) -> str:
    return BACKENDS[solver][0]


def check_solver(solver: str, backend: str | None) -> str:
    """The back end for ``solver`` (its default when None); CertifyError for unknown names."""
    if solver not in BACKENDS:
        raise CertifyError(f"unknown solver {solver!r}; use 'auto' or one of {sorted(BACKENDS)}")
    backend = backend or default_backend(solver)
    if backend not in BACKENDS[solver]:
        raise CertifyError(f"solver {solver!r} has no back end {backend!r}; use one of {list(BACKENDS[solver])}")
    if solver == "sdpa":
        from .sdpa import sdpa_available

        if not sdpa_available():
            raise CertifyError("solver 'sdpa' needs the optional package sdpa-python (pip install sdpa-python); "
                               "use solver='auto', 'clarabel', 'cvxopt' or 'scs'")
    return backend


def compile_program(prog, solver: str = "clarabel", backend: str | None = None, *,
                    face_margins: bool = False) -> _Compiled:
    """Assemble the conic form of ``prog`` and prepare the chosen back end (nothing solved yet).
    ``face_margins``: see :func:`certify.sos.facial.reduce_form`."""
    backend = check_solver(solver, backend)
    t0 = time.perf_counter()
    form, reduction = reduce_form(prog, conic_form(prog), face_margins=face_margins)
    comp = _Compiled(prog._version, form, time.perf_counter() - t0, param_names=list(prog._param_names),
                     reduction=reduction)
    t0 = time.perf_counter()
    _prepare(comp, solver, backend)
    comp.assemble_time += time.perf_counter() - t0
    return comp


def select(comp: _Compiled, solver: str, backend: str | None) -> None:
    """Make ``solver`` (with ``backend``, default its first) the one :func:`run_solver` calls."""
    _prepare(comp, solver, check_solver(solver, backend))


def _prepare(comp: _Compiled, solver: str, backend: str) -> None:
    comp.solver, comp.backend = solver, backend
    if backend == "clarabel" and "clarabel_cones" not in comp.cache:
        comp.cache["clarabel_cones"] = [_clarabel_cone(kind, size) for kind, size in comp.form.cones]
        comp.cache["p_zero"] = _CscLists([], [], [0] * (comp.form.nx + 1), (comp.form.nx, comp.form.nx))
    elif backend == "cvxpy" and "cvxpy" not in comp.cache:
        comp.cache["cvxpy"] = _cvxpy_problem(comp.form, comp.param_names)
    if backend == "cvxpy":
        comp.problem, comp.x, comp.params = comp.cache["cvxpy"]


def run_solver(comp: _Compiled, theta: np.ndarray, *, time_limit: float, verbose: bool, options: dict,
               solver: str | None = None, backend: str | None = None) -> SolverOutcome:
    """Apply the parameters theta and call ``solver`` (default: the selected one, see :func:`select`) once."""
    from .backends import run_cvxopt, run_scs

    solver = solver or comp.solver
    backend = check_solver(solver, backend or (comp.backend if solver == comp.solver else None))
    t0 = time.perf_counter()
    _prepare(comp, solver, backend)
    prep = time.perf_counter() - t0
    comp.solves += 1
    if backend == "clarabel":
        out = _run_clarabel(comp, theta, time_limit, verbose, options)
    elif backend == "cvxopt":
        out = run_cvxopt(comp, theta, time_limit, verbose, options)
    elif backend == "scs":
        out = run_scs(comp, theta, time_limit, verbose, options)
    elif backend == "sdpa":
        from .sdpa import run_sdpa

        out = run_sdpa(comp, theta, time_limit, verbose, options)
    else:
        out = _run_cvxpy(comp, theta, time_limit, verbose, options)
    out.compile_time += prep
    return out


# --------------------------------------------------------------------------- Clarabel, direct
def _clarabel_cone(kind: str, size: int):
    return {"zero": clarabel.ZeroConeT, "nonneg": clarabel.NonnegativeConeT, "soc": clarabel.SecondOrderConeT,
            "psd": clarabel.PSDTriangleConeT}[kind](size)


class _CscLists:
    """A CSC matrix as Clarabel's Python interface reads one: ``data``, ``indices``, ``indptr``, ``nnz``, ``shape``
    and ``has_canonical_format`` (sorted, duplicate-free indices per column) read as attributes, the arrays
    converted item by item. Python lists of floats and ints convert without the numpy scalar object per item
    that a scipy matrix's arrays make, and no scipy matrix (whose constructor checks its format) is built: the
    same float64 values and pattern, so the same solve (tests/sos/test_backends.py pins it against a scipy
    matrix). Only for patterns that are canonical: the conic form's (:func:`certify.sos.conic._pattern`, kept
    sorted by the facial restriction)."""

    __slots__ = ("data", "indices", "indptr", "nnz", "shape")
    has_canonical_format = True

    def __init__(self, data: list, indices: list, indptr: list, shape: tuple[int, int]):
        self.data, self.indices, self.indptr, self.nnz, self.shape = data, indices, indptr, len(data), shape


def _clarabel_matrix(form: ConicForm, theta) -> _CscLists:
    """A(theta) for Clarabel (see :class:`_CscLists`)."""
    return _CscLists(form.matrix_data(theta).tolist(), form.indices.tolist(), form.indptr.tolist(), (form.nrows, form.nx))


CLARABEL_SERIAL_BLOCK = 30
"""Largest PSD block for which Clarabel runs on one thread (``max_threads = 1``) unless the options say otherwise.

Clarabel's default (``max_threads = 0``: every core) costs time on small blocks and leaves the iterates
bit-identical (measured on this 2-core machine: the 3-state quartic Lyapunov program, blocks 9 and 19,
13.4 -> 11.5 ms; the sign-split degree-12 bound, 64 -> 37 ms; Van der Pol unchanged at 0.2 ms). On one 84x84
block its threads help (9.0 s against 9.6 s on one thread), so larger blocks keep Clarabel's default."""


def _largest_psd(form: ConicForm) -> int:
    """Rows of the form's largest PSD cone (0: none)."""
    return max((n for kind, n in form.cones if kind == "psd"), default=0)


def _clarabel_settings(time_limit: float, verbose: bool, options: dict, largest_block: int = 0):
    settings = clarabel.DefaultSettings()
    settings.verbose = bool(verbose)
    settings.time_limit = float(time_limit)
    if largest_block <= CLARABEL_SERIAL_BLOCK:
        settings.max_threads = 1
    for name, value in options.items():
        if not hasattr(settings, name) or name.startswith("_"):
            raise CertifyError(f"Clarabel has no setting {name!r}; see clarabel.DefaultSettings()")
        setattr(settings, name, value)
    return settings


def _run_clarabel(comp: _Compiled, theta, time_limit, verbose, options) -> SolverOutcome:
    t_wall = time.perf_counter()
    form = comp.form
    a = _clarabel_matrix(form, theta)
    b = form.rhs(theta)
    q, c0 = form.cost(theta)
    settings = _clarabel_settings(time_limit, verbose, options, _largest_psd(form))
    compile_time = time.perf_counter() - t_wall
    comp.compiled = True
    log: list[str] = []
    t1 = time.perf_counter()
    try:
        with captured_output(log):
            # q and b as lists: Clarabel reads vectors item by item, and a list's items are already floats
            # (a numpy array makes a scalar object per item); the same float64 values either way
            solution = clarabel.DefaultSolver(comp.cache["p_zero"], q.tolist(), a, b.tolist(), comp.cache["clarabel_cones"],
                                              settings).solve()
    except BaseException as exc:  # Rust panics surface as BaseException subclasses: never feasible
        if isinstance(exc, (KeyboardInterrupt, SystemExit)):
            raise
        return SolverOutcome("solver_error", f"exception: {exc}", None, None, time.perf_counter() - t1, compile_time,
                             comp.assemble_time, time.perf_counter() - t_wall, time_limit, None, error=str(exc),
                             extra={"log": "\n".join(log)})
    call_time = time.perf_counter() - t1
    raw = str(solution.status)
    status = _CLARABEL_STATUS.get(raw, "solver_error")
    x = np.asarray(solution.x, dtype=float)
    solved = status in ("optimal", "optimal_inaccurate")
    return SolverOutcome(
        status, raw, x[: form.nz].copy() if solved else None, float(q @ x + c0) if solved else None,
        float(solution.solve_time), compile_time, comp.assemble_time, time.perf_counter() - t_wall, time_limit,
        int(solution.iterations), extra={"solver_call_time": call_time, "log": "\n".join(log)})


# --------------------------------------------------------------------------- cvxpy
def _cvxpy_problem(form: ConicForm, param_names):
    """(cp.Problem, cp.Variable x, [cp.Parameter]) of the conic form."""
    import cvxpy as cp

    x = cp.Variable(form.nx, name="x")
    params = [cp.Parameter(name=n) for n in param_names]
    terms = [form.parameter_term(k) for k in range(form.nparams + 1)]
    rows_of = [sp.csr_matrix(t[0]) for t in terms]

    def s_rows(sl: slice):
        """cvxpy expression of s[sl] = b(theta)[sl] - A(theta)[sl] x, or None if identically zero."""
        expr = None
        for k, (a, (_, b, _, _)) in enumerate(zip(rows_of, terms)):
            ak, bk = a[sl], b[sl]
            if ak.nnz == 0 and not np.any(bk):
                continue
            term = (bk - ak @ x) if ak.nnz else bk
            if k:
                term = params[k - 1] * term
            expr = term if expr is None else expr + term
        return expr

    constraints = []
    soc_rows: list[int] = []
    for kind, size, sl in form.cone_slices():
        if kind == "soc":
            soc_rows.extend(range(sl.start, sl.stop))
            continue
        expr = s_rows(sl)
        if expr is None:
            continue
        if kind == "zero":
            constraints.append(expr == 0)
        elif kind == "nonneg":
            constraints.append(expr >= 0)
        else:  # psd: svec -> symmetric matrix
            i, j = _svec_order(size)
            inv_scale = np.where(i == j, 1.0, 1.0 / SQRT2)
            r = np.arange(i.size)
            unsvec = sp.csr_matrix((np.concatenate([inv_scale, inv_scale[i != j]]),
                                    (np.concatenate([i * size + j, (j * size + i)[i != j]]),
                                     np.concatenate([r, r[i != j]]))), shape=(size * size, i.size))
            constraints.append(cp.reshape(unsvec @ expr, (size, size), order="C") >> 0)
    if soc_rows:
        sl = slice(soc_rows[0], soc_rows[-1] + 1)
        expr = s_rows(sl)
        constraints.append(cp.SOC(expr[0::3], cp.vstack([expr[1::3], expr[2::3]]), axis=0))

    objective = None
    for k, (_, _, q, c) in enumerate(terms):
        if not np.any(q) and c == 0.0:
            continue
        term = q @ x + c
        if k:
            term = params[k - 1] * term
        objective = term if objective is None else objective + term
    problem = cp.Problem(cp.Minimize(0 if objective is None else objective), constraints)
    return problem, x, params


def _run_cvxpy(comp: _Compiled, theta, time_limit, verbose, options) -> SolverOutcome:
    t_wall = time.perf_counter()
    for par, val in zip(comp.cache["cvxpy"][2], theta):
        par.value = float(val)
    problem, xvar, params = comp.cache["cvxpy"]
    solver = _CVXPY_SOLVERS[comp.solver]
    opts = dict(options)
    if comp.solver == "clarabel":
        opts.setdefault("time_limit", float(time_limit))
        if _largest_psd(comp.form) <= CLARABEL_SERIAL_BLOCK:  # as the direct back end does
            opts.setdefault("max_threads", 1)
    else:  # SCS: tight tolerances, its defaults leave PSD violations near 1e-4
        opts.setdefault("time_limit_secs", float(time_limit))
        opts.setdefault("eps_abs", 1e-9)
        opts.setdefault("eps_rel", 1e-9)
        opts.setdefault("max_iters", 200000)
    t0 = time.perf_counter()
    data, chain, inv = problem.get_problem_data(solver, solver_opts=opts, verbose=verbose)
    compile_time = time.perf_counter() - t0
    comp.compiled = True
    log: list[str] = []
    t1 = time.perf_counter()
    try:
        with captured_output(log):
            raw = chain.solver.solve_via_data(data, False, verbose, opts)
    except Exception as exc:  # solver crashed: never feasible
        return SolverOutcome("solver_error", f"exception: {exc}", None, None, time.perf_counter() - t1, compile_time,
                             comp.assemble_time, time.perf_counter() - t_wall, time_limit, None, error=str(exc))
    call_time = time.perf_counter() - t1
    try:
        with warnings.catch_warnings():  # inaccuracy is reported through the status, not a warning
            warnings.simplefilter("ignore")
            problem.unpack_results(raw, chain, inv)
    except Exception as exc:
        return SolverOutcome("solver_error", f"{_raw_status(raw)} ({exc})", None, None, call_time, compile_time,
                             comp.assemble_time, time.perf_counter() - t_wall, time_limit, None, error=str(exc))
    stats = problem.solver_stats
    solver_time = stats.solve_time if stats is not None and stats.solve_time is not None else call_time
    xval = xvar.value
    return SolverOutcome(
        problem.status, _raw_status(raw), None if xval is None else np.asarray(xval, dtype=float)[: comp.form.nz].copy(),
        problem.value, float(solver_time), compile_time, comp.assemble_time,
        time.perf_counter() - t_wall, time_limit, getattr(stats, "num_iters", None),
        extra={"solver_call_time": call_time, "log": "\n".join(log)},
    )


def _raw_status(raw) -> str:
    if isinstance(raw, dict):
        info = raw.get("info", {})
        return str(info.get("status", raw.get("status", "unknown")))
    return str(getattr(raw, "status", "unknown"))
