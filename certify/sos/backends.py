"""The CVXOPT (Schur-complement interior point, on the moment form) and SCS (first-order) back ends.

Both read the same :class:`~certify.sos.conic.ConicForm` as the Clarabel back end
(:mod:`certify.sos.lowering`) and return a :class:`~certify.sos.lowering.SolverOutcome` with a
cvxpy-style status:

* ``cvxopt``: ``cvxopt.solvers.conelp`` on the moment form (:mod:`certify.sos.moment`), whose
  Schur complement is m x m with m ~ the number of identity equations, instead of the Gram form's
  svec(n) = n(n+1)/2 KKT rows per PSD block. CVXOPT's multipliers are the Gram solution.
* ``scs``: SCS 3 on the Gram (conic) form directly, tolerances 1e-9. A first-order solution is only
  a candidate: :mod:`certify.sos.portfolio` verifies it and polishes with an interior-point method
  when it fails; an SCS infeasibility claim is never reported as such.

Solver output (CVXOPT's progress table, SCS's log, Rust panics of Clarabel) is captured by
:func:`captured_output` and kept in the outcome, never printed.
"""

from __future__ import annotations

import contextlib
import io
import os
import sys
import tempfile
import time

import numpy as np
import scipy.sparse as sp

from .conic import SQRT2, ConicForm, _svec_order
from .moment import moment_form

__all__ = ["run_cvxopt", "run_scs", "captured_output"]


_SPARE_FILES: list = []
"""(process id, temporary file) of finished captures, emptied, for the next one in the same process (creating
the file was most of a capture's cost on a millisecond solve). A capture inside a capture takes its own; a forked
child (SDPA) never takes its parent's, whose file position it would share."""


@contextlib.contextmanager
def captured_output(sink: list[str]):
    """Send Python- and C-level stdout/stderr to a temporary file; append its text to ``sink``."""
    sys.stdout.flush()
    sys.stderr.flush()
    pid = os.getpid()
    tmp = _SPARE_FILES.pop()[1] if _SPARE_FILES and _SPARE_FILES[-1][0] == pid else tempfile.TemporaryFile(mode="w+b")
    try:
        saved = []
        try:
            for fd in (1, 2):
                try:
                    saved.append((fd, os.dup(fd)))
                    os.dup2(tmp.fileno(), fd)
                except OSError:
                    pass
            buf = io.StringIO()
            with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(buf):
                yield
        finally:
            for fd, old in saved:
                os.dup2(old, fd)
                os.close(old)
            tmp.seek(0)
            text = tmp.read().decode(errors="replace") + buf.getvalue()
            if text.strip():
                sink.append(text.strip())
    finally:
        tmp.seek(0)
        tmp.truncate()
        _SPARE_FILES.append((pid, tmp))


def _outcome(status, raw, x, q, c0, solver_time, compile_time, comp, wall0, time_limit, iterations, error=None, **extra):
    from .outcome import SolverOutcome

    form = comp.form
    solved = x is not None and status in ("optimal", "optimal_inaccurate")
    return SolverOutcome(status, raw, x[: form.nz].copy() if solved else None, float(q @ x + c0) if solved else None,
                         solver_time, compile_time, comp.assemble_time, time.perf_counter() - wall0, time_limit,
                         iterations, error=error, extra=extra)


# --------------------------------------------------------------------------- CVXOPT, moment form
def _cvxopt_cone_map(cones) -> tuple[sp.csr_matrix, dict]:
    """(M, dims): M maps the conic form's cone rows (svec PSD) to CVXOPT's (full column-major PSD)."""
    rows, cols, vals = [], [], []
    r_out = r_in = 0
    dims = {"l": 0, "q": [], "s": []}
    for kind, size in cones:
        if kind in ("nonneg", "soc"):
            count = size if kind == "nonneg" else 3
            rows.append(r_out + np.arange(count))
            cols.append(r_in + np.arange(count))
            vals.append(np.ones(count))
            if kind == "nonneg":
                dims["l"] += size
            else:
                dims["q"].append(3)
            r_out += count
            r_in += count
            continue
        n = size
        i, j = _svec_order(n)
        k = np.arange(i.size)
        off = i != j
        rows += [r_out + i + j * n, r_out + (j + i * n)[off]]
        cols += [r_in + k, r_in + k[off]]
        vals += [np.where(off, 1.0 / SQRT2, 1.0), np.full(int(off.sum()), 1.0 / SQRT2)]
        dims["s"].append(n)
        r_out += n * n
        r_in += i.size
    m = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(r_out, r_in)) \
        if rows else sp.csr_matrix((0, 0))
    return m, dims


def _cvx_sparse(a: sp.spmatrix):
    import cvxopt

    a = sp.coo_matrix(a)
    return cvxopt.spmatrix(a.data.astype(float), a.row.astype(int), a.col.astype(int), a.shape)


