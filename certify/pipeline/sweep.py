"""Parameter sweeps: the verdict (and gamma_min, when the gamma stage fills it) over a grid.

``run_sweep(problem, {"a": grid(-2, 2, 41)})`` re-validates the problem at every grid point
(``Problem.with_parameters``; the special name ``gamma`` scales the [cbf] gamma profile so that
min gamma_i = gamma, the ratios kept), runs the pipeline without closed-loop validation (unless
``validate=True``) and collects one ``SweepPoint`` per grid point.

Execution: a local process pool (``workers`` processes, default 2; ``workers=0`` runs in this
process), or a Dask distributed cluster (``scheduler="tcp://host:port"`` or a
``dask.distributed.Client``). Each finished point is appended to the CSV at once (header first),
so an interrupted sweep resumes where it stopped: points already in the CSV are not redone.
At the end the CSV is rewritten in grid order (atomically) and the phase diagram is drawn.
"""

from __future__ import annotations

from fractions import Fraction

import csv
import io
import itertools
import math
import os
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from certify.errors import CertifyError, ProblemError
from certify.model.problem import Problem, problem_from_data

GAMMA_NAME = "gamma"
"""The grid name that scales the [cbf] gamma profile instead of a [parameters] value."""
VERDICT_ORDER = ("certified", "inconclusive", "refuted", "error")
BOUNDED_COLUMNS = ("feasibility", "gamma_max_bounded", "gamma_lo_bounded", "gamma_grid_low", "gamma_matters")
"""The columns a sweep of a problem with [inputs] bounds adds (certify/gamma/bounded.py's admissible gammas)."""
COLUMNS_AFTER = ("verdict", "condition", "method", "gamma_min", "gamma_min_theorem", "seconds", "error", "note")

Progress = Callable[[int, int, "SweepPoint"], None]
"""progress(done, total, point), called as each point finishes (also for points read from the CSV: no)."""


@dataclass(frozen=True)
class SweepPoint:
    """The outcome at one grid point. ``verdict`` is "error" when the pipeline could not run there."""

    values: dict[str, float]
    verdict: str
    condition: str | None = None
    method: str = ""
    gamma_min: float | None = None
    gamma_min_theorem: float | None = None
    seconds: float = 0.0
    error: str = ""
    note: str = ""
    """Why gamma_min is blank at a certified point (the gamma stage's reason, first clause)."""
    feasibility: str = ""
    """Filter feasibility under [inputs] bounds (the input_bounds section's verdict); "" without bounds."""
    gamma_max_bounded: float | None = None
    """Under [inputs] bounds: the largest gamma proved admissible from x0 (input_bounds.full_state); None: none."""
    gamma_lo_bounded: float | None = None
    """Under [inputs] bounds: the admissible interval's lower end (its smallest claimed grid gamma)."""
    gamma_grid_low: float | None = None
    """Under [inputs] bounds: the lowest gamma of the admissible-gamma grid (nothing below it is searched)."""
    gamma_matters: bool | None = None
    """Whether the unbounded gamma_min is a threshold (False: fixed input, every gamma tried is certified)."""

    def key(self, names: Sequence[str]) -> tuple[str, ...]:
        return point_key(names, self.values)

    def row(self, names: Sequence[str]) -> list[str]:
        def text(value: Any) -> str:
            return "" if value is None else (repr(float(value)) if isinstance(value, float) else str(value))

        return [repr(float(self.values[n])) for n in names] + [
            self.verdict, self.condition or "", self.method, text(self.gamma_min), text(self.gamma_min_theorem),
            f"{self.seconds:.3f}", self.error.replace("\n", " "), self.note.replace("\n", " ")]

    @classmethod
    def from_row(cls, names: Sequence[str], row: Mapping[str, str]) -> SweepPoint:
        def number(text: str) -> float | None:
            return float(text) if text not in ("", None) else None

        return cls(values={n: float(row[n]) for n in names}, verdict=row["verdict"],
                   condition=row["condition"] or None, method=row["method"], gamma_min=number(row["gamma_min"]),
                   gamma_min_theorem=number(row["gamma_min_theorem"]), seconds=float(row["seconds"] or 0.0),
                   error=row["error"], note=row.get("note") or "", feasibility=row.get("feasibility") or "",
                   gamma_max_bounded=number(row.get("gamma_max_bounded") or ""),
                   gamma_lo_bounded=number(row.get("gamma_lo_bounded") or ""),
                   gamma_grid_low=number(row.get("gamma_grid_low") or ""),
                   gamma_matters={"True": True, "False": False}.get(row.get("gamma_matters") or ""))


