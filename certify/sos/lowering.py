"""Lowering of an SOSProgram to ONE cvxpy problem with few vectorised constraints.

Decision vector z (shape (D,)) is one cvxpy Variable. Constraints:

* all coefficient identities stacked into one sparse equality
  ``(A_0 + sum_k theta_k A_k) z + (b_0 + sum_k theta_k b_k) == 0`` (A_k shape (R, D));
* all scalar inequalities (nonneg scalars, add_nonneg, 1x1 Gram blocks, DSOS rows) in one
  sparse inequality of the same form;
* one PSD constraint per SOS Gram block of size >= 3; every 2x2 SOS block and every SDSOS
  2x2 pair in one vectorised second-order-cone constraint;
* DSOS/SDSOS auxiliary variables in two more cvxpy Variables.

Parameters theta_k are cvxpy Parameters and enter only as theta_k * (A_k z + b_k), which is
DPP, so cvxpy caches the compiled problem and re-solves only re-apply parameter values.
The solver name appears only here.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field
from typing import Any

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from certify.errors import CertifyError

__all__ = ["compile_program", "run_solver", "SolverOutcome"]

_SOLVERS = {"clarabel": cp.CLARABEL, "scs": cp.SCS}


@dataclass
class _Compiled:
    version: int
    solver: str
    problem: cp.Problem
    z: cp.Variable
    params: list[cp.Parameter]
    eq_mats: list[tuple[sp.csr_matrix, np.ndarray]]  # per theta index k = 0..K: (A_k, b_k)
    assemble_time: float
    compile_time: float = 0.0
    compiled: bool = False
    solves: int = 0


@dataclass
class SolverOutcome:
    """Raw outcome of one solver call: cvxpy status, solver status text, timings, z (shape (D,))."""

    cvx_status: str
    solver_status: str
    z: np.ndarray | None
    objective: float | None
    solver_time: float
    compile_time: float
    assemble_time: float
    wall_time: float
    time_limit: float
    iterations: int | None
    error: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)


class _Rows:
    """Accumulates COO rows (row, param, var, value) of affine expressions in z."""

    def __init__(self) -> None:
        self.parts: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        self.nrows = 0

    def add_poly(self, poly) -> None:
        r, p, v, c = poly.entries()
        self.parts.append((r + self.nrows, p, v, c))
        self.nrows += poly.nterms

    def add(self, rows, params, dvars, vals, nrows: int) -> None:
        self.parts.append((np.asarray(rows) + self.nrows, np.asarray(params), np.asarray(dvars), np.asarray(vals, dtype=float)))
        self.nrows += nrows

    def matrices(self, nparams: int, nvar: int) -> list[tuple[sp.csr_matrix, np.ndarray]]:
        if self.parts:
            r, p, v, c = (np.concatenate([part[k] for part in self.parts]) for k in range(4))
        else:
            r = p = v = np.zeros(0, dtype=np.int64)
            c = np.zeros(0)
        out = []
        for k in range(nparams + 1):
            sel = p == k
            rk, vk, ck = r[sel], v[sel], c[sel]
            lin = vk > 0
            a = sp.csr_matrix((ck[lin], (rk[lin], vk[lin] - 1)), shape=(self.nrows, nvar))
            b = np.bincount(rk[~lin], weights=ck[~lin], minlength=self.nrows).astype(float)
            out.append((a, b))
        return out


def _affine(mats, z, params):
    """cvxpy expression A_0 z + b_0 + sum_k theta_k (A_k z + b_k), or None if there are no rows."""
    a0, b0 = mats[0]
    if a0.shape[0] == 0:
        return None
    expr = a0 @ z + b0 if np.any(b0) else a0 @ z
    for k, (ak, bk) in enumerate(mats[1:]):
        if ak.nnz == 0 and not np.any(bk):
            continue
        term = ak @ z + bk if np.any(bk) else ak @ z
        expr = expr + params[k] * term
    return expr


def compile_program(prog, solver: str) -> _Compiled:
    """Assemble the sparse data of ``prog`` and build its cvxpy problem (not yet solver-compiled)."""
    if solver not in _SOLVERS:
        raise CertifyError(f"unknown solver {solver!r}; use one of {sorted(_SOLVERS)}")
    t0 = time.perf_counter()
    nvar = max(prog.num_decision_variables, 1)
    nparam = len(prog._param_names)
    kinds = prog.kinds
    z = cp.Variable(nvar, name="z")
    params = [cp.Parameter(name=n) for n in prog._param_names]

    eq = _Rows()
    for ident in prog._identities:
        eq.add_poly(ident.expr)
    ineq = _Rows()
    nonneg = np.flatnonzero(kinds == 1)
    if nonneg.size:
        ineq.add(np.arange(nonneg.size), np.zeros(nonneg.size, int), nonneg + 1, np.ones(nonneg.size), nonneg.size)
    for _, expr in prog._ineqs:
        ineq.add_poly(expr)

    constraints = []
    psd_blocks = []
    soc = _SocBuilder()
    dsos_aux = 0
    sdsos_aux = 0
    dsos_rows: list[tuple] = []
    sdsos_eq: list[tuple] = []
    for block in prog._blocks:
        n, off, m = block.size, block.offset, block.margin
        if n == 1:
            ineq.add([0], [0], [off + 1], [1.0], 1)
            if m:
                _add_const(ineq, -m)
            continue
        idx = _upper_index(n) + off  # (n, n) decision index of Q_ij
        if block.cone == "sos" and n == 2:
            soc.add_sos2(idx[0, 0], idx[0, 1], idx[1, 1], m)
        elif block.cone == "sos":
            psd_blocks.append((n, idx, m))
        elif block.cone == "sdsos":
            i, j = np.triu_indices(n, k=1)
            npair = i.size
            a_ids = sdsos_aux + np.arange(npair)
            c_ids = sdsos_aux + npair + np.arange(npair)
            sdsos_aux += 2 * npair
            soc.add_sdsos(idx[i, j], a_ids, c_ids)
            # Q_ii - margin = sum of the pair contributions on i
            diag_rows = np.concatenate([i, j])
            diag_aux = np.concatenate([a_ids, c_ids])
            sdsos_eq.append((idx[np.arange(n), np.arange(n)], diag_rows, diag_aux, m, n))
        else:  # dsos
            i, j = np.triu_indices(n, k=1)
            npair = i.size
            t_ids = dsos_aux + np.arange(npair)
            dsos_aux += npair
            dsos_rows.append((idx, i, j, t_ids, m, n))

    eq_mats = eq.matrices(nparam, nvar)
    e = _affine(eq_mats, z, params)
    if e is not None:
        constraints.append(e == 0)

    # DSOS rows: Q_ij - t <= 0, -Q_ij - t <= 0, Q_ii - margin - sum t >= 0 (stacked as >= 0).
    if dsos_aux:
        t = cp.Variable(dsos_aux, name="dsos_aux")
        rz, cz, vz, rt, ct, vt, h = [], [], [], [], [], [], []
        row = 0
        for idx, i, j, t_ids, m, n in dsos_rows:
            k = i.size
            r1 = row + np.arange(k)
            r2 = row + k + np.arange(k)
            r3 = row + 2 * k + np.arange(n)
            rz += [r1, r2, r3]
            cz += [idx[i, j], idx[i, j], idx[np.arange(n), np.arange(n)]]
            vz += [-np.ones(k), np.ones(k), np.ones(n)]
            rt += [r1, r2, row + 2 * k + i, row + 2 * k + j]
            ct += [t_ids, t_ids, t_ids, t_ids]
            vt += [np.ones(k), np.ones(k), -np.ones(k), -np.ones(k)]
            h.append(np.concatenate([np.zeros(2 * k), -m * np.ones(n)]))
            row += 2 * k + n
        gz = sp.csr_matrix((np.concatenate(vz), (np.concatenate(rz), np.concatenate(cz))), shape=(row, nvar))
        gt = sp.csr_matrix((np.concatenate(vt), (np.concatenate(rt), np.concatenate(ct))), shape=(row, dsos_aux))
        constraints.append(gz @ z + gt @ t + np.concatenate(h) >= 0)
    u = None
    if sdsos_aux:
        u = cp.Variable(sdsos_aux, name="sdsos_aux")
        rz, cz, ru, cu, h = [], [], [], [], []
        row = 0
        for diag_ids, diag_rows, diag_aux, m, n in sdsos_eq:
            rz.append(row + np.arange(n))
            cz.append(diag_ids)
            ru.append(row + diag_rows)
            cu.append(diag_aux)
            h.append(-m * np.ones(n))
            row += n
        gz = sp.csr_matrix((np.ones(sum(len(a) for a in rz)), (np.concatenate(rz), np.concatenate(cz))), shape=(row, nvar))
        gu = sp.csr_matrix((-np.ones(sum(len(a) for a in ru)), (np.concatenate(ru), np.concatenate(cu))), shape=(row, sdsos_aux))
        constraints.append(gz @ z + gu @ u + np.concatenate(h) == 0)

    in_mats = ineq.matrices(nparam, nvar)
    g = _affine(in_mats, z, params)
    if g is not None:
        constraints.append(g >= 0)

    if soc.count:
        constraints.append(soc.constraint(z, u, nvar, sdsos_aux))

    for n, idx, m in psd_blocks:
        sel = sp.csr_matrix((np.ones(n * n), (np.arange(n * n), idx.reshape(-1))), shape=(n * n, nvar))
        q = cp.reshape(sel @ z, (n, n), order="C")
        constraints.append(q - m * np.eye(n) >> 0 if m else q >> 0)

    if prog._objective is not None:
        obj_rows = _Rows()
        obj_rows.add_poly(prog._objective * prog._sense)
        om = obj_rows.matrices(nparam, nvar)
        if om[0][0].shape[0] == 0:
            objective = cp.Minimize(0)
        else:
            objective = cp.Minimize(cp.sum(_affine(om, z, params)))
    else:
        objective = cp.Minimize(0)
    problem = cp.Problem(objective, constraints)
    return _Compiled(prog._version, solver, problem, z, params, eq_mats, time.perf_counter() - t0)


def _add_const(rows: _Rows, value: float) -> None:
    """Add a constant to the last row of ``rows``."""
    rows.parts.append((np.array([rows.nrows - 1]), np.array([0]), np.array([0]), np.array([value])))


def _upper_index(n: int) -> np.ndarray:
    """(n, n) int array: position of Q_ij's variable in the row-major upper triangle (i <= j)."""
    out = np.zeros((n, n), dtype=np.int64)
    i, j = np.triu_indices(n)
    out[i, j] = np.arange(i.size)
    out[j, i] = out[i, j]
    return out