def _cvx_dense(v: np.ndarray):
    import cvxopt

    return cvxopt.matrix(np.ascontiguousarray(v, dtype=float).reshape(-1, 1))


# CVXOPT solves D (the moment form): its "primal infeasible" is P unbounded, "dual infeasible" P infeasible.
_CVXOPT_STATUS = {"optimal": "optimal", "primal infeasible": "unbounded", "dual infeasible": "infeasible",
                  "unknown": "optimal_inaccurate"}


def run_cvxopt(comp, theta, time_limit, verbose, options) -> object:
    import cvxopt
    from cvxopt import solvers

    t_wall = time.perf_counter()
    form: ConicForm = comp.form
    mf = moment_form(form, theta)
    cmap, dims = comp.cache.get("cvxopt_map") or comp.cache.setdefault("cvxopt_map", _cvxopt_cone_map(mf.cones))
    g = cmap @ mf.G
    h = cmap @ mf.h
    args = (_cvx_dense(mf.c), _cvx_sparse(g), _cvx_dense(h), dims, _cvx_sparse(mf.A), _cvx_dense(mf.b))
    # 1e-8: at 1e-9 CVXOPT stops on a singular KKT system ("unknown") on small DSOS programs
    opts = {"show_progress": bool(verbose), "maxiters": 100, "abstol": 1e-8, "reltol": 1e-8, "feastol": 1e-8,
            "refinement": 1}
    opts.update(options)
    q, c0 = form.cost(theta)
    compile_time = time.perf_counter() - t_wall
    comp.compiled = True
    log: list[str] = []
    t1 = time.perf_counter()
    sol, error, reduced = None, None, None
    old = dict(solvers.options)
    try:
        solvers.options.clear()
        solvers.options.update(opts)
        for attempt in ("chol", "reduced"):
            try:
                with captured_output(log):
                    sol = solvers.conelp(*args, kktsolver="chol")
                break
            except (ValueError, ArithmeticError) as exc:
                error = f"{attempt}: {exc}"
                if attempt == "reduced" or "Rank" not in str(exc):
                    break
                # Redundant identities (linearly dependent rows of the Gram form) make [G; A] column
                # rank deficient: fix the dependent moment unknowns at 0 (drops those rows) and retry.
                keep = _independent_columns(sp.vstack([g, mf.A]).tocsc())
                if keep is None:
                    break
                dims_args = (_cvx_dense(mf.c[keep]), _cvx_sparse(g[:, keep]), args[2], dims,
                             _cvx_sparse(mf.A[:, keep]), args[5])
                args, reduced = dims_args, keep
    finally:
        solvers.options.clear()
        solvers.options.update(old)
    call_time = time.perf_counter() - t1
    text = "\n".join(log)
    if sol is None:
        return _outcome("solver_error", f"exception: {error}", None, q, c0, call_time, compile_time, comp, t_wall,
                        time_limit, None, error=error, solver_call_time=call_time, log=text)
    raw = str(sol["status"])
    status = _CVXOPT_STATUS.get(raw, "solver_error")
    if raw == "unknown" and _within(sol, 1e-7):
        # stopped (singular KKT system) one step short of its 1e-8 tolerances but within 1e-7:
        # a candidate like any optimum; the sound check decides
        status = "optimal"
        raw = "unknown (stopped within 1e-7 of optimality)"
    if raw == "unknown" and status != "optimal" and int(sol["iterations"]) >= opts["maxiters"]:
        status, raw = "user_limit", f"unknown: iteration limit {opts['maxiters']} (set from the time limit)"
    if reduced is not None:
        raw += f" (moment form reduced by {mf.m - reduced.size} dependent unknowns)"
    x = None
    if status in ("optimal", "optimal_inaccurate") and sol["z"] is not None:
        w = cmap.T @ np.asarray(sol["z"]).ravel()
        lam = np.asarray(sol["y"]).ravel() if mf.A.shape[0] else np.zeros(0)
        x = mf.primal(w, lam)
    if call_time > time_limit and status == "optimal":  # CVXOPT has no time limit of its own
        status, raw = "user_limit", f"{raw} after the time limit"
    return _outcome(status, raw, x, q, c0, call_time, compile_time, comp, t_wall, time_limit, int(sol["iterations"]),
                    solver_call_time=call_time, log=text, moment_size=mf.m)


_MAX_REDUCE = 4000  # moment sizes up to which the dense rank-revealing QR of the retry is affordable


def _independent_columns(m: sp.csc_matrix) -> np.ndarray | None:
    """Indices of a maximal set of linearly independent columns (pivoted QR), or None if too large."""
    import scipy.linalg as sla

    if m.shape[1] > _MAX_REDUCE:
        return None
    r, piv = sla.qr(m.toarray(), mode="r", pivoting=True)
    d = np.abs(np.diag(r))
    rank = int(np.count_nonzero(d > 1e-10 * max(float(d.max(initial=0.0)), 1.0)))
    return np.sort(piv[:rank])