def point_key(names: Sequence[str], values: Mapping[str, float]) -> tuple[str, ...]:
    """Grid points are matched by value to 12 significant digits (CSV round trips, linspace noise)."""
    return tuple(f"{float(values[n]):.12g}" for n in names)


@dataclass(frozen=True)
class SweepResult:
    """All points of a sweep, in grid order, and the files written."""

    problem: str
    names: tuple[str, ...]
    grids: dict[str, list[float]]
    points: list[SweepPoint]
    resumed: int = 0
    csv: Path | None = None
    figure: Path | None = None
    seconds: float = 0.0

    def verdict_at(self, **values: float) -> str:
        key = point_key(self.names, values)
        for p in self.points:
            if p.key(self.names) == key:
                return p.verdict
        raise KeyError(f"no grid point {values}")

    def switches(self) -> list[tuple[dict[str, float], str, str]]:
        """1-D sweeps: (between which values, before, after) wherever the verdict or the condition changes.

        before/after are the verdicts, with the condition added ("certified (positive-feedback)") when
        the condition is what changed, so a fixed-input -> positive-feedback change is not hidden.
        """
        if len(self.names) != 1:
            return []
        name = self.names[0]
        out = []
        for a, b in itertools.pairwise(self.points):
            if (a.verdict, a.condition) != (b.verdict, b.condition):
                with_condition = a.condition != b.condition and a.verdict == b.verdict
                before, after = ((f"{p.verdict} ({p.condition or 'no condition'})" if with_condition else p.verdict)
                                 for p in (a, b))
                out.append(({f"{name}_low": a.values[name], f"{name}_high": b.values[name]}, before, after))
        return out

    @property
    def errors(self) -> list[SweepPoint]:
        return [p for p in self.points if p.verdict == "error"]

    def to_json(self) -> dict[str, Any]:
        return {"problem": self.problem, "parameters": list(self.names), "grids": self.grids,
                "points": [asdict(p) for p in self.points], "resumed": self.resumed,
                "csv": str(self.csv) if self.csv else None, "figure": str(self.figure) if self.figure else None,
                "switches": [{"between": w, "from": a, "to": b} for w, a, b in self.switches()],
                "counts": {v: sum(p.verdict == v for p in self.points) for v in VERDICT_ORDER},
                "seconds": round(self.seconds, 2)}

    def _repr_markdown_(self) -> str:
        head = " | ".join(self.names)
        rows = "\n".join("| " + " | ".join(f"{p.values[n]:.4g}" for n in self.names) + f" | {p.verdict} | "
                         + ("-" if p.gamma_min is None else f"{p.gamma_min:.4g}") + " |" for p in self.points)
        switches = "; ".join(f"{a} -> {b} between {', '.join(f'{k} = {v:.4g}' for k, v in w.items())}"
                             for w, a, b in self.switches())
        return (f"**Sweep of {self.problem}** over {', '.join(self.names)} ({len(self.points)} points)"
                + (f"; verdict changes: {switches}" if switches else "") + "\n\n"
                + f"| {head} | verdict | gamma_min |\n|" + "---|" * (len(self.names) + 2) + f"\n{rows}\n")


# ----------------------------------------------------------------------------------------
# grids and problem variants


def grid_values(start: float, stop: float, count: int) -> list[float]:
    """``count`` evenly spaced values from start to stop inclusive, rounded to the grid's own precision.

    The precision is the most decimals that start, stop or the step need (to 12 significant digits),
    so -2:2:41 gives -0.3, not -0.30000000000000004, and 0, not 2.77556e-17.
    """
    if count == 1:
        return [float(start)]
    step = (stop - start) / (count - 1)
    digits = max(_decimals(start), _decimals(stop), _decimals(step))
    values = [round(start + step * i, digits) for i in range(count)]
    return [0.0 if v == 0 else v for v in values]


