"""The SDPA back end (``sdpa-python``, optional): a primal-dual interior-point method, Gram form.

SDPA solves the SeDuMi-type standard form ``min c'w  s.t.  A w = b,  w in K`` (free variables, a
nonnegative orthant, symmetric matrices stored as full column-major n x n vectors). The conic form
(:mod:`certify.sos.conic`) ``min q'x  s.t.  A x + s = b,  s in K`` is written in it with the cone
slack as SDPA's variable: almost every column of A is a Gram entry with one cone row of its own
(a pivot, :mod:`certify.sos.moment`), x_j = (b_r - s_r) / a_j, so

    w = (x_F, v):  x_F the other columns (free), v the cones in SDPA's storage (s = T v),
    zero rows:      A_ZF x_F - A_ZP diag(1/a) T_P v = b_Z - A_ZP (b_P / a),
    other cone rows: A_CF x_F + T_C v = b_C   (a pivot column has no entry there),

second-order cones (t, u, w) as the 2 x 2 matrices [[(t + w)/2, u/2], [u/2, (t - w)/2]] >= 0 (SDPA has
none). SDPA calls ``exit()`` on some malformed input and has no time limit, so it runs in a child
process (fork) that is stopped at the time limit; a child that dies is a solver error, never a
verdict. Its infeasibility claims are reported as ``infeasible_inaccurate`` (unknown), since SDPA
detects infeasibility from diverging iterates, not from a certificate. Nothing here knows a
solver's caller or what the polynomials mean.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from .backends import _outcome, captured_output
from .conic import SQRT2, ConicForm, _svec_order

__all__ = ["run_sdpa", "sdpa_available"]

# sdpap's phase (already for the primal of its CLP, i.e. the conic form) -> cvxpy-style status
_SDPA_STATUS = {"pdOPT": "optimal", "pdFEAS": "optimal_inaccurate", "pFEAS": "optimal_inaccurate",
                "dFEAS": "optimal_inaccurate", "pINF_dFEAS": "infeasible_inaccurate",
                "pFEAS_dINF": "unbounded_inaccurate", "pUNBD": "unbounded_inaccurate",
                "dUNBD": "infeasible_inaccurate", "pdINF": "solver_error", "noINFO": "solver_error"}


def sdpa_available() -> bool:
    """Whether ``sdpa-python`` is installed (an optional dependency: ``pip install certify[sdpa]``)."""
    try:
        import sdpap  # noqa: F401
    except ImportError:
        return False
    return True


def _cone_map(cones) -> tuple[sp.csr_matrix, int, tuple[int, ...]]:
    """(T, l, s): the conic form's cone rows s = T v for SDPA's variable v = (orthant l, matrices s)."""
    rows, cols, vals = [], [], []
    r_in, nl = 0, 0
    for kind, size in cones:  # the orthant comes first in the conic form: rows 0..l-1 are v's first l
        if kind == "nonneg":
            rows.append(r_in + np.arange(size))
            cols.append(np.arange(nl, nl + size))
            vals.append(np.ones(size))
            nl += size
            r_in += size
        elif kind == "soc":
            r_in += 3
        elif kind == "psd":
            r_in += size * (size + 1) // 2
    blocks: list[int] = []
    r_in, c_out = nl, nl
    for kind, size in cones:
        if kind == "soc":  # t = Y00 + Y11, u = Y01 + Y10, w = Y00 - Y11; Y stored (Y00, Y10, Y01, Y11)
            rows.append(r_in + np.array([0, 0, 1, 1, 2, 2]))
            cols.append(c_out + np.array([0, 3, 1, 2, 0, 3]))
            vals.append(np.array([1.0, 1.0, 1.0, 1.0, 1.0, -1.0]))
            blocks.append(2)
            r_in += 3
            c_out += 4
        elif kind == "psd":
            n = size
            i, j = _svec_order(n)
            k = np.arange(i.size)
            off = i != j
            rows += [r_in + k, r_in + k[off]]
            cols += [c_out + i + j * n, c_out + (j + i * n)[off]]
            vals += [np.where(off, 1.0 / SQRT2, 1.0), np.full(int(off.sum()), 1.0 / SQRT2)]
            blocks.append(n)
            r_in += i.size
            c_out += n * n
    t = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(r_in, c_out)) \
        if rows else sp.csr_matrix((r_in, c_out))
    return t, nl, tuple(blocks)


def _pivots(form: ConicForm, a: sp.csr_matrix):
    """(cone rows R, columns P, B^-1) with B = A[R, P] invertible and block diagonal, each block's rows
    holding only its columns and its columns in no other cone row: the scalar pivots of
    :mod:`certify.sos.moment` (a Gram entry and its svec row) and every 2 x 2 Gram block's three
    columns with its second-order cone's three rows (so x_P = B^-1 (b_R - s_R))."""
    m0 = sum(n for kind, n in form.cones if kind == "zero")
    ac = sp.csc_matrix(a[m0:])
    col_count = np.diff(ac.indptr)
    row_count = np.bincount(ac.indices, minlength=ac.shape[0])
    single = np.flatnonzero(col_count == 1)
    rows_of = ac.indices[ac.indptr[single]]
    vals_of = ac.data[ac.indptr[single]]
    rows, cols, inv = [], [], []
    acr = sp.csr_matrix(ac)
    in_block = np.zeros(ac.shape[0], dtype=bool)
    for kind, size, sl in form.cone_slices():
        if kind != "soc":
            continue
        r = np.arange(sl.start, sl.stop) - m0
        sub = acr[r]
        c, inside = np.unique(sub.indices, return_counts=True)
        if c.size != 3 or np.any(col_count[c] != inside):  # a column also in another cone row
            continue
        block = sub[:, c].toarray()
        if abs(np.linalg.det(block)) < 1e-12:
            continue
        rows.append(r)
        cols.append(c)
        inv.append(sp.csr_matrix(np.linalg.inv(block)))
        in_block[r] = True
    ok = (row_count[rows_of] == 1) & (vals_of != 0) & ~in_block[rows_of]
    rows.insert(0, rows_of[ok])
    cols.insert(0, single[ok])
    inv.insert(0, sp.diags(1.0 / vals_of[ok]))
    return np.concatenate(rows), np.concatenate(cols), sp.block_diag(inv, format="csr"), m0


