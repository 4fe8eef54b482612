"""Benchmark of certify.sos against SumOfSquares.py (picos) and a naive sympy + cvxpy formulation.

Run from the repository root:  python -m benchmarks.bench_sos  [--quick]

Same programs for every engine. Times in seconds: build = from symbolic data to a solver-ready
problem (for cvxpy engines including cvxpy compilation), solve = solver's own time, total =
wall time of build + solve (+ certify.sos post-processing and verification). SumOfSquares.py
runs on picos with CVXOPT (picos has no Clarabel interface); the other two use Clarabel.
"""

from __future__ import annotations

import sys
import time

import cvxpy as cp
import numpy as np
import sympy as sp

from benchmarks._report import machine_line, write_section
from certify.sos import Polynomial, SOSProgram
from certify.sos.basis import monomials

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


def best_of(fn, case, repeats, **kwargs):
    """Run ``fn(case)`` ``repeats`` times and keep the fastest (warm caches for every engine alike)."""
    runs = [fn(case, **kwargs) for _ in range(repeats)]
    return min(runs, key=lambda r: r["total"])


# --------------------------------------------------------------------------- certify.sos
def run_certify(case, backend="clarabel"):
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
    elif kind == "roa":
        f = [Polynomial.from_sympy(fi, case["xs"]) for fi in case["f"]]
        v = Polynomial.from_sympy(case["V"], case["xs"])
        vdot = Polynomial.sum([v.diff(i) * fi for i, fi in enumerate(f)], names)
        obj = prog.scalar("gamma")
        s, _ = prog.sos_poly(2)
        l2 = sum((xi**2 for xi in X), Polynomial.constant(0, names))
        prog.add_sos((v - obj) * l2 - s * vdot)
        prog.maximize(obj)
    t_model = time.perf_counter() - t0
    r = prog.solve(time_limit=300, backend=backend)
    total = time.perf_counter() - t0
    return {
        "build": t_model + r.build_time,
        "solve": r.solve_time,
        "total": total,
        "objective": r.objective,
        "status": r.status,
        "gram_entries": sum(b.size**2 for b in prog.blocks),
        "sound": r.verification.sound_passed if r.verification else False,
        "prog": prog,
        "result": r,
    }


# --------------------------------------------------------------------------- shared sympy model
def sympy_model(case, poly_var):
    """(list of sympy SOS expressions, objective symbol or None, extra SOS-constrained exprs)."""
    xs = case["xs"]
    kind = case["kind"]
    if kind == "lyap":
        v = poly_var("V", xs, 4, 2)
        n2 = sum(s**2 for s in xs)
        vdot = sum(sp.diff(v, s) * fi for s, fi in zip(xs, case["f"]))
        return [sp.expand(v - 0.01 * n2), sp.expand(-vdot - 0.01 * n2)], None, []
    g = sp.Symbol("gamma")
    if kind == "bound":
        return [sp.expand(case["p"] - g)], g, []
    if kind == "bound_mult":
        return [sp.expand((case["p"] - g) * case["mult"])], g, []
    v = case["V"]
    vdot = sp.expand(sum(sp.diff(v, s) * fi for s, fi in zip(xs, case["f"])))
    s = poly_var("s", xs, 2, 0)
    return [sp.expand((v - g) * sum(t**2 for t in xs) - s * vdot)], g, [s]


def _coef_poly(prefix, xs, deg, mindeg):
    mons = monomials(len(xs), deg, mindeg)
    cs = sp.symbols(f"{prefix}_0:{mons.shape[0]}")
    return sum(c * sp.Mul(*[s**int(e) for s, e in zip(xs, row)]) for c, row in zip(cs, mons))


# --------------------------------------------------------------------------- SumOfSquares.py
def run_sumofsquares(case):
    from SumOfSquares import SOSProblem

    t0 = time.perf_counter()
    exprs, g, extra = sympy_model(case, _coef_poly)
    prob = SOSProblem()
    for e in exprs + extra:
        prob.add_sos_constraint(e, list(case["xs"]), sparse=True)
    if g is not None:
        prob.set_objective("max", prob.sym_to_var(g))
    t_build = time.perf_counter() - t0
    sol = prob.solve(solver="cvxopt")
    total = time.perf_counter() - t0
    solve = float(getattr(sol, "searchTime", None) or (total - t_build))
    return {"build": t_build, "solve": solve, "total": total, "objective": prob.value if g is not None else None,
            "status": str(sol.claimedStatus)}


# --------------------------------------------------------------------------- naive cvxpy
def run_naive(case):
    """Full half-degree basis, m'Qm expanded by sympy, one cvxpy equality per monomial."""
    t0 = time.perf_counter()
    xs = case["xs"]
    exprs, g, extra = sympy_model(case, _coef_poly)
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
    objective = cp.Maximize(var_of(g)) if g is not None else cp.Minimize(0)
    prob = cp.Problem(objective, cons)
    prob.get_problem_data(cp.CLARABEL)  # compile, counted as build
    t_build = time.perf_counter() - t0
    prob.solve(solver=cp.CLARABEL)
    total = time.perf_counter() - t0
    return {"build": t_build, "solve": prob.solver_stats.solve_time, "total": total,
            "objective": prob.value if g is not None else None, "status": prob.status}


def resolve_ratio(case, values):
    """Re-solve cost of a parameterised program: total wall per re-solve / solver time."""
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
        ratios.append(((time.perf_counter() - t), r.solve_time, r.timings["compile"]))
    return ratios


SMALL_REPEATS = 9