def _decimals(value: float) -> int:
    """Decimals of ``value`` written to 12 significant digits (0.25 -> 2, 3 -> 0, 1e-05 -> 5)."""
    text = f"{float(value):.12g}"
    mantissa, _, exponent = text.partition("e")
    places = len(mantissa.partition(".")[2])
    return max(0, places - int(exponent or 0))


def parse_grid(text: str) -> tuple[str, list[float]]:
    """``NAME=START:STOP:COUNT`` (inclusive, evenly spaced), ``NAME=V1,V2,...`` or ``NAME=V``."""
    name, sep, spec = text.partition("=")
    name = name.strip()
    if not sep or not name or not spec.strip():
        raise ProblemError(f"--param needs NAME=START:STOP:COUNT or NAME=V1,V2,..., got {text!r}")
    try:
        if ":" in spec:
            parts = spec.split(":")
            if len(parts) != 3:
                raise ValueError
            start, stop, count = float(parts[0]), float(parts[1]), int(parts[2])
            if count < 1:
                raise ProblemError(f"--param {name}: COUNT must be at least 1, got {count}")
            values = grid_values(start, stop, count)
        else:
            values = [float(v) for v in spec.split(",")]
    except ValueError:
        raise ProblemError(f"--param {name}: cannot read {spec!r} (START:STOP:COUNT with an integer COUNT, "
                           "or comma-separated numbers)") from None
    if not all(math.isfinite(v) for v in values):
        raise ProblemError(f"--param {name}: values must be finite numbers")
    return name, [0.0 if v == 0 else v for v in values]


def gamma_profile(problem: Problem) -> list[float]:
    """The problem's gamma_1..gamma_r as numbers ([cbf] gamma, or the roots of [cbf] k)."""
    from certify.analysis.normal_form import gamma_from_k

    if problem.gamma is not None:
        return [float(g) for g in problem.gamma]
    if problem.k is not None:
        return [float(g) for g in gamma_from_k(problem.k, where=problem.source)]
    raise ProblemError("the problem has no [cbf] gamma or k to scale", where=problem.source, key="cbf")


def check_grid(problem: Problem, grid: Mapping[str, Sequence[float]]) -> None:
    """Every name is a [parameters] entry or ``gamma`` (positive values); raises ProblemError otherwise."""
    declared = set(problem.parameters)
    for name, values in grid.items():
        if name == GAMMA_NAME:
            if any(v <= 0 for v in values):
                raise ProblemError("gamma values must be positive (gamma_min of the CBF rates)", where=problem.source)
            gamma_profile(problem)
        elif name not in declared:
            raise ProblemError(f"cannot sweep '{name}': not a [parameters] entry (declared: "
                               f"{', '.join(sorted(declared)) or 'none'}) and not 'gamma'", where=problem.source)
        if not values:
            raise ProblemError(f"the grid of '{name}' is empty", where=problem.source)


def variant(problem: Problem, values: Mapping[str, float]) -> Problem:
    """The problem at one grid point: parameters overridden, [cbf] gamma scaled so min gamma_i = values['gamma']."""
    data = dict(problem.data)
    if GAMMA_NAME in values:
        base = gamma_profile(problem)
        scale = float(values[GAMMA_NAME]) / min(base)
        cbf = {k: v for k, v in dict(data.get("cbf", {})).items() if k not in ("gamma", "k")}
        cbf["gamma"] = [g * scale for g in base]
        data["cbf"] = cbf
    overrides = {k: float(v) for k, v in values.items() if k != GAMMA_NAME}
    return problem_from_data(data, source=problem.source, source_text=problem.source_text, overrides=overrides or None)


