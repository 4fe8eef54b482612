"""Benchmark of certify.sos (every solver of its portfolio) against SumOfSquares.py (picos) and a naive
sympy + cvxpy formulation.

Run from the repository root:  python -m benchmarks.bench_sos  [--quick] [--out PATH]
(``--out``: write the section to PATH instead of results/benchmarks.md, e.g. a run on a loaded machine)

Same programs for every engine. Times in seconds: build = from symbolic data to a solver-ready
problem (for cvxpy engines including cvxpy compilation), solve = solver's own time, total =
wall time of build + solve (+ certify.sos post-processing and verification). certify runs once
per solver (``solver="clarabel"``, ``"cvxopt"``, ``"scs"``, ``"sdpa"`` when sdpa-python is installed) and with the automatic choice
(``"auto"``, the default). SumOfSquares.py runs on picos with CVXOPT (picos has no Clarabel
interface); the naive formulation uses Clarabel. A second table times the three solvers on
dense single-block programs of growing size: the measurements behind the automatic choice's
thresholds (certify/sos/portfolio.py).
"""

from __future__ import annotations

import gc
import sys
import time
from pathlib import Path

import cvxpy as cp
import numpy as np
import sympy as sp

from benchmarks._report import machine_line, write_section
from certify.sos import Polynomial, ProgramFamily, SOSProgram
from certify.sos.basis import monomials
from certify.sos.sdpa import sdpa_available

# --------------------------------------------------------------------------- program definitions
# Each case: symbols, a list of ("sos", expr) constraints in sympy with decision polynomials given
# by specs, and an objective scalar to maximise (or None).


def case_lyapunov():
    x1, x2, x3 = xs = sp.symbols("x1 x2 x3")
    f = [-x1 - x1**3 + x2 * x3 + x2**2, -x2 - x2**3 - x1 * x3 - x1 * x2, -x3 - x3**3]
    return {"name": "3-state quartic Lyapunov", "xs": xs, "f": f, "kind": "lyap"}


def case_motzkin():
    x, y = xs = sp.symbols("x y")
    m = x**4 * y**2 + x**2 * y**4 - 3 * x**2 * y**2 + 1
    return {"name": "Motzkin x (x^2+y^2+1), max gamma", "xs": xs, "p": m, "mult": x**2 + y**2 + 1, "kind": "bound_mult"}


def case_roa():
    x, y = xs = sp.symbols("x y")
    f = [-y, x + (x**2 - 1) * y]  # time-reversed Van der Pol
    v = 1.5 * x**2 - x * y + y**2  # Lyapunov function of the linearisation (A'P + PA = -I)
    return {"name": "region of attraction (Van der Pol), max gamma", "xs": xs, "f": f, "V": v, "kind": "roa"}


def case_large():
    xs = sp.symbols("x1 x2 x3")
    rng = np.random.default_rng(0)
    base = (1 + sum(s**2 for s in xs)) ** 6
    mons = monomials(3, 11)
    coefs = rng.normal(scale=0.3, size=mons.shape[0])
    pert = sum(float(c) * sp.Mul(*[s**int(e) for s, e in zip(xs, row)]) for c, row in zip(coefs, mons))
    return {"name": "large: degree-12 bound, 3 vars (84x84 Gram, 7056 entries)", "xs": xs, "p": sp.expand(base + pert), "kind": "bound"}


def case_large_even():
    xs = sp.symbols("x1 x2 x3")
    rng = np.random.default_rng(1)
    base = (1 + sum(s**2 for s in xs)) ** 6
    mons = 2 * monomials(3, 5)  # even exponents only: sign-symmetric in every variable
    coefs = rng.normal(scale=0.3, size=mons.shape[0])
    pert = sum(float(c) * sp.Mul(*[s**int(e) for s, e in zip(xs, row)]) for c, row in zip(coefs, mons))
    return {"name": "large even: degree-12 bound, 3 vars (nominal 84x84 Gram, 7056 entries; sign symmetry splits it)",
            "xs": xs, "p": sp.expand(base + pert), "kind": "bound"}