def sdpa_problem(form: ConicForm, theta: np.ndarray):
    """(A, b, c, c0, (f, l, s), recover): SDPA's standard form of ``form`` at ``theta``; recover(w) -> x."""
    a = form.matrix(theta).tocsr()
    a.eliminate_zeros()
    b = form.rhs(theta)
    q, c0 = form.cost(theta)
    prow, pcols, binv, m0 = _pivots(form, a)
    tmap, nl, blocks = _cone_map([c for c in form.cones if c[0] != "zero"])
    ncr = form.nrows - m0
    is_pivot_row = np.zeros(ncr, dtype=bool)
    is_pivot_row[prow] = True
    crows = np.flatnonzero(~is_pivot_row)
    used = np.diff(sp.csc_matrix(a).indptr) > 0
    is_pivot = np.zeros(form.nx, dtype=bool)
    is_pivot[pcols] = True
    fcols = np.flatnonzero(~is_pivot & (used | (q != 0)))  # a column in no row and free of cost stays 0
    b_cone = b[m0:]
    x_p0 = binv @ b_cone[prow]  # x_P = x_p0 - B^-1 T_R v
    tp = sp.csr_matrix(binv @ tmap[prow])
    az = a[:m0]
    azp = az[:, pcols]
    top = sp.hstack([az[:, fcols], -(azp @ tp)])
    bottom = sp.hstack([a[m0:][crows][:, fcols], tmap[crows]])
    a_sd = sp.vstack([top, bottom]).tocsc()
    b_sd = np.concatenate([b[:m0] - azp @ x_p0, b_cone[crows]])
    c_sd = np.concatenate([q[fcols], -(tp.T @ q[pcols])])
    c0_sd = c0 + float(q[pcols] @ x_p0)
    nf = fcols.size

    def recover(w: np.ndarray) -> np.ndarray:
        x = np.zeros(form.nx)
        x[fcols] = w[:nf]
        x[pcols] = x_p0 - tp @ w[nf:]
        return x

    return a_sd, b_sd, c_sd, c0_sd, (nf, nl, blocks), recover


def _child(conn, a, b, c, dims, option):
    """In the child process: SDPA's solve, its console output to a file, the answer through ``conn``."""
    import sdpap

    log: list[str] = []
    try:
        with captured_output(log):
            k = sdpap.SymCone(f=int(dims[0]), l=int(dims[1]), s=tuple(int(n) for n in dims[2]))
            j = sdpap.SymCone(f=int(a.shape[0]))
            x, y, info, timeinfo, sdpainfo = sdpap.solve(a, b.reshape(-1, 1), c.reshape(-1, 1), k, j, option)
        primal_error = info.get("primalError")
        conn.send({"x": np.asarray(x.todense()).ravel(), "phase": str(info.get("phasevalue")),
                   "iterations": int(sdpainfo.get("iteration", 0) or 0), "sdpa_time": float(timeinfo.get("sdpa", 0.0)),
                   "error_max": float("inf") if primal_error is None else abs(float(primal_error)),
                   "dual_error": float(info.get("dualError") or float("nan")),
                   "gap": float(info.get("dualityGap") or float("nan")), "log": "\n".join(log)})
    except BaseException as exc:  # SDPA's own errors come back as a message; exit() ends the child
        conn.send({"error": f"{type(exc).__name__}: {exc}", "log": "\n".join(log)})
    finally:
        conn.close()