class _SocBuilder:
    """Vectorised second-order cones ||(2 b_k, a_k - c_k)|| <= a_k + c_k - 2 m_k, one column each.

    a, b, c are single entries of z (SOS 2x2 blocks: a = Q_00 - m, c = Q_11 - m) or of the SDSOS
    auxiliary vector u (a, c) with b an entry of z.
    """

    def __init__(self) -> None:
        self.z_entries: list[tuple[int, int, int, float]] = []  # (a, b, c, margin) all in z
        self.u_entries: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # (b in z, a in u, c in u)
        self.count = 0

    def add_sos2(self, a: int, b: int, c: int, m: float) -> None:
        self.z_entries.append((a, b, c, m))
        self.count += 1

    def add_sdsos(self, b_ids, a_ids, c_ids) -> None:
        self.u_entries.append((np.asarray(b_ids), np.asarray(a_ids), np.asarray(c_ids)))
        self.count += len(b_ids)

    def constraint(self, z, u, nvar: int, naux: int):
        # Rows of t (count), X0 = 2b (count), X1 = a - c (count) as sparse maps of z and u.
        tz, x0z, x1z, tu, x1u = ([], [], []), ([], [], []), ([], [], []), ([], [], []), ([], [], [])
        const = np.zeros(self.count)
        col = 0
        for a, b, c, m in self.z_entries:
            _push(tz, [col, col], [a, c], [1.0, 1.0])
            _push(x0z, [col], [b], [2.0])
            _push(x1z, [col, col], [a, c], [1.0, -1.0])
            const[col] = -2.0 * m
            col += 1
        for b_ids, a_ids, c_ids in self.u_entries:
            k = len(b_ids)
            cols = col + np.arange(k)
            _push(x0z, cols, b_ids, 2.0 * np.ones(k))
            _push(tu, np.concatenate([cols, cols]), np.concatenate([a_ids, c_ids]), np.ones(2 * k))
            _push(x1u, np.concatenate([cols, cols]), np.concatenate([a_ids, c_ids]), np.concatenate([np.ones(k), -np.ones(k)]))
            col += k
        nz = (self.count, nvar)
        t = _mat(tz, nz) @ z + const
        x0 = _mat(x0z, nz) @ z
        x1 = _mat(x1z, nz) @ z
        if u is not None:
            nu = (self.count, naux)
            t = t + _mat(tu, nu) @ u
            x1 = x1 + _mat(x1u, nu) @ u
        return cp.SOC(t, cp.vstack([x0, x1]), axis=0)