def case_large126():
    xs = sp.symbols("x1:6")
    rng = np.random.default_rng(2)
    base = (1 + sum(s**2 for s in xs)) ** 4
    mons = monomials(5, 7)
    coefs = rng.normal(scale=0.3, size=mons.shape[0])
    pert = sum(float(c) * sp.Mul(*[s**int(e) for s, e in zip(xs, row)]) for c, row in zip(coefs, mons))
    return {"name": "large: degree-8 bound, 5 vars (126x126 Gram, 15876 entries)", "xs": xs, "p": sp.expand(base + pert),
            "kind": "bound", "naive": False, "sos_timeout": 240.0}


def case_roa_top():
    case = case_roa()
    case.update(name="region of attraction, degree-4 multiplier, its quartic part fixed at 0 by 5 equalities (the same "
                     "program for every engine; post-processing regression)", kind="roa_top")
    return case


def best_of(fn, case, repeats, **kwargs):
    """Run ``fn(case)`` ``repeats`` times and keep the fastest, for every engine alike.

    Timed as :mod:`timeit` times: one garbage collection before the series, the collector off during the timed
    runs when there are several (so no collection of what earlier engines left, picos and sympy objects by the
    million, lands in a timed run). Not a collection before each run: it walks every object of the process and
    leaves the caches cold for the run that follows, a fixed cost that weighs on millisecond programs only
    (measured on the Van der Pol program, best of 9, median of 7 series: certify 2.07 ms without it, 3.64 ms with
    it; SumOfSquares.py 31.1 and 32.2 ms). One run of a large program keeps the collector on: it is part of a
    seconds-long run's cost, and its garbage would otherwise stay for the whole run. Several runs start with one
    untimed run of the same program (a series that followed another engine's once came out 1.5x slower than the
    same solver's later series: 19.8 ms against 13.4 ms on the 3-state Lyapunov program)."""
    gc.collect()
    runs = []
    if repeats > 1:
        fn(case, **kwargs)
        gc.disable()
    try:
        for _ in range(repeats):
            runs.append(fn(case, **kwargs))
    finally:
        gc.enable()
    return min(runs, key=lambda r: r["total"])


# --------------------------------------------------------------------------- certify.sos
def proof_of(r) -> str:
    """"sound" (the float sound test passed), "exact" (the exact rational certificate did) or "not sound"."""
    rep = r.verification
    if rep is None:
        return "-"
    return "sound" if rep.sound_passed else "exact" if rep.level == "exact" else "not sound"


def run_certify(case, solver="auto"):
    t0 = time.perf_counter()
    names = tuple(str(s) for s in case["xs"])
    prog = SOSProgram(names, verification="numerical")
    X = Polynomial.variables_of(names)
    obj = None
    kind = case["kind"]
    if kind == "lyap":
        f = [Polynomial.from_sympy(fi, case["xs"]) for fi in case["f"]]
        v = prog.free_poly(4, min_degree=2)
        n2 = sum((xi**2 for xi in X), Polynomial.constant(0, names))
        prog.add_sos(v - 0.01 * n2)
        prog.add_sos(-Polynomial.sum([v.diff(i) * fi for i, fi in enumerate(f)], names) - 0.01 * n2)
    elif kind in ("bound", "bound_mult"):
        p = Polynomial.from_sympy(case["p"], case["xs"])
        obj = prog.scalar("gamma")
        mult = Polynomial.from_sympy(case["mult"], case["xs"]) if kind == "bound_mult" else 1.0
        prog.add_sos((p - obj) * mult)
        prog.maximize(obj)
    elif kind in ("roa", "roa_top"):
        f = [Polynomial.from_sympy(fi, case["xs"]) for fi in case["f"]]
        v = Polynomial.from_sympy(case["V"], case["xs"])
        vdot = Polynomial.sum([v.diff(i) * fi for i, fi in enumerate(f)], names)
        obj = prog.scalar("gamma")
        s, _ = prog.sos_poly(2 if kind == "roa" else 4)
        if kind == "roa_top":  # the coefficient of x^a y^(4-a) of s, as a 4th derivative at 0, is 0
            for a in range(5):
                d = s
                for var, times in ((names[0], a), (names[1], 4 - a)):
                    for _ in range(times):
                        d = d.diff(var)
                prog.add_equal(d.subs({n: 0.0 for n in names}), Polynomial.zero(names))
        l2 = sum((xi**2 for xi in X), Polynomial.constant(0, names))
        prog.add_sos((v - obj) * l2 - s * vdot)
        prog.maximize(obj)
    t_model = time.perf_counter() - t0
    r = prog.solve(time_limit=300, solver=solver)
    total = time.perf_counter() - t0
    proof, post_exact = proof_of(r), None
    if r.status == "feasible" and proof == "not sound":  # a numerical-level pass: can the exact rounding prove it?
        t1 = time.perf_counter()
        proof = "exact (post hoc)" if r.exact_certificate() is not None else "not sound"
        post_exact = time.perf_counter() - t1
    return {
        "solver": r.solver_choice.solver if r.solver_choice else solver,
        "largest": max((b.size for b in prog.blocks), default=0),
        "build": t_model + r.build_time,
        "solve": r.solve_time,
        "total": total,
        "objective": r.objective,
        "status": r.status,
        "gram_entries": sum(b.size**2 for b in prog.blocks),
        "proof": proof,
        "post_exact": post_exact,
        "prog": prog,
        "result": r,
    }