def evaluate_point(problem: Problem, values: dict[str, float], validate: bool = False) -> SweepPoint:
    """Run the pipeline at one grid point (what each worker does). Never raises for a failed point."""
    from certify.pipeline.run import run_problem

    started = time.perf_counter()
    try:
        outcome = run_problem(variant(problem, values), validation=validate)
    except CertifyError as error:
        return SweepPoint(values, "error", seconds=time.perf_counter() - started, error=str(error))
    except Exception as error:  # noqa: BLE001 - one bad point must not end a long sweep; reported as an error
        return SweepPoint(values, "error", seconds=time.perf_counter() - started,
                          error=f"internal error {type(error).__name__}: {error}")
    c = outcome.certificate
    gamma = c.gamma or {}
    note = ""
    if c.verdict == "certified" and gamma.get("gamma_min") is None:
        note = "gamma_min blank: " + (str(gamma.get("reason") or "").split("; ")[0] or "the gamma stage did not run")
    low, top, grid_low = _bounded_interval((c.input_bounds or {}).get("full_state") or {})
    return SweepPoint(values, c.verdict, c.condition, c.method, _number(gamma.get("gamma_min")),
                      _number(gamma.get("gamma_min_theorem")), time.perf_counter() - started, note=note,
                      feasibility=(c.input_bounds or {}).get("verdict", ""), gamma_max_bounded=top,
                      gamma_lo_bounded=low, gamma_grid_low=grid_low,
                      gamma_matters=gamma.get("gamma_matters") if c.gamma else None)


def _bounded_interval(full_state: dict[str, Any]) -> tuple[float | None, float | None, float | None]:
    """(lower end, top, the grid's lowest gamma) of the gammas proved admissible under the input bounds: the exact
    continuum where there is one (certify/gamma/bounded_interval.py), else the admissible grid gammas."""
    grid = full_state.get("grid") or [None]
    interval = (full_state.get("continuum") or {}).get("interval") or full_state.get("gamma_interval") or [None, None]
    low, top = (None if v is None else float(Fraction(str(v))) for v in interval)
    return low, top, _number(grid[0])


def _number(value: Any) -> float | None:
    try:
        return None if value is None else float(value)
    except (TypeError, ValueError):
        return None


# ----------------------------------------------------------------------------------------
# the CSV journal


class _Journal:
    """Append-only CSV of finished points (header first); read back to resume."""

    def __init__(self, path: Path | None, names: Sequence[str], feasibility: bool = False):
        self.path, self.names, self.feasibility = path, list(names), feasibility
        self.header = self.names + list(COLUMNS_AFTER) + (list(BOUNDED_COLUMNS) if feasibility else [])

    def _row(self, point: SweepPoint) -> list[str]:
        bounded = [point.feasibility] + ["" if v is None else repr(v) for v in (
            point.gamma_max_bounded, point.gamma_lo_bounded, point.gamma_grid_low)] + [
            "" if point.gamma_matters is None else str(point.gamma_matters)]
        return point.row(self.names) + (bounded if self.feasibility else [])

    def read(self) -> dict[tuple[str, ...], SweepPoint]:
        if self.path is None or not self.path.exists():
            return {}
        with self.path.open(newline="") as handle:
            reader = csv.DictReader(handle)
            if reader.fieldnames != self.header:
                raise ProblemError(f"the CSV has the columns {reader.fieldnames}, this sweep needs {self.header}: "
                                   "give another --csv or delete the file", where=str(self.path))
            done = {}
            for row in reader:
                if None in row.values() or row.get("verdict") in (None, ""):
                    continue  # a line cut short by an interruption: that point is redone
                point = SweepPoint.from_row(self.names, row)
                done[point.key(self.names)] = point
        return done

    def start(self) -> None:
        if self.path is None:
            return
        if not self.path.exists() or self.path.stat().st_size == 0:
            from certify.report.document import write_atomic

            write_atomic(self.path, _csv_text([self.header]))
        else:
            with self.path.open("rb+") as handle:  # a torn last line gets its newline back
                handle.seek(-1, os.SEEK_END)
                if handle.read(1) != b"\n":
                    handle.write(b"\n")

    def append(self, point: SweepPoint) -> None:
        if self.path is None:
            return
        with self.path.open("a", newline="") as handle:
            handle.write(_csv_text([self._row(point)]))
            handle.flush()
            os.fsync(handle.fileno())

    def rewrite(self, points: Iterable[SweepPoint]) -> None:
        if self.path is None:
            return
        from certify.report.document import write_atomic

        write_atomic(self.path, _csv_text([self.header] + [self._row(p) for p in points]))