def _push(acc, rows, cols, vals) -> None:
    acc[0].append(np.asarray(rows, dtype=np.int64))
    acc[1].append(np.asarray(cols, dtype=np.int64))
    acc[2].append(np.asarray(vals, dtype=float))


def _mat(acc, shape) -> sp.csr_matrix:
    if not acc[0]:
        return sp.csr_matrix(shape)
    return sp.csr_matrix((np.concatenate(acc[2]), (np.concatenate(acc[0]), np.concatenate(acc[1]))), shape=shape)


def run_solver(comp: _Compiled, theta: np.ndarray, *, time_limit: float, verbose: bool, options: dict) -> SolverOutcome:
    """Set parameters, compile (first time: cvxpy reductions; later: cached), call the solver."""
    t_wall = time.perf_counter()
    for par, val in zip(comp.params, theta):
        par.value = float(val)
    solver = _SOLVERS[comp.solver]
    opts = dict(options)
    if comp.solver == "clarabel":
        opts.setdefault("time_limit", float(time_limit))
    else:  # SCS: tight tolerances, its defaults leave PSD violations near 1e-4
        opts.setdefault("time_limit_secs", float(time_limit))
        opts.setdefault("eps_abs", 1e-9)
        opts.setdefault("eps_rel", 1e-9)
        opts.setdefault("max_iters", 200000)
    t0 = time.perf_counter()
    data, chain, inv = comp.problem.get_problem_data(solver, solver_opts=opts, verbose=verbose)
    compile_time = time.perf_counter() - t0
    comp.compiled = True
    comp.solves += 1
    t1 = time.perf_counter()
    try:
        raw = chain.solver.solve_via_data(data, False, verbose, opts)
    except Exception as exc:  # solver crashed: never feasible
        return SolverOutcome("solver_error", f"exception: {exc}", None, None, time.perf_counter() - t1, compile_time,
                             comp.assemble_time, time.perf_counter() - t_wall, time_limit, None, error=str(exc))
    call_time = time.perf_counter() - t1
    try:
        with warnings.catch_warnings():  # inaccuracy is reported through the status, not a warning
            warnings.simplefilter("ignore")
            comp.problem.unpack_results(raw, chain, inv)
    except Exception as exc:
        return SolverOutcome("solver_error", f"{_raw_status(raw)} ({exc})", None, None, call_time, compile_time,
                             comp.assemble_time, time.perf_counter() - t_wall, time_limit, None, error=str(exc))
    stats = comp.problem.solver_stats
    solver_time = stats.solve_time if stats is not None and stats.solve_time is not None else call_time
    zval = comp.z.value
    return SolverOutcome(
        comp.problem.status, _raw_status(raw), None if zval is None else np.asarray(zval, dtype=float).copy(),
        comp.problem.value, float(solver_time), compile_time, comp.assemble_time,
        time.perf_counter() - t_wall, time_limit, getattr(stats, "num_iters", None),
        extra={"solver_call_time": call_time},
    )


def _raw_status(raw) -> str:
    if isinstance(raw, dict):
        info = raw.get("info", {})
        return str(info.get("status", raw.get("status", "unknown")))
    return str(getattr(raw, "status", "unknown"))