def dense_with_cvxopt(prog):
    """Solve prog's conic form (the cvxpy back end's problem) with CVXOPT instead of Clarabel."""
    from certify.sos.lowering import compile_program

    comp = compile_program(prog, "clarabel", "cvxpy")
    for par, val in zip(comp.params, prog._theta()):
        par.value = float(val)
    t0 = time.perf_counter()
    try:
        comp.problem.solve(solver=cp.CVXOPT)
    except cp.error.SolverError as exc:  # CVXOPT sometimes stops on a singular KKT system here
        reason = str(exc).split(".")[0]
        return {"time": time.perf_counter() - t0, "status": f"failed ({reason})", "objective": None}
    from certify.sos.result import _objective_value

    x = comp.x.value
    objective = None if x is None else _objective_value(prog, x[: comp.form.nz], prog._theta())
    return {"time": time.perf_counter() - t0, "status": comp.problem.status, "objective": objective}


def rel(a, b):
    if a is None or b is None:
        return None
    return abs(a - b) / max(1.0, abs(b))


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    quick = "--quick" in argv
    cases = [case_lyapunov(), case_motzkin(), case_roa()] + ([] if quick else [case_large_even(), case_large()])
    rows = []
    for fn in (run_certify, run_sumofsquares, run_naive):  # warm-up: imports, BLAS threads, caches
        fn(case_motzkin())
    for case in cases:
        large = case["name"].startswith("large")
        reps = 1 if large else SMALL_REPEATS
        ours = best_of(run_certify, case, reps)
        via_cvxpy = best_of(run_certify, case, reps, backend="cvxpy")
        sos = best_of(run_sumofsquares, case, reps)
        naive = best_of(run_naive, case, reps)
        rows.append((case, ours, sos, naive, via_cvxpy))
        print(case["name"], {k: ours[k] for k in ("build", "solve", "total", "objective", "status")},
              {k: sos[k] for k in ("build", "solve", "total", "objective")}, {k: naive[k] for k in ("build", "solve", "total", "objective")}, flush=True)

    lines = ["## certify.sos (SOS engine)", "", machine_line(), "",
             "Times in seconds. certify: build = model (polynomials, bases, Gram blocks) + conic-form assembly, solve = "
             "Clarabel's own time (called directly, the default back end), total = wall incl. post-processing and "
             "verification; 'certify via cvxpy' is the same program through the cvxpy back end (cvxpy compile "
             "included). SumOfSquares.py 1.3 runs on picos with CVXOPT (no Clarabel in picos); the naive formulation "
             "(sympy-expanded coefficient matching, one cvxpy constraint per monomial) uses Clarabel. Objective agreement: "
             "|obj - obj_certify| / max(1, |obj_certify|). Every engine is warmed up once; small programs: best of "
             f"{SMALL_REPEATS} runs per engine; large programs: one run. Other jobs may share the 2 cores, so small-program "
             "times are noisy (a few ms). certify.sos runs with verification='numerical' "
             "here (objectives at the optimum are on the boundary of the SOS cone; the 'sound' column below says whether the "
             "strict floating-point test also passed).",
             "",
             "| program | Gram entries (certify, after reduction) | certify build | certify solve | certify total | certify via cvxpy total | SoS.py total | naive total | SoS.py / certify | naive / certify | build / solve (certify) | obj. agreement SoS.py | obj. agreement naive |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for case, o, s, n, v in rows:
        ag_s, ag_n = rel(s["objective"], o["objective"]), rel(n["objective"], o["objective"])
        fmt = lambda v: "n/a (feasibility)" if v is None else (f"{v:.1e}" + (" ok" if v <= 1e-6 else " >1e-6"))
        lines.append(
            f"| {case['name']} | {o['gram_entries']} | {o['build']:.4f} | {o['solve']:.4f} | {o['total']:.4f} | {v['total']:.4f} | "
            f"{s['total']:.3f} | {n['total']:.3f} | {s['total'] / o['total']:.1f}x | {n['total'] / o['total']:.1f}x | "
            f"{o['build'] / max(o['solve'], 1e-9):.2f} | {fmt(ag_s)} | {fmt(ag_n)} |"
        )
    lines.append("")
    lines.append("Statuses (certify / SoS.py / naive): " + "; ".join(
        f"{c['name']}: {o['status']} (sound: {o['sound']}) / {s['status']} / {n['status']}" for c, o, s, n, _ in rows))
    big = rows[-1][0]
    if not quick:
        case, o = rows[-1][0], rows[-1][1]
        cvxopt = dense_with_cvxopt(o["prog"])
        lines += ["", f"Dense program ({case['name']}): Clarabel's own time is {100 * o['solve'] / o['total']:.0f}% of "
                  f"certify's total, so the engine cannot make up the gap: Clarabel factors a KKT matrix with a dense "
                  f"block of the PSD cone's size (84*85/2 = 3570 rows) at every iteration. The same conic program sent "
                  f"through cvxpy to CVXOPT (the solver SumOfSquares.py uses, Schur-complement based): "
                  f"{cvxopt['time']:.1f} s, status {cvxopt['status']}"
                  + (f", objective agreement {rel(cvxopt['objective'], o['objective']):.1e}" if cvxopt["objective"] is not None else "")
                  + "; "
                  "no faster SDP solver is installable here (MOSEK is commercial; Clarabel 0.11 offers only the qdldl "
                  "and faer factorizations, both measured: no gain)."]
        rr = resolve_ratio(big, [-10.0, -20.0, -30.0, -40.0])
        lines += ["", "Parameter re-solve (large program, gamma a program parameter, no rebuild): "
                  + ", ".join(f"wall {w:.3f} s / solver {s:.3f} s = {w / s:.2f}x (parameter application {c * 1e3:.1f} ms)" for w, s, c in rr)]
    text = "\n".join(lines)
    write_section("sos", text)
    print(text)


if __name__ == "__main__":
    main()