def _csv_text(rows: Iterable[Sequence[str]]) -> str:
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerows(rows)
    return buffer.getvalue()


# ----------------------------------------------------------------------------------------
# running


def run_sweep(problem: Problem, grid: Mapping[str, Sequence[float]], *, validate: bool = False, workers: int = 2,
              scheduler: Any = None, csv_path: str | Path | None = None, figure_path: str | Path | None = None,
              progress: Progress | None = None) -> SweepResult:
    """Evaluate the verdict at every point of the grid (the Cartesian product of ``grid``'s value lists).

    ``scheduler``: a Dask scheduler address or ``dask.distributed.Client`` (else a local process pool of
    ``workers`` processes; 0 = in this process). ``csv_path``: the journal that makes the sweep resumable.
    ``figure_path``: where the phase diagram PNG goes (None: no figure). On KeyboardInterrupt the points
    finished so far stay in the CSV and the exception propagates.
    """
    started = time.perf_counter()
    grids = {name: [float(v) for v in values] for name, values in grid.items()}
    if not grids:
        raise ProblemError("a sweep needs at least one parameter grid")
    check_grid(problem, grids)
    names = tuple(grids)
    todo_all = [dict(zip(names, combo)) for combo in itertools.product(*grids.values())]
    journal = _Journal(Path(csv_path) if csv_path is not None else None, names, problem.has_input_bounds)
    done = journal.read()
    journal.start()
    resumed = sum(point_key(names, v) in done for v in todo_all)
    todo = [v for v in todo_all if point_key(names, v) not in done]
    finished: dict[tuple[str, ...], SweepPoint] = dict(done)
    count = [resumed]

    def record(point: SweepPoint) -> None:
        journal.append(point)
        finished[point.key(names)] = point
        count[0] += 1
        if progress is not None:
            progress(count[0], len(todo_all), point)

    if todo:
        if scheduler is not None:
            _run_dask(problem, todo, validate, scheduler, record)
        elif workers <= 0:
            for values in todo:
                record(evaluate_point(problem, values, validate))
        else:
            _run_pool(problem, todo, validate, workers, record)
    points = [finished[point_key(names, v)] for v in todo_all]
    journal.rewrite(points)
    result = SweepResult(problem.name, names, grids, points, resumed, journal.path, None,
                         time.perf_counter() - started)
    if figure_path is not None:
        from dataclasses import replace

        result = replace(result, figure=plot_sweep(result, figure_path))
    return result


def _run_pool(problem: Problem, todo: list[dict[str, float]], validate: bool, workers: int,
              record: Callable[[SweepPoint], None]) -> None:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    pool = ProcessPoolExecutor(max_workers=min(workers, len(todo)), mp_context=multiprocessing.get_context("spawn"))
    try:
        futures = [pool.submit(evaluate_point, problem, values, validate) for values in todo]
        for future in as_completed(futures):
            record(future.result())
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()


def _run_dask(problem: Problem, todo: list[dict[str, float]], validate: bool, scheduler: Any,
              record: Callable[[SweepPoint], None]) -> None:
    try:
        from dask.distributed import Client, as_completed
    except ImportError:
        raise ProblemError("a Dask scheduler was given but dask.distributed is not installed "
                           "(pip install 'dask[distributed]')") from None
    own = not isinstance(scheduler, Client)
    try:
        client = Client(scheduler, timeout=30) if own else scheduler
    except (OSError, TimeoutError) as error:
        raise CertifyError(f"cannot connect to the Dask scheduler {scheduler}: {error}") from None
    try:
        remote = client.scatter(problem, broadcast=True)
        futures = [client.submit(evaluate_point, remote, values, validate, pure=False) for values in todo]
        try:
            for future in as_completed(futures):
                record(future.result())
        except BaseException:
            client.cancel(futures)
            raise
    finally:
        if own:
            client.close()


# ----------------------------------------------------------------------------------------
# the phase diagram

