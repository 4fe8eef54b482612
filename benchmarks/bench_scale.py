"""Scale benchmark: SOS Lyapunov synthesis time vs internal dimension and V degree.

For each dimension n and degree d: the stable polynomial system
    x_i' = -x_i - x_i |x|^2 + (x_{i+1} - x_{i-1}) + x_i (x_{i+1}^2 - x_{i-1}^2)   (indices cyclic)
and the program of certify.synthesis.nonlinear's fixed-input step: V = m'Q m (monomials of degree 1..d/2),
V - eps|x|^2 SOS, -V' - eps|x|^2 SOS, trace normalisation. Each configuration runs in a fresh
process (so the peak RSS is its own). Reports Gram entries, build / solve / total time, the
solver's share, peak memory, the log-log growth exponent of the total time in n, and the size
guard's refusal of an over-large program.

A second, genuinely sparse family (:func:`chain_program`): the open chain
x_i' = -x_i - x_i^3 + a (x_{i+1} - x_{i-1}), quartic V, dense and with ``add_sos(..., sparsity=...)``
'correlative' / 'term' (V's monomials on the chain's cliques), rows to n = 20.

Run from the repository root: ``python -m benchmarks.bench_scale`` (writes the ``scale`` section
of results/benchmarks.md); ``python -m benchmarks.bench_scale --sparse-only`` runs the chain rows
alone and prints them (writes nothing).
"""

from __future__ import annotations

import json
import math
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
CHAIN_COUPLING = 1.0
"""a in the chain x_i' = -x_i - x_i^3 + a (x_{i+1} - x_{i-1}) (any real a is stable: chain_program)."""
CHAIN_DIMS = (4, 5, 6, 7, 8, 9, 10, 15, 20)
DENSE_CHAIN_MAX = 10
"""The dense chain stops here: at n = 15 its -V' block (815 monomials) is over the size guard, found only after
minutes of Newton-polytope LPs."""
SPARSITY_MODES = ("none", "correlative", "term")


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


def chain_program(n: int, sparsity: str = "none"):
    """Quartic Lyapunov program for the open chain x_i' = -x_i - x_i^3 + a (x_{i+1} - x_{i-1}) (x_0 = x_{n+1} = 0).

    Globally asymptotically stable for every real a (by hand): V = sum_i x_i^2 gives
    V' = 2 sum_i x_i x_i' = -2 sum_i x_i^2 - 2 sum_i x_i^4 + 2a (sum_{i=1}^{n-1} x_i x_{i+1} - sum_{i=2}^n x_i x_{i-1})
    and the coupling sum telescopes to 0 (the coupling is skew), so V' = -2|x|^2 - 2 sum x_i^4 < 0 for x != 0;
    V = |x|^2 is also a feasible point of the program below (trace 2n, V - eps|x|^2 and -V' - eps|x|^2 SOS).
    The program is :func:`lyapunov_program`'s (the fixed-input step of certify.synthesis.nonlinear) with
    d = 4. ``sparsity="none"``: V = m'Qm over every monomial of degree 1..2, both conditions dense (Newton
    basis). Otherwise V is restricted by the chain's correlative sparsity, as chordal SOS / TSSOS do:
    V = sum_i m_i' Q_i m_i with m_i the monomials of degree 1..2 in the clique {x_i, x_{i+1}} of the flow's
    variables graph; -V' then couples x_{i-1}, x_i, x_{i+1} only (cliques of three: x_{i-1}^3 x_{i+1} from
    d/dx_i of x_{i-1}^3 x_i times a x_{i+1}), and its basis is the monomials of degree 1..3 on the cliques of
    its own variables graph (:func:`certify.sos.sparsity.variable_cliques`; no global Newton polytope).
    Both conditions go to ``add_sos(..., sparsity=sparsity)`` ('correlative' or 'term').
    """
    from certify.sos.sparsity import variable_cliques

    names = tuple(f"x{i + 1}" for i in range(n))
    x = Polynomial.variables_of(names)
    zero = Polynomial.zero(names)
    norm2 = sum((xi * xi for xi in x), zero)
    flow = [-1.0 * x[i] - x[i] * x[i] * x[i]
            + CHAIN_COUPLING * ((x[i + 1] if i + 1 < n else zero) - (x[i - 1] if i > 0 else zero)) for i in range(n)]
    prog = SOSProgram(names, margin=1e-6, name=f"chain n={n} d=4 {sparsity}")
    if sparsity == "none":
        basis = np.vstack([row for row in monomials(n, 2) if row.sum() >= 1])
        V, _ = prog.sos_poly(basis, name="V")
    else:
        cliques = [np.array([i, i + 1]) for i in range(n - 1)]
        pieces = [_on_clique(n, c, 2) for c in cliques]
        V = sum((prog.sos_poly(b, name=f"V[{k}]")[0] for k, b in enumerate(pieces)), zero)
        basis = np.unique(np.vstack(pieces), axis=0)
    positive = prog.add_sos(V - EPSILON * norm2, basis=basis, name="V_positive", sparsity=sparsity)
    V_dot = sum((V.diff(v) * f for v, f in zip(names, flow)), zero)
    decrease = -V_dot - EPSILON * norm2
    dot_basis = None if sparsity == "none" else np.unique(
        np.vstack([_on_clique(n, c, 3) for c in variable_cliques(decrease.exponents)]), axis=0)
    decreasing = prog.add_sos(decrease, basis=dot_basis, name="V_decrease", sparsity=sparsity)
    trace = sum((V.diff(v).diff(v) for v in names), zero).subs({v: 0.0 for v in names})
    prog.add_equal(trace, Polynomial.constant(2.0 * n, names))
    return prog, (positive, decreasing)


