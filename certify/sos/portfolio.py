"""Which solver for which program shape, and the first-order safety net.

``SOSProgram.solve(solver="auto")`` looks at the conic form's shape (largest PSD block, number
of identity equations, number of PSD blocks, moment-form size) and picks

* **clarabel** (direct interior point on the Gram form) for programs whose PSD blocks are all
  small: its KKT system carries each block's svec(n) = n(n+1)/2 rows densely, which is cheap
  below ``CLARABEL_MAX_BLOCK`` and dominates above it;
* **cvxopt** (interior point on the moment form: an m x m Schur complement, m ~ the number of
  identity equations) when a block is larger and CVXOPT's estimated time (``CVXOPT_COST`` model)
  is at most ``CVXOPT_MAX_SECONDS``; it is also the safety net's decider for large blocks;
* **scs** (first-order, Gram form) beyond that, with the safety net below.

The thresholds are measured on this machine (benchmarks/bench_sos.py, the ``crossover`` table;
docs/sos.md quotes the figures). ``solver=`` names a solver and overrides the choice.

Safety net for a first-order solve: its solution is only a candidate. It is reported "feasible"
only when post-processing and the sound check (:func:`certify.sos.verify.verify`) accept it,
exactly as for the interior-point solvers. Otherwise (verification failed, inaccurate, an
infeasibility claim, or its time box hit: SCS may iterate for minutes on an infeasible program) the program is re-solved by an interior-point method with the time left,
and that solve decides; infeasibility is only ever reported from an interior-point certificate.
SCS's time box is ``max(SCS_MIN_BOX, CVXOPT's estimated time)``, at most half the time limit.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import asdict, dataclass

import numpy as np

from .conic import ConicForm
from . import lowering
from .lowering import IPM_SOLVERS, check_solver
from .outcome import PROVED_SOLVERS

__all__ = ["SolverChoice", "choose_solver", "solve_with_portfolio", "size_problem", "CLARABEL_MAX_BLOCK",
           "CVXOPT_COST", "MAX_BYTES"]

CLARABEL_MAX_BLOCK = 30
"""Largest PSD block (rows) for which "auto" keeps Clarabel. Measured (2 cores, dense bound programs):
Clarabel / CVXOPT / SCS solver time at block 21: 19-34 / 27 / 9 ms; 28: 58-109 / 54 / 15 ms;
35: 240-320 / 120 / 32 ms; 84: 12.8 s / 1.0 s / 0.10 s; 126: (56 s) / 6.9 s / 0.16 s."""

CVXOPT_COST = 2.5e-9
"""Seconds per unit of m^3 + m * sum(n_b^3) (m: moment-form size, n_b: PSD block sizes): CVXOPT's
measured time is 1.2e-9 to 2.7e-9 times that on the dense and Lyapunov benchmark programs."""

CVXOPT_BYTES = 8.0
"""CVXOPT's memory is estimated as CVXOPT_BYTES * (m^2 + 2 m sum(n_b^2)) (the Schur complement and
the scaled moment columns): 0.54 GB for the 7-state quartic Lyapunov program, measured RSS 485 MB."""

CLARABEL_BYTES_PER_ROW2 = 56.0
"""Clarabel's memory per sum of svec(n_b)^2 over PSD blocks (its dense KKT blocks): measured 3 GB at
7,140 + 2 x 630 rows (quartic Lyapunov, 7 states) and 10 GB at 13,530 + 2 x 990 rows (8 states)."""

CVXOPT_MAX_SECONDS = 0.25
"""Above this estimated CVXOPT time "auto" goes first-order. Below it an interior-point method is
worth its time: it returns a central (strictly interior) solution, where SCS returns some point
of the optimal face, which changes downstream results (e.g. the region a certificate describes).
Was 1.0 s; lowered once an SCS solution could be proved cheaply (exact rounding with the fast PSD
proof): on the dense 84x84 program (estimate 0.9 s) CVXOPT took 1.5 s, SCS 0.15 s + 0.4 s exact."""

CLARABEL_COST = 3e-10
"""Clarabel's seconds per unit of sum(svec(n_b)^3) (its dense KKT blocks): measured 12.8 s on one 84 x 84
block (svec 3570) and 56-181 s on one 126 x 126 block (svec 8001), i.e. 1.1e-10 to 3.5e-10."""

SCS_BYTES_PER_NONZERO = 2048.0
"""SCS's memory per nonzero of the conic form's A (its factorisation of [I A'; A -I] and the cone
workspace): measured 13 MB (84 x 84 block, 7,141 nonzeros), 23 MB (126 x 126, 16,003), 22 MB and 37 MB
(quartic Lyapunov, 7 and 8 states: 25,354 and 45,674), i.e. 0.85-1.95 KB per nonzero."""

SDPA_BYTES, SDPA_COST_FACTOR = 8.0, 4.5
"""SDPA's memory is estimated as SDPA_BYTES * (m^2 + 10 sum(n_b^2)) (its Schur complement and a few dense
matrices per block; its child process peaked 60 MB above the parent on the 8-state quartic Lyapunov
program) and its time as SDPA_COST_FACTOR x CVXOPT's estimate: measured 1.8x (126 x 126) to 4.4x (84 x 84);
on the 7-state quartic Lyapunov program it failed after 94 s (CVXOPT: 14.8 s, SCS: 0.9 s)."""

MAX_BYTES = 6 * 2**30
"""Estimated solver memory the size guard allows (the machine has 24 GB, shared)."""

SCS_MIN_BOX = 2.0
"""Seconds SCS may always run before the interior-point method takes over; beyond that its box is
CVXOPT's estimated time (so a program SCS cannot solve costs at most about twice the IPM alone)."""