def _within(sol, tol: float) -> bool:
    figures = [sol.get("primal infeasibility"), sol.get("dual infeasibility")]
    gap = [sol.get("gap"), sol.get("relative gap")]
    if any(f is None for f in figures) or all(g is None for g in gap):
        return False
    return max(figures) <= tol and min(g for g in gap if g is not None) <= tol


# --------------------------------------------------------------------------- SCS, Gram form
def _scs_permutation(form: ConicForm) -> np.ndarray:
    """Row order of SCS: the conic form's rows with each PSD cone's svec reordered to SCS's
    lower-triangle column-major order (the conic form's is upper-triangle column-major)."""
    perm = []
    for kind, size, sl in form.cone_slices():
        if kind != "psd":
            perm.append(np.arange(sl.start, sl.stop))
            continue
        n = size
        order = [r * (r + 1) // 2 + c for c in range(n) for r in range(c, n)]  # position of upper (c, r)
        perm.append(sl.start + np.asarray(order, dtype=np.int64))
    return np.concatenate(perm) if perm else np.zeros(0, dtype=np.int64)


def _scs_solver(comp, form: ConicForm, a, b, q, cone: dict, settings: dict):
    """An SCS solver for this call. When no parameter enters A (only b and c change, e.g. a bound gamma or a
    level), the solver of the previous call with the same settings is reused through ``update(b, c)``:
    SCS keeps its factorisation of A, so a re-solve costs the iterations alone."""
    import scs

    a_fixed = comp.cache.get("scs_a_fixed")
    if a_fixed is None:
        a_fixed = comp.cache["scs_a_fixed"] = not np.any(form.a_data[1:])
    key = tuple(sorted(settings.items()))
    kept = comp.cache.get("scs_solver")
    if a_fixed and kept is not None and kept[0] == key:
        kept[1].update(b=b, c=q)
        return kept[1]
    solver = scs.SCS({"A": a, "b": b, "c": q}, cone, **settings)
    if a_fixed:
        comp.cache["scs_solver"] = (key, solver)
    return solver


# SCS status_val -> cvxpy-style status (first-order: "infeasible" is only a claim, see portfolio)
_SCS_STATUS = {1: "optimal", 2: "optimal_inaccurate", -1: "unbounded", -2: "infeasible", -6: "unbounded_inaccurate",
               -7: "infeasible_inaccurate"}


def run_scs(comp, theta, time_limit, verbose, options, warm: dict | None = None):
    t_wall = time.perf_counter()
    form: ConicForm = comp.form
    perm = comp.cache.get("scs_perm")
    if perm is None:
        perm = comp.cache["scs_perm"] = _scs_permutation(form)
    a = sp.csc_matrix(form.matrix(theta)[perm])
    b = form.rhs(theta)[perm]
    q, c0 = form.cost(theta)
    cone = {"z": 0, "l": 0, "q": [], "s": []}
    for kind, size in form.cones:
        if kind == "zero":
            cone["z"] += size
        elif kind == "nonneg":
            cone["l"] += size
        elif kind == "soc":
            cone["q"].append(3)
        else:
            cone["s"].append(size)
    settings = {"verbose": bool(verbose), "eps_abs": 1e-9, "eps_rel": 1e-9, "eps_infeas": 1e-9, "max_iters": 100_000,
                "time_limit_secs": float(time_limit)}
    settings.update(options)
    if warm is None and getattr(comp, "warm_start", False):
        warm = comp.cache.get("scs_last")  # the family's last SCS solution (certify.sos.family)
    compile_time = time.perf_counter() - t_wall
    comp.compiled = True
    log: list[str] = []
    t1 = time.perf_counter()
    try:
        with captured_output(log):
            solver = _scs_solver(comp, form, a, b, q, cone, settings)
            sol = solver.solve(warm_start=warm is not None, **(warm or {}))
    except Exception as exc:  # never feasible
        call_time = time.perf_counter() - t1
        return _outcome("solver_error", f"exception: {exc}", None, q, c0, call_time, compile_time, comp, t_wall,
                        time_limit, None, error=str(exc), solver_call_time=call_time, log="\n".join(log))
    call_time = time.perf_counter() - t1
    info = sol["info"]
    raw = str(info.get("status", "unknown"))
    status = _SCS_STATUS.get(int(info.get("status_val", 0)), "solver_error")
    if "time_limit" in raw or "max_iters" in raw:
        status = "user_limit"
    x = np.asarray(sol["x"], dtype=float)
    if status in ("optimal", "optimal_inaccurate"):
        comp.cache["scs_last"] = {key: np.asarray(sol[key], dtype=float).copy() for key in ("x", "y", "s")}
    if warm is not None:
        raw += " (warm start)"
    return _outcome(status, raw, x, q, c0, float(info.get("solve_time", call_time * 1e3)) / 1e3, compile_time, comp,
                    t_wall, time_limit, int(info.get("iter", 0)), solver_call_time=call_time, log="\n".join(log))