def _on_clique(n: int, clique: np.ndarray, degree: int) -> np.ndarray:
    """Exponents (shape (N, n)) of the monomials of degree 1..degree in the variables ``clique``."""
    local = monomials(len(clique), degree, 1)
    out = np.zeros((local.shape[0], n), dtype=np.int64)
    out[:, clique] = local
    return out


def run_one(n: int, degree: int) -> dict:
    python_peak = _python_peak(n, degree) if n <= 6 else None
    t0 = time.perf_counter()
    prog = lyapunov_program(n, degree)
    row = _solved_row(prog, time.perf_counter() - t0)
    row.pop("_result", None)
    row.update({"n": n, "degree": degree, "python_peak_mb": python_peak})
    return row


def run_chain(n: int, sparsity: str) -> dict:
    """One chain row: the program's blocks, V_decrease's blocks before / after the split, the solve, and
    an independent sound re-check of the certificate dict (:func:`certify.sos.verify.verify`)."""
    from certify.sos import verify

    t0 = time.perf_counter()
    prog, handles = chain_program(n, sparsity)
    row = _solved_row(prog, time.perf_counter() - t0)
    decreasing = handles[1]
    before = list(decreasing.dense_sizes) if sparsity != "none" else [b.size for b in decreasing.blocks]
    row.update({"n": n, "sparsity": sparsity, "dot_before": before,
                "dot_after": sorted((b.size for b in decreasing.blocks), reverse=True)})
    result = row.pop("_result", None)
    row["verified"] = bool(result is not None and result.status == "feasible"
                           and verify(result.certificate_data(), level="sound").passed)
    return row