COLOURS = {"certified": "#1e8449", "inconclusive": "#e0a526", "refuted": "#c0392b", "error": "#8c8c8c"}
LABELS = {"certified": "certified (minimum phase)", "inconclusive": "inconclusive", "refuted": "refuted (not minimum phase)",
          "error": "could not run"}


HATCHES = {"fixed-input": "", "positive-feedback": "//", "closed-loop": ".."}
"""Hatching of a verdict strip's cells by condition, when a sweep crosses more than one condition."""


def _cells(values: Sequence[float]) -> list[tuple[float, float]]:
    """Each grid value's cell: from the midpoint with its left neighbour to the midpoint with its right one."""
    if len(values) == 1:
        return [(values[0] - 0.5, values[0] + 0.5)]
    mids = [(a + b) / 2 for a, b in itertools.pairwise(values)]
    edges = [values[0] - (mids[0] - values[0])] + mids + [values[-1] + (values[-1] - mids[-1])]
    return list(itertools.pairwise(edges))


def _label(name: str) -> str:
    return r"CBF rate $\gamma_{\min}$" if name == GAMMA_NAME else f"parameter {name}"  # plain text: mathtext makes u_max "u" with subscript "m"


FEASIBILITY_LABELS = {"certified": "filter feasible on the cascade's safe set S_phi (proved)",
                      "refuted": "filter infeasible at a witness state (proved)",
                      "inconclusive": "filter feasibility not decided"}


def _feasibility_strip(strip, cells, points) -> list:
    """The lower half of a 1-D verdict strip: filter feasibility under the input bounds per point."""
    from matplotlib.patches import Patch

    for (lo, hi), p in zip(cells, points):
        if p.feasibility:
            strip.axvspan(lo, hi, ymax=0.5, facecolor=COLOURS[p.feasibility], alpha=0.45, linewidth=0,
                          hatch="..", edgecolor="white")
    strip.text(0.005, 0.75, "minimum phase", transform=strip.transAxes, fontsize=8, va="center")
    strip.text(0.005, 0.25, "filter feasibility under the input bounds", transform=strip.transAxes, fontsize=8,
               va="center")
    present = [v for v in FEASIBILITY_LABELS if any(p.feasibility == v for p in points)]
    return [Patch(facecolor=COLOURS[v], alpha=0.45, hatch="..", label=FEASIBILITY_LABELS[v]) for v in present]