# --------------------------------------------------------------------------- shared sympy model
def sympy_model(case, poly_var):
    """(list of sympy SOS expressions, objective symbol or None, extra SOS-constrained exprs, symbols fixed at 0).

    The same program as :func:`run_certify` builds: for roa_top the multiplier s has degree 4 with every
    coefficient of its quartic part a decision variable fixed at 0 by an equality constraint."""
    xs = case["xs"]
    kind = case["kind"]
    if kind == "lyap":
        v = poly_var("V", xs, 4, 2)
        n2 = sum(s**2 for s in xs)
        vdot = sum(sp.diff(v, s) * fi for s, fi in zip(xs, case["f"]))
        return [sp.expand(v - 0.01 * n2), sp.expand(-vdot - 0.01 * n2)], None, [], []
    g = sp.Symbol("gamma")
    if kind == "bound":
        return [sp.expand(case["p"] - g)], g, [], []
    if kind == "bound_mult":
        return [sp.expand((case["p"] - g) * case["mult"])], g, [], []
    v = case["V"]
    vdot = sp.expand(sum(sp.diff(v, s) * fi for s, fi in zip(xs, case["f"])))
    s = poly_var("s", xs, 2 if kind == "roa" else 4, 0)
    zero = [] if kind == "roa" else _top_coefficients(s, xs, 4)
    return [sp.expand((v - g) * sum(t**2 for t in xs) - s * vdot)], g, [s], zero


def _top_coefficients(poly, xs, degree):
    """The coefficient symbols of ``poly``'s terms of total degree ``degree`` (a linear form in them)."""
    p = sp.Poly(poly, *xs)
    return [c for m, c in p.terms() if sum(m) == degree]


def _coef_poly(prefix, xs, deg, mindeg):
    mons = monomials(len(xs), deg, mindeg)
    cs = sp.symbols(f"{prefix}_0:{mons.shape[0]}")
    return sum(c * sp.Mul(*[s**int(e) for s, e in zip(xs, row)]) for c, row in zip(cs, mons))


# --------------------------------------------------------------------------- SumOfSquares.py
def run_sumofsquares(case):
    from SumOfSquares import SOSProblem

    t0 = time.perf_counter()
    exprs, g, extra, zero = sympy_model(case, _coef_poly)
    prob = SOSProblem()
    for e in exprs + extra:
        prob.add_sos_constraint(e, list(case["xs"]), sparse=True)
    for c in zero:
        prob.add_constraint(prob.sym_to_var(c) == 0)
    if g is not None:
        prob.set_objective("max", prob.sym_to_var(g))
    t_build = time.perf_counter() - t0
    sol = prob.solve(solver="cvxopt")
    total = time.perf_counter() - t0
    solve = float(getattr(sol, "searchTime", None) or (total - t_build))
    return {"build": t_build, "solve": solve, "total": total, "objective": prob.value if g is not None else None,
            "status": str(sol.claimedStatus)}


def _sumofsquares_child(case, queue):
    out = run_sumofsquares(case)
    queue.put({k: out[k] for k in ("build", "solve", "total", "objective", "status")})