@dataclass(frozen=True)
class SolverChoice:
    """The solver used and why, with the shape figures the choice read."""

    solver: str
    backend: str
    reason: str
    requested: str  # "auto" or the solver asked for
    largest_block: int  # rows of the largest PSD block (0: none)
    psd_blocks: int
    psd_rows: int  # sum of svec(n) = n(n+1)/2 over PSD blocks: Clarabel's dense KKT rows
    equations: int  # zero-cone rows (coefficient identities)
    moment_size: int  # unknowns of the moment form: the Schur complement's order for CVXOPT
    columns: int  # Gram-form decision entries
    cvxopt_seconds: float  # estimated CVXOPT solve time (CVXOPT_COST model)
    cvxopt_bytes: float  # estimated CVXOPT memory
    clarabel_bytes: float  # estimated Clarabel memory
    clarabel_seconds: float = 0.0  # estimated Clarabel solve time (CLARABEL_COST model)
    scs_bytes: float = 0.0  # estimated SCS memory
    sdpa_bytes: float = 0.0  # estimated SDPA memory
    sdpa_seconds: float = 0.0  # estimated SDPA solve time

    def to_json(self) -> dict:
        return asdict(self)


def shape_of(form: ConicForm) -> dict:
    """The shape figures of ``form`` that the choice reads (see :class:`SolverChoice`)."""
    psd = [n for kind, n in form.cones if kind == "psd"]
    zero = sum(n for kind, n in form.cones if kind == "zero")
    # Moment-form size without building it: zero rows + cone rows that are not a pivot's own row
    # (:mod:`certify.sos.moment`), read off the union sparsity pattern.
    rows = form.indices
    cols = np.repeat(np.arange(form.nx), np.diff(form.indptr))
    in_cone = rows >= zero
    col_nnz = np.bincount(cols[in_cone], minlength=form.nx)
    row_nnz = np.bincount(rows[in_cone] - zero, minlength=form.nrows - zero)
    pivot_entry = in_cone & (col_nnz[cols] == 1)  # the one cone entry of a column with one cone entry
    pivots = int(np.count_nonzero(row_nnz[rows[pivot_entry] - zero] == 1))
    m = zero + (form.nrows - zero - pivots)
    rows = sum(n * (n + 1) // 2 for n in psd)
    cvxopt_seconds = CVXOPT_COST * (m**3 + m * sum(n**3 for n in psd))
    return {"largest_block": max(psd, default=0), "psd_blocks": len(psd), "psd_rows": rows, "equations": zero,
            "moment_size": m, "columns": form.nx,
            "cvxopt_seconds": cvxopt_seconds,
            "cvxopt_bytes": CVXOPT_BYTES * (m**2 + 2 * m * sum(n**2 for n in psd)),
            "clarabel_bytes": CLARABEL_BYTES_PER_ROW2 * sum((n * (n + 1) // 2) ** 2 for n in psd),
            "clarabel_seconds": CLARABEL_COST * sum((n * (n + 1) // 2) ** 3 for n in psd),
            "scs_bytes": SCS_BYTES_PER_NONZERO * form.indices.size,
            "sdpa_bytes": SDPA_BYTES * (m**2 + 10 * sum(n**2 for n in psd)),
            "sdpa_seconds": SDPA_COST_FACTOR * cvxopt_seconds}


def choose_solver(form: ConicForm, requested: str = "auto", backend: str | None = None,
                  options: dict | None = None) -> SolverChoice:
    """The solver for ``form``: ``requested`` when it names one, else by shape (module docstring)."""
    shape = shape_of(form)
    if requested != "auto":
        be = check_solver(requested, backend)
        return SolverChoice(requested, be, "requested", requested, **shape)
    if backend is not None:  # "auto" with a back end: only Clarabel has a choice of back ends
        return SolverChoice("clarabel", check_solver("clarabel", backend), f"backend {backend!r} requested", "auto",
                            **shape)
    n = shape["largest_block"]
    if options:
        return SolverChoice("clarabel", "clarabel", "solver options given (Clarabel settings)", "auto", **shape)
    if n <= CLARABEL_MAX_BLOCK:
        why = f"largest PSD block {n} <= {CLARABEL_MAX_BLOCK}: Clarabel's KKT system stays small"
        return SolverChoice("clarabel", "clarabel", why, "auto", **shape)
    if shape["cvxopt_seconds"] <= CVXOPT_MAX_SECONDS and shape["cvxopt_bytes"] <= MAX_BYTES:
        why = (f"largest PSD block {n} > {CLARABEL_MAX_BLOCK} and CVXOPT on the moment form (m = "
               f"{shape['moment_size']}) estimated {shape['cvxopt_seconds']:.2g} s <= {CVXOPT_MAX_SECONDS:g} s: an "
               "interior-point method whose m x m Schur complement is cheaper than Clarabel's "
               f"{shape['psd_rows']} dense KKT rows")
        return SolverChoice("cvxopt", "cvxopt", why, "auto", **shape)
    why = (f"largest PSD block {n} > {CLARABEL_MAX_BLOCK} and CVXOPT estimated {shape['cvxopt_seconds']:.2g} s > "
           f"{CVXOPT_MAX_SECONDS:g} s (moment form m = {shape['moment_size']}): first-order SCS (measured 10-200x "
           "faster there), verified, with an interior-point fallback")
    return SolverChoice("scs", "scs", why, "auto", **shape)


def fallback_ipm(choice: SolverChoice) -> str | None:
    """The interior-point method that polishes / decides after a first-order solve (None: none fits)."""
    if choice.largest_block <= CLARABEL_MAX_BLOCK and choice.clarabel_bytes <= MAX_BYTES:
        return "clarabel"
    if choice.cvxopt_bytes <= MAX_BYTES:
        return "cvxopt"
    return "clarabel" if choice.clarabel_bytes <= MAX_BYTES else None


def estimates(choice: SolverChoice) -> dict[str, tuple[float, float | None]]:
    """Per solver, (estimated bytes, estimated seconds or None when no time model is measured: SCS)."""
    return {"clarabel": (choice.clarabel_bytes, choice.clarabel_seconds),
            "cvxopt": (choice.cvxopt_bytes, choice.cvxopt_seconds),
            "scs": (choice.scs_bytes, None),
            "sdpa": (choice.sdpa_bytes, choice.sdpa_seconds)}


def size_problem(choice: SolverChoice) -> str | None:
    """Why ``choice``'s solver cannot take this program (estimated memory above MAX_BYTES), or None."""
    need = estimates(choice).get(choice.solver, (0.0, None))[0]
    if need <= MAX_BYTES:
        return None
    return (f"{choice.solver} would need about {_size(need)} (largest PSD block {choice.largest_block}, "
            f"{choice.psd_rows} PSD rows, moment size {choice.moment_size}), above {MAX_BYTES / 2**30:.0f} GB")


def fitting_solvers(choice: SolverChoice | None, available: tuple[str, ...]) -> str:
    """The solvers other than ``choice``'s whose estimated memory fits MAX_BYTES, fastest first, each with its
    estimated memory and time (all of them, described, when the program is not assembled yet)."""
    notes = {"scs": "first-order, verified, interior-point fallback", "cvxopt": "interior point, moment form",
             "clarabel": "interior point, Gram form", "sdpa": "interior point, Gram form, child process"}
    if choice is None:
        return " or ".join(f"solver={s!r} ({notes[s]})" for s in ("scs", "cvxopt") if s in available)
    fit = []
    # SCS first (no time model, but measured the fastest on every large program), then by estimated time
    for solver, (need, seconds) in sorted(estimates(choice).items(), key=lambda kv: (kv[1][1] is not None, kv[1][1] or 0)):
        if solver == choice.solver or solver not in available or need > MAX_BYTES:
            continue
        when = "" if seconds is None else f", ~{seconds:.2g} s"
        fit.append(f"solver={solver!r} (~{_size(need)}{when}; {notes[solver]})")
    return " or ".join(fit) if fit else "no solver here (every estimate is above the memory limit)"


def _size(nbytes: float) -> str:
    return f"{nbytes / 2**30:.1f} GB" if nbytes >= 2**30 else f"{nbytes / 2**20:.0f} MB"


FIRST_ORDER = ("scs",)
"""Solvers whose solve is time-boxed (scs_time_box) and whose margin re-solves are boxed (MARGIN_BOX_*)."""



PROOF_MARGINS = (1e-7, 1e-5)
"""Gram margins of the re-solve when an optimal solution sits on the boundary of the cone (every Gram
singular, no exact rounding): Q >= margin I moves it inside, where rounding keeps it PSD. A slightly
conservative program (its bound is lower by about the margin), whose certificate is a certificate of
the original one."""


MARGIN_BOX_MIN, MARGIN_BOX_FACTOR = 0.2, 10.0
"""A first-order margin re-solve may take max(MARGIN_BOX_MIN, MARGIN_BOX_FACTOR x the first solve's time)
seconds: with the margin the program is as easy as without it, or nearly infeasible, where SCS would
iterate up to its whole time box (measured 2 s per margin on a small program before the IPM took over)."""


def proven(result) -> bool:
    """Feasible with a proof: the float sound test passed or the exact rational certificate did."""
    from .result import FEASIBLE

    rep = result.verification
    return result.status == FEASIBLE and rep is not None and (rep.sound_passed or rep.level == "exact")


def _prove(prog, result, choice: SolverChoice, theta: np.ndarray, *, time_limit: float, verbose: bool, t0: float):
    """``result`` (an optimal solve whose float sound test failed, or a numerical-level pass) made a proof:
    the exact rounding of its solution; else the margin re-solve with the same solver while time is
    left. Returns a proven result, or ``result`` unchanged (with the attempts in its message)."""
    from .result import UNKNOWN, _exact_objective, _exact_rescue

    rep = result.verification
    if rep is None or proven(result):
        return result
    if result.status == "feasible":  # numerical-level pass: make_result ran no exact rescue
        rescued = _exact_rescue(prog, result._z, theta, rep)
        if rescued is not None:
            seconds = rescued[2].seconds
            timings = {**result.timings, "exact": seconds, "total": result.timings.get("total", 0.0) + seconds}
            exact = dataclasses.replace(result, verification=rescued[1], timings=timings, message=result.message.replace(
                "(numerical)", "(exact: the float sound test failed, the rounded rational certificate passed)"),
                objective=_exact_objective(prog, rescued[0], result.objective),
                _exact={"section": rescued[0], "report": rescued[2]})
            return exact
    notes = []
    for margin in PROOF_MARGINS:
        left = time_limit - (time.perf_counter() - t0)
        if left <= 0 or (choice.solver == "cvxopt" and choice.cvxopt_seconds > left):
            notes.append(f"no time left for the margin {margin:g} re-solve")
            break
        if choice.solver in FIRST_ORDER:  # a first-order re-solve gets a box scaled by the first solve
            left = min(left, max(MARGIN_BOX_MIN, MARGIN_BOX_FACTOR * result.solve_time))
        retry = _margin_solve(prog, choice, theta, margin, left, verbose, t0)
        if proven(retry):
            return retry.with_message(f"{retry.message}; proof after a re-solve with Gram margin {margin:g} "
                                      f"(the plain {choice.solver} solution: {result.message})")
        notes.append(f"margin {margin:g}: {retry.status} ({retry.message})")
        if retry.status != "feasible" and retry.status != UNKNOWN:
            break  # a margin that makes the program infeasible: a larger one will not help
    return result.with_message(f"{result.message}; no proof from the {choice.solver} solution ("
                               + "; ".join(notes) + ")")


def _margin_solve(prog, choice: SolverChoice, theta: np.ndarray, margin: float, left: float, verbose: bool, t0: float):
    """One solve of ``prog`` with every absorbing Gram >= ``margin`` I, by ``choice``'s solver; the
    program's blocks, version and compiled form are restored afterwards."""
    from .lowering import compile_program
    from .result import make_result

    blocks, version, compiled = list(prog._blocks), prog._version, prog._compiled
    try:
        prog._blocks = [dataclasses.replace(b, margin=max(b.margin, margin)) if b.role == "absorbing" else b
                        for b in blocks]
        prog._version = -1 - version  # a version no real state has: a fresh compile
        # the margin holds on the face the identities force (facial.py): rows forced to 0 cannot be >= margin
        comp = prog._compiled = compile_program(prog, "clarabel", "clarabel", face_margins=True)
        comp.solver = comp.backend = ""
        lowering.select(comp, choice.solver, None)
        limit = scs_time_box(choice, left) if choice.solver in FIRST_ORDER else left
        out = lowering.run_solver(comp, theta, time_limit=limit, verbose=verbose,
                                  options=_solver_options(choice, choice.solver, limit, {}))
        why = dataclasses.replace(choice, reason=choice.reason + f"; re-solved with Gram margin {margin:g} for a proof")
        return make_result(prog, out, theta, time.perf_counter() - t0, why)
    finally:
        prog._blocks, prog._version, prog._compiled = blocks, version, compiled


CVXOPT_ITERATIONS = 12
"""Typical CVXOPT iteration count on the benchmark programs (9-13): its per-iteration time estimate is
cvxopt_seconds / CVXOPT_ITERATIONS, and the time left buys that many iterations (CVXOPT has no time limit)."""


def _solver_options(choice: SolverChoice, solver: str, left: float, options: dict) -> dict:
    """``options``, plus for CVXOPT an iteration cap that keeps it near the time left."""
    if solver != "cvxopt" or "maxiters" in options:
        return options
    per_iteration = max(choice.cvxopt_seconds / CVXOPT_ITERATIONS, 1e-4)
    return {**options, "maxiters": int(min(100, max(4, left / per_iteration)))}


def scs_time_box(choice: SolverChoice, time_limit: float) -> float:
    """SCS's time limit inside the portfolio (see SCS_MIN_BOX); at most half the time limit."""
    return min(0.5 * time_limit, max(SCS_MIN_BOX, choice.cvxopt_seconds))


def solve_with_portfolio(prog, comp, choice: SolverChoice, theta: np.ndarray, *, time_limit: float, verbose: bool,
                         options: dict, t0: float):
    """Run the chosen solver; after a first-order solve that is not verified feasible (or, under "auto", a
    numerical failure of CVXOPT) let an interior-point method decide. timings["first_solver"]: the first
    solver's time when a second one ran."""
    from .result import FEASIBLE, make_result

    # SCS (first-order) and SDPA (no infeasibility certificate): a candidate only, an IPM decides otherwise
    first_order = choice.solver not in IPM_SOLVERS
    limit = scs_time_box(choice, time_limit) if choice.solver in FIRST_ORDER else time_limit
    lowering.select(comp, choice.solver, choice.backend)
    out = lowering.run_solver(comp, theta, time_limit=limit, verbose=verbose,
                              options=_solver_options(choice, choice.solver, limit, options))
    result = make_result(prog, out, theta, time.perf_counter() - t0, choice)
    if result.status == FEASIBLE and (not first_order or proven(result)):
        return result
    if choice.solver in PROVED_SOLVERS:
        result = _prove(prog, result, choice, theta, time_limit=time_limit, verbose=verbose, t0=t0)
        if proven(result) or (result.status == FEASIBLE and not first_order):
            return result
    if not first_order:
        # "auto" only: CVXOPT failing numerically (not a limit, not a verdict) hands over to Clarabel
        if not (choice.requested == "auto" and choice.solver == "cvxopt" and out.cvx_status == "solver_error"
                and choice.clarabel_bytes <= MAX_BYTES):
            return result
        ipm = "clarabel"
    else:
        ipm = fallback_ipm(choice)
    left = time_limit - (time.perf_counter() - t0)
    note = f"{choice.solver}: {result.status} ({result.solver_status}: {result.message})"
    if ipm is None:
        return result.with_message(f"{note}; no interior-point method fits this program's size for the fallback",
                                   first_solver=out.solver_time)
    if left <= 0:
        return result.with_message(f"{note}; no time left for an interior-point solve")
    if ipm == "cvxopt" and choice.cvxopt_seconds > 2 * left:
        return result.with_message(f"{note}; CVXOPT's estimated {choice.cvxopt_seconds:.3g} s exceed the "
                                   f"{left:.3g} s left (time limit of {time_limit:g} s)", first_solver=out.solver_time)
    lowering.select(comp, ipm, None)
    out2 = lowering.run_solver(comp, theta, time_limit=left, verbose=verbose,
                               options=_solver_options(choice, ipm, left, {}))
    polished = dataclasses.replace(choice, solver=ipm, backend=comp.backend,
                                   reason=choice.reason + f"; {note}; re-solved with {ipm}")
    second = make_result(prog, out2, theta, time.perf_counter() - t0, polished)
    return second.with_message(f"{second.message} ({ipm}, after {note})", first_solver=out.solver_time)