DEFAULT_OPTIONS = {"print": "", "maxIteration": 100, "epsilonStar": 1e-8, "epsilonDash": 1e-8, "lowerBound": -1e12,
                   "upperBound": 1e12, "numThreads": 1, "frvMethod": "split"}
"""SDPA's settings here: tolerances 1e-8 (at its default 1e-7 an SDSOS optimum was 1.1e-6 off Clarabel's; at
1e-8 it may stop at "pdFEAS" short of them, a candidate, see CANDIDATE_ERROR); objective bounds far from any
SOS bound (its -1e5 / 1e5 would read a large bound as unbounded); one thread (2 shared cores)."""


RETRY_PHASES, RETRY_RHO = ("noINFO", "pdINF", "dFEAS"), 1e-4
"""SDPA's phases after which it runs once more with the free-variable split penalised (sdpap's ``rho``:
rho * (x+ + x-) added to the cost, which bounds the split's unbounded direction): on DSOS programs, whose
Gram entries are free variables, SDPA's Cholesky factorisation failed ("noINFO") or it stopped dual-feasible
only ("dFEAS") at rho = 0 and converged at 1e-4. The penalty only moves which feasible point is returned;
its objective is re-computed at that point."""


CANDIDATE_ERROR = 1e-6
"""Largest primal error (sdpap's figure: A w = b, w in K) at which a "pdFEAS" stop is a candidate. The dual
error and the duality gap only say how far from optimal it is (with the rho penalty both are about rho,
rho * |x_F|), not whether it is feasible, which the sound check decides."""


def solve_in_child(a, b, c, dims, option, time_limit: float, target=None):
    """(answer dict or None, exit code, seconds): ``target`` (default: SDPA) in a forked child, at most
    ``time_limit`` seconds; None when the child was stopped or ended without answering (SDPA's exit())."""
    import multiprocessing as mp

    ctx = mp.get_context("fork")
    parent, child_end = ctx.Pipe(duplex=False)
    t1 = time.perf_counter()
    child = ctx.Process(target=target or _child, args=(child_end, a, b, c, dims, option), daemon=True)
    child.start()
    child_end.close()
    answer = None
    try:
        if parent.poll(max(float(time_limit), 0.0)):
            answer = parent.recv()
    except EOFError:  # the child ended without sending
        answer = None
    child.join(1.0)
    if child.is_alive():
        child.terminate()
        child.join()
    parent.close()
    return answer, child.exitcode, time.perf_counter() - t1


def run_sdpa(comp, theta, time_limit, verbose, options) -> object:
    """SDPA on the conic form of ``comp`` (a child process, stopped after ``time_limit`` seconds)."""
    t_wall = time.perf_counter()
    form: ConicForm = comp.form
    a, b, c, c0, dims, recover = sdpa_problem(form, theta)
    q, qc0 = form.cost(theta)
    option = {**DEFAULT_OPTIONS, **({"print": "display"} if verbose else {}), **options}
    compile_time = time.perf_counter() - t_wall
    comp.compiled = True
    answer, code, call_time = solve_in_child(a, b, c, dims, option, time_limit)
    if answer is not None and answer.get("phase") in RETRY_PHASES and "rho" not in options:
        left = time_limit - call_time
        retry, code, more = solve_in_child(a, b, c, dims, {**option, "rho": RETRY_RHO}, left)
        call_time += more
        answer = retry if retry is not None else answer
    args = (q, qc0, call_time, compile_time, comp, t_wall, time_limit)
    if answer is None:
        if call_time >= time_limit:
            return _outcome("user_limit", "time limit (SDPA child stopped)", None, *args, None, solver_call_time=call_time)
        msg = f"SDPA's process ended without an answer (exit code {code})"
        return _outcome("solver_error", msg, None, *args, None, error=msg, solver_call_time=call_time)
    if "error" in answer:
        return _outcome("solver_error", f"exception: {answer['error']}", None, *args, None, error=answer["error"],
                        solver_call_time=call_time, log=answer["log"])
    phase = raw = answer["phase"]
    status = _SDPA_STATUS.get(phase, "solver_error")
    if status == "optimal_inaccurate" and answer["error_max"] <= CANDIDATE_ERROR:
        # feasible iterates within CANDIDATE_ERROR that missed SDPA's own tolerances: a candidate like any
        # optimum (the sound check decides what it proves)
        status, raw = "optimal", (f"{phase} (primal error {answer['error_max']:.1e}, dual error "
                                  f"{answer['dual_error']:.1e}, duality gap {answer['gap']:.1e}: a candidate)")
    x = recover(answer["x"]) if status in ("optimal", "optimal_inaccurate") else None
    return _outcome(status, raw, x, *args, answer["iterations"], solver_call_time=call_time, log=answer["log"],
                    sdpa_time=answer["sdpa_time"])