def run_sumofsquares_bounded(case, timeout: float):
    """run_sumofsquares in a child process, stopped after ``timeout`` s (then total = timeout, a lower bound)."""
    import multiprocessing as mp

    ctx = mp.get_context("fork")
    queue = ctx.Queue()
    child = ctx.Process(target=_sumofsquares_child, args=(case, queue))
    t0 = time.perf_counter()
    child.start()
    child.join(timeout)
    if child.is_alive():
        child.terminate()
        child.join()
        return {"build": float("nan"), "solve": float("nan"), "total": time.perf_counter() - t0, "objective": None,
                "status": f"stopped after {timeout:.0f} s (not finished)", "timed_out": True}
    return queue.get()


# --------------------------------------------------------------------------- naive cvxpy
def run_naive(case):
    """Full half-degree basis, m'Qm expanded by sympy, one cvxpy equality per monomial."""
    t0 = time.perf_counter()
    xs = case["xs"]
    exprs, g, extra, zero = sympy_model(case, _coef_poly)
    dec = {}

    def var_of(sym):
        if sym not in dec:
            dec[sym] = cp.Variable(name=str(sym))
        return dec[sym]

    cons = []
    for e in exprs + extra:
        poly = sp.Poly(e, *xs)
        half = monomials(len(xs), poly.total_degree() // 2)
        m = sp.Matrix([sp.Mul(*[s**int(k) for s, k in zip(xs, row)]) for row in half])
        n = len(m)
        qs = sp.Matrix(n, n, lambda i, j: sp.Symbol(f"q{len(cons)}_{min(i, j)}_{max(i, j)}"))
        Q = cp.Variable((n, n), PSD=True)
        for i in range(n):
            for j in range(i, n):
                dec[qs[i, j]] = Q[i, j]
        diff = sp.Poly(sp.expand(e - (m.T * qs * m)[0, 0]), *xs)
        for coef in diff.coeffs():
            terms = []
            const = 0.0
            for sym, c in sp.expand(coef).as_coefficients_dict().items():
                if sym == 1:
                    const += float(c)
                else:
                    terms.append(float(c) * var_of(sym))
            cons.append(sum(terms) + const == 0)
    cons += [var_of(c) == 0 for c in zero]
    objective = cp.Maximize(var_of(g)) if g is not None else cp.Minimize(0)
    prob = cp.Problem(objective, cons)
    prob.get_problem_data(cp.CLARABEL)  # compile, counted as build
    t_build = time.perf_counter() - t0
    prob.solve(solver=cp.CLARABEL)
    total = time.perf_counter() - t0
    return {"build": t_build, "solve": prob.solver_stats.solve_time, "total": total,
            "objective": prob.value if g is not None else None, "status": prob.status}


def resolve_ratio(case, values):
    """Re-solve cost of a parameterised program: total wall per re-solve / solver time (automatic choice)."""
    names = tuple(str(s) for s in case["xs"])
    p = Polynomial.from_sympy(case["p"], case["xs"])
    prog = SOSProgram(names, verification="numerical")
    gam = prog.parameter("gamma", values[0])
    prog.add_sos(p - gam)
    prog.solve(time_limit=300)
    ratios = []
    for v in values[1:]:
        prog.set_parameters(gamma=v)
        t = time.perf_counter()
        r = prog.solve(time_limit=300)
        ratios.append(((time.perf_counter() - t), r.solve_time, r.timings["compile"], r.solver_choice.solver, r.status))
    return ratios


FAMILY_LEVELS = [0.0, 0.5, 0.75, 0.9, 1.0, 0.95, 1.02, 1.03, 1.035, 1.036]
"""Levels of the family benchmark: a bisection-like sequence approaching the optimum of dense_bound(3, 6)
from below (the last steps, within 1e-3 of it, are where a cold SCS start needs the most iterations)."""


def family_rows(case) -> dict:
    """ProgramFamily cold and warm over FAMILY_LEVELS on the dense 84x84 program (gamma a parameter)."""
    out = {}
    for warm in (False, True):
        prog = dense_bound(3, 6, parameter=True)
        fam = ProgramFamily(prog, solver="scs", time_limit=120, warm_start=warm)
        for level in FAMILY_LEVELS:
            fam.solve(gamma=level)
        out[warm] = fam
        print("family", "warm" if warm else "cold", fam.timings(), flush=True)
    return out


SMALL_REPEATS = 9
SOLVERS = ("clarabel", "cvxopt", "scs") + (("sdpa",) if sdpa_available() else ()) + ("auto",)
DIRECT = SOLVERS[:-1]


def dense_bound(nvars: int, half_degree: int, seed: int = 0, parameter: bool = False) -> SOSProgram:
    """max gamma s.t. (1 + |x|^2)^d + (random terms of degree < 2d) - gamma SOS: one dense Gram block
    (with ``parameter``: gamma a program parameter, a feasibility program per level)."""
    names = tuple(f"x{i}" for i in range(nvars))
    xs = Polynomial.variables_of(names)
    base = Polynomial.constant(1.0, names) + sum((v * v for v in xs), Polynomial.zero(names))
    mons = monomials(nvars, 2 * half_degree - 1)
    pert = Polynomial.from_terms(mons, np.random.default_rng(seed).normal(scale=0.3, size=mons.shape[0]), names)
    prog = SOSProgram(names, verification="numerical")
    g = prog.parameter("gamma", 0.0) if parameter else prog.scalar("g")
    prog.add_sos(base**half_degree + pert - g)
    if not parameter:
        prog.maximize(g)
    return prog


CROSSOVER = [(2, 5), (2, 6), (2, 7), (2, 8), (2, 10), (4, 4)]


def crossover_rows():
    """Solver time of Clarabel / CVXOPT / SCS on dense single-block programs, and CVXOPT's estimate."""
    rows = []
    for nv, d in CROSSOVER:
        row = {"nv": nv, "d": d}
        for solver in DIRECT:
            prog = dense_bound(nv, d)
            r = prog.solve(time_limit=300, solver=solver)
            row[solver] = (r.solve_time, r.status, r.objective)
            row["choice"] = r.solver_choice
        row["auto"] = dense_bound(nv, d).solve(time_limit=300).solver_choice.solver
        rows.append(row)
        print("crossover", nv, d, {k: v for k, v in row.items() if k != "choice"}, flush=True)
    return rows


def clarabel_factorizations(case):
    """Clarabel's solver time with each of its direct_solve_method settings on one program."""
    out = {}
    for method in ("faer", "qdldl"):
        names = tuple(str(v) for v in case["xs"])
        prog = SOSProgram(names, verification="numerical")
        g = prog.scalar("gamma")
        prog.add_sos(Polynomial.from_sympy(case["p"], case["xs"]) - g)
        prog.maximize(g)
        r = prog.solve(time_limit=300, solver="clarabel", direct_solve_method=method)
        out[method] = (r.solve_time, r.status, r.objective)
        print("factorization", method, out[method], flush=True)
    return out


def rel(a, b):
    if a is None or b is None:
        return None
    return abs(a - b) / max(1.0, abs(b))


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    quick = "--quick" in argv
    out = Path(argv[argv.index("--out") + 1]) if "--out" in argv else None  # a scratch copy (loaded runs)
    cases = [case_lyapunov(), case_motzkin(), case_roa(), case_roa_top()] + (
        [] if quick else [case_large_even(), case_large(), case_large126()])
    for fn in (run_certify, run_sumofsquares, run_naive):  # warm-up: imports, BLAS threads, caches
        fn(case_motzkin())
    for solver in DIRECT:
        run_certify(case_motzkin(), solver=solver)
    rows = []
    for case in cases:
        large = case["name"].startswith("large")
        reps = 1 if large else SMALL_REPEATS
        ours = {solver: best_of(run_certify, case, reps, solver=solver) for solver in SOLVERS}
        sos = (run_sumofsquares_bounded(case, case["sos_timeout"]) if "sos_timeout" in case
               else best_of(run_sumofsquares, case, reps))
        naive = best_of(run_naive, case, reps) if case.get("naive", True) else None
        rows.append((case, ours, sos, naive))
        print(case["name"], {k: (v["total"], v["status"], v["objective"]) for k, v in ours.items()},
              (sos["total"], sos["objective"]), None if naive is None else (naive["total"], naive["objective"]), flush=True)
    cross = [] if quick else crossover_rows()

    lines = ["## certify.sos (SOS engine)", "", machine_line(), "",
             "Times in seconds, every solver of certify's portfolio side by side, SumOfSquares.py and the naive "
             "formulation measured in the same run. certify: build = model (polynomials, bases, Gram blocks) + "
             "conic-form assembly, solve = the solver's own time, total = wall incl. post-processing and "
             "verification (and, for SCS, the interior-point fallback when its solution did not verify). 'auto' is "
             "the default `solver=\"auto\"`; the solver it ran is in brackets. SumOfSquares.py 1.3 runs on picos "
             "with CVXOPT (no Clarabel in picos); the naive formulation (sympy-expanded coefficient matching, one "
             "cvxpy constraint per monomial) uses Clarabel. Objective agreement: |obj - obj_SoS.py| / max(1, "
             "|obj_SoS.py|). Every engine solves the same program: on the degree-4 multiplier row SumOfSquares.py and "
             "the naive formulation also get s of degree 4 (a 6x6 Gram) with its five quartic coefficients fixed at 0 by "
             "equality constraints, as certify does (before issue 17's fairness fix they got the equivalent reduced "
             "program, s of degree 2, so that row compared unequal programs). Every engine is warmed up once; small "
             "programs: best of "
             f"{SMALL_REPEATS} runs per engine, timed as timeit times (one garbage collection before each engine's "
             "series after one untimed run, the collector off during its runs; before issue 17's last step a collection before every run "
             "left the caches cold, which added about 1.4 ms to certify's millisecond rows and about 1 ms to "
             "SumOfSquares.py's); large programs: one run, collector on. Other jobs may share the 2 cores (the load "
             "average above says how much), so small-program times are noisy (a few tenths of a ms). certify.sos runs with verification='numerical' here "
             "(objectives at the optimum are on the boundary of the SOS cone); the proof column says what proves the "
             "row's certificate: 'sound' (the strict floating-point test), 'exact' (the exact rational certificate: "
             "rounding, projection, exact PSD test), 'exact (post hoc)' (a numerical-level pass of Clarabel or CVXOPT "
             "that the exact rounding, tried after the solve, proves; its time is the 'post-hoc exact' column, not in "
             "total) or 'not sound' (a numerical-tolerance pass only; the post-hoc rounding failed: a boundary "
             "solution). "
             "An SCS, CVXOPT or SDPA solution is only accepted with a proof (the exact rounding, else a re-solve with "
             "a Gram margin, whose bound is lower by about the margin), else an interior-point method decides (for "
             "SCS and SDPA: Clarabel or CVXOPT; 'sdpa -> clarabel' in the solver column). SDPA (sdpa-python) runs "
             "in a child process: its times include the fork (tens of ms).",
             "",
             "| program | certify solver | status (proof) | build | solve | total | post-hoc exact | SoS.py total "
             "| naive total | SoS.py / certify | obj. agreement with SoS.py |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    fmt = lambda v: "n/a (feasibility)" if v is None else (f"{v:.1e}" + (" ok" if v <= 1e-6 else " >1e-6"))
    for case, ours, s, n in rows:
        for solver in SOLVERS:
            o = ours[solver]
            label = f"auto ({o['solver']})" if solver == "auto" else solver + ("" if o["solver"] == solver else f" -> {o['solver']}")
            lines.append(
                f"| {case['name']} | {label} | {o['status']} ({o['proof']}) | {o['build']:.4f} "
                f"| {o['solve']:.4f} | {o['total']:.4f} | {'-' if o['post_exact'] is None else format(o['post_exact'], '.4f')} | {s['total']:.3f} | {'-' if n is None else format(n['total'], '.3f')} "
                f"| {'>' if s.get('timed_out') else ''}{s['total'] / o['total']:.1f}x "
                f"| {fmt(rel(o['objective'], s['objective'])) if not s.get('timed_out') else 'n/a (SoS.py stopped)'} |")
    lines.append("")
    lines.append("SumOfSquares.py / naive statuses: " + "; ".join(
        f"{c['name']}: {s['status']} / {'-' if n is None else n['status']}" for c, _, s, n in rows))
    if not quick:
        lines += ["", "Targets (issue 17), automatic choice: "]
        for case, ours, s, _ in rows:
            a = ours["auto"]
            lines.append(f"- {case['name']}: SoS.py / certify = {'>' if s.get('timed_out') else ''}{s['total'] / a['total']:.1f}x "
                         f"({'met' if s['total'] / a['total'] >= 10 else 'MISSED'} >= 10x), total {a['total']:.2f} s, "
                         f"build / solve = {a['build'] / max(a['solve'], 1e-9):.2f}")
        big = next((r for r in rows if r[0]["name"].startswith("large: degree-8")), None)
        if big:
            lines.append(f"- 126x126 program under 2 s: {big[1]['auto']['total']:.2f} s "
                         f"({'met' if big[1]['auto']['total'] < 2 else 'MISSED'})")
        lines += ["", "### Solver crossover (dense single-block bound programs; the automatic choice's thresholds)", "",
                  "| variables, degree | largest block | equations m | Clarabel solve | CVXOPT solve | CVXOPT estimate "
                  "| SCS solve | SDPA solve | SDPA estimate | auto picks | objectives agree (max rel.) |",
                  "|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in cross:
            c = r["choice"]
            objs = [r[k][2] for k in DIRECT if r[k][2] is not None]
            spread = (max(objs) - min(objs)) / max(1.0, abs(objs[0])) if objs else float("nan")
            sdpa = f"{r['sdpa'][0]:.3f} | {c.sdpa_seconds:.3f}" if "sdpa" in r else "- | -"
            lines.append(f"| {r['nv']}, {2 * r['d']} | {c.largest_block} | {c.moment_size} | {r['clarabel'][0]:.3f} "
                         f"| {r['cvxopt'][0]:.3f} | {c.cvxopt_seconds:.3f} | {r['scs'][0]:.3f} | {sdpa} | {r['auto']} "
                         f"| {spread:.1e} |")
        case = next(c for c, *_ in rows if c["name"].startswith("large: degree-12"))
        fac = clarabel_factorizations(case)
        lines += ["", "Clarabel's factorizations on the dense 84x84 program (`direct_solve_method`): "
                  + ", ".join(f"{m}: {t:.1f} s ({st})" for m, (t, st, _) in fac.items())]
        lines += ["", "### Program family: a level bisection on the dense 84x84 program (gamma a parameter, "
                  "`certify.sos.ProgramFamily`, SCS)", "",
                  "Same levels cold (every SCS solve from scratch) and warm (from the family's last SCS solution; "
                  "SCS's factorisation of A kept, since gamma enters only b). Wall = set_parameters + solve + "
                  "post-processing + verification (+ the interior-point fallback when SCS's solution did not verify).",
                  "", "| level gamma | status | cold wall | cold solver | warm wall | warm solver | warm started |",
                  "|---|---|---|---|---|---|---|"]
        fams = family_rows(case)
        for a, b in zip(fams[False].history, fams[True].history):
            lines.append(f"| {a.values['gamma']:g} | {a.status} / {b.status} ({a.solver} / {b.solver}) | {a.wall:.3f} "
                         f"| {a.solver_time:.3f} | {b.wall:.3f} | {b.solver_time:.3f} | {'yes' if b.warm else 'no'} |")
        for warm in (False, True):
            t = fams[warm].timings()
            lines.append(f"\n{'Warm' if warm else 'Cold'}: first solve {t['first_wall']:.3f} s, mean re-solve "
                         f"{t['resolve_wall']:.3f} s, re-solve / first solve = {t['resolve_over_first']:.2f}; total "
                         f"{sum(h.wall for h in fams[warm].history):.2f} s.")
        rr = resolve_ratio(case, [-10.0, -20.0, -30.0, -40.0])
        lines += ["", "Parameter re-solve (dense 84x84 program, gamma a program parameter, no rebuild, automatic choice): "
                  + ", ".join(f"{sv}: wall {w:.3f} s / solver {s:.3f} s = {w / s:.2f}x (parameter application "
                              f"{c * 1e3:.1f} ms, {st})" for w, s, c, sv, st in rr)]
    text = "\n".join(lines)
    write_section("sos", text, **({"path": out} if out else {}))
    print(text)


if __name__ == "__main__":
    main()
