"""Scale benchmark: SOS Lyapunov synthesis time vs internal dimension and V degree.

For each dimension n and degree d: the stable polynomial system
    x_i' = -x_i - x_i |x|^2 + (x_{i+1} - x_{i-1}) + x_i (x_{i+1}^2 - x_{i-1}^2)   (indices cyclic)
and the program of certify.synthesis.nonlinear's fixed-input step: V = m'Q m (monomials of degree 1..d/2),
V - eps|x|^2 SOS, -V' - eps|x|^2 SOS, trace normalisation. Each configuration runs in a fresh
process (so the peak RSS is its own). Reports Gram entries, build / solve / total time, the
solver's share, peak memory, the log-log growth exponent of the total time in n, and the size
guard's refusal of an over-large program.

Run from the repository root: ``python -m benchmarks.bench_scale`` (writes the ``scale`` section
of results/benchmarks.md).
"""

from __future__ import annotations

import json
import resource
import subprocess
import sys
import time
import tracemalloc

import numpy as np

from benchmarks._report import machine_line, write_section
from certify.sos import Polynomial, SOSProgram, monomials

EPSILON = 1e-3
BUDGET = 150.0
"""Stop growing n for a degree once one configuration takes longer than this (seconds)."""


def lyapunov_program(n: int, degree: int, sparsity: str = "none"):
    names = tuple(f"x{i + 1}" for i in range(n))
    x = Polynomial.variables_of(names)
    zero = Polynomial.zero(names)
    norm2 = sum((xi * xi for xi in x), zero)
    flow = []
    for i in range(n):
        up, down = x[(i + 1) % n], x[(i - 1) % n]
        f = -1.0 * x[i] - x[i] * norm2
        if n > 2:
            f = f + up - down + x[i] * (up * up - down * down)
        elif n == 2:
            f = f + (up if i == 0 else -1.0 * down)
        flow.append(f)
    prog = SOSProgram(names, margin=1e-6, name=f"lyapunov n={n} d={degree}")
    basis = np.vstack([row for row in monomials(n, degree // 2) if row.sum() >= 1])
    V, _ = prog.sos_poly(basis, name="V")
    prog.add_sos(V - EPSILON * norm2, basis=basis, name="V_positive", sparsity=sparsity)
    V_dot = sum((V.diff(v) * f for v, f in zip(names, flow)), zero)
    prog.add_sos(-V_dot - EPSILON * norm2, name="V_decrease", sparsity=sparsity)
    # Normalise the trace of V's quadratic part: the Laplacian AT 0. (Equating the whole Laplacian
    # polynomial to a constant, as certify/synthesis/nonlinear.py does, forces V's quartic part to be harmonic,
    # which a positive definite quartic cannot be: the degree-4 program is then always infeasible.)
    trace = sum((V.diff(v).diff(v) for v in names), zero).subs({v: 0.0 for v in names})
    prog.add_equal(trace, Polynomial.constant(2.0 * n, names))
    return prog


def run_one(n: int, degree: int) -> dict:
    python_peak = _python_peak(n, degree) if n <= 6 else None
    t0 = time.perf_counter()
    prog = lyapunov_program(n, degree)
    build = time.perf_counter() - t0
    t1 = time.perf_counter()
    from certify.sos.program import ProgramTooLarge

    try:
        result = prog.solve(time_limit=300.0)
    except ProgramTooLarge:  # the default size guard: report the refusal as a row
        blocks = [b.size for b in prog.blocks if b.cone == "sos"]
        return {"n": n, "degree": degree, "status": "refused by the size guard", "solver_status": "-", "solver_used": "-",
                "gram_entries": prog.gram_entries, "blocks": len(blocks), "largest_block": max(blocks),
                "build": build, "solve_wall": 0.0, "solver": 0.0, "total": build, "solver_share": 0.0,
                "python_peak_mb": python_peak, "rss_peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                "refused": True}
    wall = time.perf_counter() - t1
    total = build + wall
    blocks = [b.size for b in prog.blocks if b.cone == "sos"]
    return {"n": n, "degree": degree, "status": result.status, "solver_status": result.solver_status,
            "solver_used": result.solver_choice.solver,
            "gram_entries": prog.gram_entries, "blocks": len(blocks), "largest_block": max(blocks),
            "build": build, "solve_wall": wall, "solver": result.timings.get("solver", result.solve_time),
            "total": total, "solver_share": result.timings.get("solver", 0.0) / total,
            "python_peak_mb": python_peak,
            "rss_peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def _python_peak(n: int, degree: int) -> float:
    """Peak Python-heap MB of building the program (tracemalloc; slows Python, so timed runs go without)."""
    tracemalloc.start()
    prog = lyapunov_program(n, degree)
    from certify.sos.lowering import compile_program

    compile_program(prog, "clarabel")
    peak = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    return peak


def _child(n: int, degree: int) -> dict:
    done = subprocess.run([sys.executable, "-m", "benchmarks.bench_scale", "--one", str(n), str(degree)],
                          capture_output=True, text=True, timeout=900)
    if done.returncode != 0:
        raise RuntimeError(done.stderr[-2000:])
    return json.loads(done.stdout.strip().splitlines()[-1])


def growth_exponent(rows: list[dict], low: int = 4) -> float | None:
    """Slope of log(total time) against log(n) over n >= low (fixed overheads dominate below)."""
    points = [(r["n"], r["total"]) for r in rows if r["n"] >= low and not r.get("refused")]
    if len(points) < 2:
        return None
    slope, _ = np.polyfit(np.log([p[0] for p in points]), np.log([p[1] for p in points]), 1)
    return float(slope)


def sparsity_blocks(n: int = 10, degree: int = 4) -> str:
    """Gram blocks of the (n, degree) program dense and with ``add_sos(..., sparsity=...)``, each mode's verdict
    against the dense one (built, not solved: a split with as many entries as the dense program or more saves
    nothing)."""
    parts, entries = [], {}
    for mode in ("none", "term", "correlative"):
        prog = lyapunov_program(n, degree, sparsity=mode)
        sizes = sorted((b.size for b in prog.blocks if b.cone == "sos"), reverse=True)
        entries[mode] = prog.gram_entries
        shown = ", ".join(map(str, sizes[:4])) + (", ..." if len(sizes) > 4 else "")
        verdict = "" if mode == "none" else (" (smaller than dense)" if entries[mode] < entries["none"] else
                                             " (no smaller than dense: no help)")
        parts.append(f"{'dense' if mode == 'none' else mode}: {len(sizes)} blocks ({shown}), {entries[mode]} entries"
                     f"{verdict}")
    return "; ".join(parts)


def guard_demo() -> str:
    from certify.sos.program import ProgramTooLarge

    prog = lyapunov_program(10, 4)
    prog.max_gram_entries = 5_000
    try:
        prog.solve()
    except ProgramTooLarge as error:
        return str(error)
    return "not refused"


def main() -> None:
    if len(sys.argv) == 4 and sys.argv[1] == "--one":
        print(json.dumps(run_one(int(sys.argv[2]), int(sys.argv[3]))))
        return
    rows: dict[int, list[dict]] = {2: [], 4: []}
    for degree, dims in ((2, range(2, 11)), (4, range(2, 11))):
        for n in dims:
            row = _child(n, degree)
            rows[degree].append(row)
            print(f"d={degree} n={n}: {row['total']:.2f} s ({row['status']}, {row['gram_entries']} entries)", flush=True)
            if row["total"] > BUDGET or row.get("refused"):
                break
    lines = ["## SOS synthesis scale (`benchmarks/bench_scale.py`)", "", machine_line(),
             "Lyapunov program for x_i' = -x_i - x_i |x|^2 + (x_{i+1} - x_{i-1}) + x_i (x_{i+1}^2 - x_{i-1}^2): "
             "V of degree d (basis degree 1..d/2), V - eps|x|^2 and -V' - eps|x|^2 SOS (Newton basis, sign "
             "symmetry), Gram margin 1e-6, `solver=\"auto\"` (the solver it ran in the solver column). Each row a fresh "
             "process.", "",
             "| d | n | status | solver | Gram entries | blocks (largest) | build s | solve s | total s | solver share "
             "| Python peak MB (build + compile) | RSS peak MB (process) |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for degree in (2, 4):
        for r in rows[degree]:
            lines.append(f"| {degree} | {r['n']} | {r['status']} | {r.get('solver_used', '-')} | {r['gram_entries']} | {r['blocks']} ({r['largest_block']}) "
                         f"| {r['build']:.3f} | {r['solve_wall']:.3f} | {r['total']:.3f} | {100 * r['solver_share']:.0f}% "
                         f"| {'-' if r['python_peak_mb'] is None else format(r['python_peak_mb'], '.1f')} | {r['rss_peak_mb']:.0f} |")
    lines.append("")
    for degree in (2, 4):
        k = growth_exponent(rows[degree])
        entries = [(r["n"], r["gram_entries"]) for r in rows[degree] if r["n"] >= 4]
        ke = (float(np.polyfit(np.log([e[0] for e in entries]), np.log([e[1] for e in entries]), 1)[0])
              if len(entries) >= 2 else None)
        lines.append(f"- d = {degree}: total time grows like n^{k:.2f} (log-log fit over n >= 4); Gram entries like "
                     f"n^{ke:.2f}." if k is not None else f"- d = {degree}: too few points for a fit.")
    for n_target in (6, 8, 10):
        quartic = next((r for r in rows[4] if r["n"] == n_target), None)
        if quartic:
            lines.append(f"- Target quartic V, {n_target} states, under 60 s: {quartic['total']:.2f} s, {quartic['status']} "
                         f"({'met' if quartic['total'] < 60 and quartic['status'] == 'feasible' else 'MISSED'}).")
    quad10 = next((r for r in rows[2] if r["n"] == 10), None)
    if quad10:
        lines.append(f"- Target quadratic V, 10 states, under 10 s: {quad10['total']:.2f} s "
                     f"({'met' if quad10['total'] < 10 and quad10['status'] == 'feasible' else 'MISSED'}).")
    lines.append("- Sparsity, quartic n = 10 (Gram blocks by size, dense and with `add_sos(..., sparsity=...)` on "
                 "V - eps|x|^2 and -V' - eps|x|^2): " + sparsity_blocks() + ". (-V' couples every pair of variables "
                 "through |x|^2, so correlative sparsity finds one clique; the term-sparsity chordal extension's "
                 "cliques overlap.)")
    lines.append(f"- Size guard (`SOSProgram(max_gram_entries=5000)`, quartic n = 10): \"{guard_demo()}\"")
    write_section("scale", "\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