def plot_sweep(result: SweepResult, path: str | Path) -> Path:
    """Phase diagram PNG: 1-D a verdict strip (and gamma_min below when known); 2-D a verdict map and a
    gamma_min heat map.

    Long because it draws one figure (phase diagram, colour legend, axes, annotations) whose parts share the axes and the grid.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    from certify.report.figures import RC, bounded_gamma_panel, gamma_panel

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    present = [v for v in VERDICT_ORDER if any(p.verdict == v for p in result.points)]
    handles = [Patch(facecolor=COLOURS[v], label=LABELS[v]) for v in present]
    has_gamma = any(p.gamma_min is not None or p.gamma_max_bounded is not None for p in result.points)
    with plt.rc_context(RC):
        if len(result.names) == 1:
            name = result.names[0]
            xs = [p.values[name] for p in result.points]
            rows = 2 if has_gamma else 1
            figure, axes = plt.subplots(rows, 1, figsize=(8, 2.0 + 2.4 * (rows - 1)), sharex=True, squeeze=False,
                                        layout="constrained", height_ratios=[1] + [2] * (rows - 1))
            strip = axes[0][0]
            conditions = sorted({p.condition for p in result.points if p.condition})
            hatched = len(conditions) > 1  # more than one condition: hatch each cell by its condition
            feasibility = any(p.feasibility for p in result.points)  # [inputs] bounds: a lower half strip
            for (lo, hi), p in zip(_cells(xs), result.points):
                strip.axvspan(lo, hi, ymin=0.5 if feasibility else 0.0, facecolor=COLOURS[p.verdict], alpha=0.85,
                              linewidth=0, hatch=HATCHES.get(p.condition, "") if hatched else None, edgecolor="white")
            if feasibility:
                handles += _feasibility_strip(strip, _cells(xs), result.points)
            if hatched:
                handles += [Patch(facecolor="white", edgecolor="black", hatch=HATCHES.get(c, ""), label=f"condition: {c}")
                            for c in conditions]
            strip.plot(xs, [0.5] * len(xs), "o", color="white", markersize=3, markeredgecolor="black",
                       markeredgewidth=0.5, label="grid points")
            strip.set_yticks([])
            strip.set_ylim(0, 1)
            strip.grid(False)
            strip.set_xlim(_cells(xs)[0][0], _cells(xs)[-1][1])
            for where, before, after in result.switches():
                lo, hi = where[f"{name}_low"], where[f"{name}_high"]
                for ax in axes[:, 0]:
                    ax.axvline((lo + hi) / 2, color="black", linestyle="--", linewidth=1.0)
                strip.annotate(f"{before} → {after}\nbetween {lo:.3g} and {hi:.3g}", xy=((lo + hi) / 2, 1.0),
                               xytext=(0, 4), textcoords="offset points", ha="center", va="bottom", fontsize=8)
            strip.set_title(f"{result.problem}: verdict vs {name} ({len(xs)} points)", pad=30 if result.switches()
                            else 6)
            if has_gamma:
                ax = axes[1][0]
                if any(p.gamma_max_bounded for p in result.points):  # [inputs] bounds: the admissible gammas
                    bounded_gamma_panel(ax, xs, result.points)
                else:
                    gamma_panel(ax, xs, result.points)
            axes[-1][0].set_xlabel(_label(name))
            figure.legend(handles=handles, loc="outside lower center", ncol=min(len(handles), 4), frameon=False)
        else:
            xname, yname = result.names[:2]
            xs, ys = result.grids[xname], result.grids[yname]
            index = {v: i for i, v in enumerate(VERDICT_ORDER)}
            import numpy as np
            from matplotlib.colors import BoundaryNorm, ListedColormap

            verdicts = np.full((len(ys), len(xs)), np.nan)
            gammas = np.full((len(ys), len(xs)), np.nan)
            for p in result.points:
                i, j = ys.index(p.values[yname]), xs.index(p.values[xname])
                verdicts[i, j] = index[p.verdict]
                if p.gamma_min is not None:
                    gammas[i, j] = p.gamma_min
            xe = [c[0] for c in _cells(xs)] + [_cells(xs)[-1][1]]
            ye = [c[0] for c in _cells(ys)] + [_cells(ys)[-1][1]]
            figure, axes = plt.subplots(1, 2, figsize=(11, 4.4), layout="constrained", squeeze=False)
            cmap = ListedColormap([COLOURS[v] for v in VERDICT_ORDER])
            ax = axes[0][0]
            ax.pcolormesh(xe, ye, verdicts, cmap=cmap, norm=BoundaryNorm(np.arange(-0.5, 4.5), cmap.N),
                          edgecolors="white", linewidth=0.3)
            ax.set_title(f"{result.problem}: verdict")
            ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.15), ncol=2, frameon=False)
            ax = axes[0][1]
            if np.isfinite(gammas).any():
                mesh = ax.pcolormesh(xe, ye, np.ma.masked_invalid(gammas), cmap="viridis")
                figure.colorbar(mesh, ax=ax, label=r"certified $\gamma_{\min}$")
                ax.set_title(r"smallest certified $\gamma_{\min}$ (blank: none)")
            else:
                ax.text(0.5, 0.5, "gamma_min not available\n(the gamma stage did not fill it)", ha="center",
                        va="center", transform=ax.transAxes, color="0.4")
                ax.set_title(r"$\gamma_{\min}$")
            for ax in axes[0][:1] if not np.isfinite(gammas).any() else axes[0]:
                ax.set_xlabel(_label(xname))
                ax.set_ylabel(_label(yname))
                ax.grid(False)
            if not np.isfinite(gammas).any():
                axes[0][1].set_axis_off()
        figure.savefig(path)
        plt.close(figure)
    return path


__all__ = ["SweepPoint", "SweepResult", "check_grid", "evaluate_point", "gamma_profile", "parse_grid", "plot_sweep",
           "run_sweep",
           "variant"]