def _solved_row(prog, build: float) -> dict:
    """Solve ``prog`` (``solver="auto"``) and measure it; the size guard's refusal is a row too."""
    from certify.sos.program import ProgramTooLarge

    blocks = [b.size for b in prog.blocks if b.cone == "sos"]
    row = {"gram_entries": prog.gram_entries, "blocks": len(blocks), "largest_block": max(blocks), "build": build}
    t1 = time.perf_counter()
    try:
        result = prog.solve(time_limit=300.0)
    except ProgramTooLarge:  # the default size guard: report the refusal as a row
        row.update({"status": "refused by the size guard", "solver_status": "-", "solver_used": "-", "solve_wall": 0.0,
                    "solver": 0.0, "total": build, "solver_share": 0.0, "refused": True,
                    "rss_peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024})
        return row
    wall = time.perf_counter() - t1
    total = build + wall
    row.update({"status": result.status, "solver_status": result.solver_status, "solver_used": result.solver_choice.solver,
                "solve_wall": wall, "solver": result.timings.get("solver", result.solve_time), "total": total,
                "solver_share": result.timings.get("solver", 0.0) / total,
                "rss_peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, "_result": result})
    return row


def _python_peak(n: int, degree: int) -> float:
    """Peak Python-heap MB of building the program (tracemalloc; slows Python, so timed runs go without)."""
    tracemalloc.start()
    prog = lyapunov_program(n, degree)
    from certify.sos.lowering import compile_program

    compile_program(prog, "clarabel")
    peak = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    return peak


def _child(n: int, degree) -> dict:
    flag = "--chain" if isinstance(degree, str) else "--one"
    done = subprocess.run([sys.executable, "-m", "benchmarks.bench_scale", flag, str(n), str(degree)],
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


def chain_rows() -> dict[str, list[dict]]:
    """The chain rows, mode by mode (each a fresh process), a mode stopping after a refusal or BUDGET."""
    rows: dict[str, list[dict]] = {mode: [] for mode in SPARSITY_MODES}
    for mode in SPARSITY_MODES:
        for n in (d for d in CHAIN_DIMS if mode != "none" or d <= DENSE_CHAIN_MAX):
            row = _child(n, mode)
            rows[mode].append(row)
            print(f"chain {mode} n={n}: {row['total']:.2f} s ({row['status']}, {row['blocks']} blocks, "
                  f"largest {row['largest_block']})", flush=True)
            if row["total"] > BUDGET or row.get("refused"):
                break
    return rows


def chain_lines(rows: dict[str, list[dict]]) -> list[str]:
    """The chain table and its target lines (quartic V; 10 states with sparsity; block sizes before / after)."""
    lines = ["", f"Sparse family (`chain_program`): the open chain x_i' = -x_i - x_i^3 + a (x_{{i+1}} - x_{{i-1}}), "
             f"a = {CHAIN_COUPLING:g} (stable for every a: V = |x|^2 gives V' = -2|x|^2 - 2 sum x_i^4, the coupling "
             "being skew), the same quartic program. dense: V over every monomial of degree 1..2, Newton bases. "
             "correlative / term: V = sum_i of SOS on the cliques {x_i, x_{i+1}}, -V' - eps|x|^2 over the monomials of "
             "degree 1..3 on its variables graph's cliques (three neighbours), both conditions "
             "`add_sos(..., sparsity=...)`. Verified: `certify.sos.verify(certificate, level=\"sound\")` re-run on the "
             "stored certificate. Each row a fresh process.", "",
             "-V' blocks before -> after: the condition's basis as one block per sign class, then as split.", "",
             "| sparsity | n | status | verified (sound) | solver | Gram entries | blocks (largest) | -V' blocks before -> "
             "after | build s | solve s | total s |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for mode in SPARSITY_MODES:
        for r in rows[mode]:
            lines.append(f"| {'dense' if mode == 'none' else mode} | {r['n']} | {r['status']} | "
                         f"{'yes' if r['verified'] else 'no'} | {r['solver_used']} | {r['gram_entries']} | "
                         f"{r['blocks']} ({r['largest_block']}) | {_sizes(r['dot_before'])} -> {_sizes(r['dot_after'])} "
                         f"| {r['build']:.3f} | {r['solve_wall']:.3f} | {r['total']:.3f} |")
    lines.append("")
    at = {mode: {r["n"]: r for r in rows[mode]} for mode in SPARSITY_MODES}
    for n_target in (8, 10):
        for mode in SPARSITY_MODES:
            r = at[mode].get(n_target)
            if r:
                met = r["total"] < 60 and r["status"] == "feasible" and r["verified"]
                lines.append(f"- Target quartic V, chain, {n_target} states, {'dense' if mode == 'none' else mode}, "
                             f"under 60 s: {r['total']:.2f} s, {r['status']}, verified {'yes' if r['verified'] else 'no'} "
                             f"({'met' if met else 'MISSED'}); {r['blocks']} Gram blocks, largest {r['largest_block']}, "
                             f"{r['gram_entries']} entries.")
    ten = {mode: at[mode].get(10) for mode in SPARSITY_MODES}
    if all(ten.values()):
        lines.append(f"- Blocks at n = 10, before -> after: dense -V' {_sizes(ten['none']['dot_after'])} -> correlative "
                     f"{_sizes(ten['correlative']['dot_after'])}, term {_sizes(ten['term']['dot_after'])} (largest Gram "
                     f"block of the program {ten['none']['largest_block']} -> {ten['correlative']['largest_block']} / "
                     f"{ten['term']['largest_block']}); total time dense / correlative "
                     f"{ten['none']['total'] / ten['correlative']['total']:.0f}x, dense / term "
                     f"{ten['none']['total'] / ten['term']['total']:.0f}x.")
    from certify.sos.program import MAX_GRAM_ENTRIES

    dense_built = at["none"].get(DENSE_CHAIN_MAX)
    size = math.comb(DENSE_CHAIN_MAX + 8, 3) - 1  # the dense -V' Newton basis at n + 5: every monomial of degree 1..3
    lines.append(f"- Dense not run above n = {DENSE_CHAIN_MAX}: at n = {DENSE_CHAIN_MAX + 5} its -V' block alone has "
                 f"{size} monomials, {size * (size + 1) // 2} Gram entries, over the size guard's {MAX_GRAM_ENTRIES}, "
                 "refused only after the build's Newton-polytope LPs" +
                 (f" ({dense_built['build']:.1f} s of build at n = {DENSE_CHAIN_MAX} above)." if dense_built else "."))
    for n_big in (15, 20):
        parts = [f"{'dense' if m == 'none' else m} {r['total']:.2f} s ({r['status']}, largest block {r['largest_block']})"
                 for m in SPARSITY_MODES if (r := at[m].get(n_big))]
        if parts:
            lines.append(f"- Chain, {n_big} states: " + "; ".join(parts) + ".")
    return lines


def _sizes(sizes: list[int]) -> str:
    """Block sizes, largest first, runs collapsed (``19 x 8, 1 x 2``)."""
    runs: list[list[int]] = []
    for size in sorted(sizes, reverse=True):
        if runs and runs[-1][0] == size:
            runs[-1][1] += 1
        else:
            runs.append([size, 1])
    return ", ".join(f"{size}" if count == 1 else f"{size} x {count}" for size, count in runs)


def main() -> None:
    if len(sys.argv) == 4 and sys.argv[1] == "--one":
        print(json.dumps(run_one(int(sys.argv[2]), int(sys.argv[3]))))
        return
    if len(sys.argv) == 4 and sys.argv[1] == "--chain":
        print(json.dumps(run_chain(int(sys.argv[2]), sys.argv[3])))
        return
    if len(sys.argv) == 2 and sys.argv[1] == "--sparse-only":  # the chain rows alone, printed, nothing written
        print("\n".join(chain_lines(chain_rows())))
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
    lines += chain_lines(chain_rows())
    write_section("scale", "\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
