"""Figures of closed-loop runs (paper Sections V-VI), matplotlib Agg, one style.

``plot_comparison`` draws several runs of one problem on shared axes (one panel per signal);
``paper_figures`` re-creates the paper's figure for a bundled problem under
``results/<problem>/``. Line styles follow the paper: black dashed (unfiltered / baseline /
reference), red dash-dotted (plain filter / gamma = 2), blue solid (the designed controller).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from certify.validation.simulate import SimulationResult  # noqa: E402

STYLES = (
    {"color": "black", "linestyle": "--", "linewidth": 1.6},
    {"color": "#c0392b", "linestyle": "-.", "linewidth": 1.6},
    {"color": "#1f4e9c", "linestyle": "-", "linewidth": 1.8},
    {"color": "#27ae60", "linestyle": ":", "linewidth": 1.8},
)
RC = {
    "font.size": 10, "axes.titlesize": 10, "axes.labelsize": 10, "legend.fontsize": 9,
    "axes.grid": True, "grid.alpha": 0.3, "axes.spines.top": False, "axes.spines.right": False,
    "figure.dpi": 110, "savefig.dpi": 150, "savefig.bbox": "tight",
}


@dataclass(frozen=True)
class Signal:
    """One panel: what to plot and how to label it.

    ``kind`` is "state", "input", "eta", "h" or "mu"; ``name`` a state/input name or an eta
    index (0-based); ``scale`` multiplies the values (e.g. 180/pi for degrees); ``lines`` are
    horizontal reference lines (value, label).
    """

    kind: str
    name: str | int | None = None
    label: str = ""
    unit: str = ""
    scale: float = 1.0
    lines: tuple[tuple[float, str], ...] = ()
    ylim: tuple[float, float] | None = None

    def values(self, result: SimulationResult) -> tuple[np.ndarray, np.ndarray]:
        if self.kind == "state":
            data = result.state(str(self.name))
            t = result.t
        elif self.kind == "input":
            data = result.u[:, result.inputs.index(str(self.name))]
            t = result.t[:-1]
        elif self.kind == "eta":
            data = result.eta[:, int(self.name)]
            t = result.t
        elif self.kind == "h":
            data, t = result.h, result.t
        elif self.kind == "mu":
            data, t = result.mu, result.t[:-1]
        else:
            raise ValueError(f"unknown signal kind {self.kind!r}")
        return t, data * self.scale

    def ylabel(self) -> str:
        return f"{self.label} [{self.unit}]" if self.unit else self.label


def default_signals(result: SimulationResult) -> list[Signal]:
    """Every state, then every input."""
    signals = [Signal("state", s, f"${_tex(s)}$") for s in result.states]
    signals += [Signal("input", u, f"${_tex(u)}$") for u in result.inputs]
    return signals


def _tex(name: str) -> str:
    greek = {"theta": r"\theta", "thetadot": r"\dot\theta", "sdot": r"\dot s", "eta": r"\eta"}
    if name in greek:
        return greek[name]
    head = name.rstrip("0123456789")
    tail = name[len(head):]
    return f"{greek.get(head, head)}_{{{tail}}}" if tail else greek.get(head, head)


def plot_comparison(results: Sequence[SimulationResult], labels: Sequence[str], path: str | Path,
                    title: str = "", signals: Sequence[Signal] | None = None, columns: int | None = None,
                    styles: Sequence[int] | None = None) -> Path:
    """Draw ``results`` (runs of one problem) on shared panels and write a PNG to ``path``.

    ``styles`` picks entries of STYLES per run (default 0, 1, 2, ...).
    Runs that stopped early (blow-up) end where they stopped, marked with an x.
    """
    if not results:
        raise ValueError("plot_comparison needs at least one result")
    if len(labels) != len(results):
        raise ValueError("one label per result")
    signals = list(signals) if signals is not None else default_signals(results[0])
    count = len(signals)
    columns = columns or (count if count <= 3 else (2 if count == 4 else 3))
    rows = math.ceil(count / columns)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with plt.rc_context(RC):
        figure, axes = plt.subplots(rows, columns, figsize=(4.2 * columns, 2.6 * rows + 0.6), squeeze=False,
                                    sharex=True, layout="constrained")
        flat = axes.ravel()
        t_end = max(r.t_requested for r in results)
        for ax, signal in zip(flat, signals):
            for index, (result, label) in enumerate(zip(results, labels)):
                t, values = signal.values(result)
                style = STYLES[(styles[index] if styles is not None else index) % len(STYLES)]
                ax.plot(t, values, label=label, **style)
                if result.blew_up and len(t):
                    ax.plot(t[-1], values[-1], marker="x", color=style["color"], markersize=8)
            for value, text in signal.lines:
                ax.axhline(value, color="0.45", linewidth=1.0, linestyle=(0, (1, 2)))
                ax.annotate(text, xy=(1.0, value), xycoords=("axes fraction", "data"), xytext=(-3, 3),
                            textcoords="offset points", ha="right", va="bottom", fontsize=8, color="0.3")
            ax.set_ylabel(signal.ylabel())
            ax.set_xlim(0, t_end)
            if signal.ylim is not None:
                ax.set_ylim(*signal.ylim)
        for ax in flat[count:]:
            ax.set_visible(False)
        for ax in axes[-1]:
            ax.set_xlabel("time t [s]")
        for column in range(columns):  # x labels also under the last visible panel of each column
            visible = [axes[r][column] for r in range(rows) if r * columns + column < count]
            if visible:
                visible[-1].set_xlabel("time t [s]")
                visible[-1].tick_params(labelbottom=True)
        handles, names = flat[0].get_legend_handles_labels()
        names = [f"{name} (blew up at t = {r.t_final:.1f} s)" if r.blew_up else name
                 for name, r in zip(names, results)]
        legend = figure.legend(handles, names, loc="outside upper center", ncol=len(results), frameon=False,
                               title=title or None)
        if title:
            legend.get_title().set_fontsize(11)
        figure.savefig(path)
        plt.close(figure)
    return path


# ----------------------------------------------------------------------------------------
# the paper's figures

DEG = 180.0 / math.pi


def _linear_siso(problem, run, out: Path, a_text: str) -> list[Path]:
    from certify.analysis.reference import reference_expressions

    _, x_e = reference_expressions(problem)
    results = [run("reference"), run("filter")]
    signals = [
        Signal("state", "x1", "$x_1$ (CBF output h)", lines=((0.0, "x1 = 0"),)),
        Signal("state", "x2", "$x_2$"),
        Signal("state", "x3", r"$x_3$ (internal state $\eta$)", lines=((x_e[2], f"x_e3 = {x_e[2]:g}"),)),
        Signal("input", "u", "input $u$"),
    ]
    path = plot_comparison(results, ["Unfiltered (LQR)", "CBF-filtered"], out / "linear-sys-ex.png",
                           f"Linear single-input system, {a_text} (paper Fig. linear-sys-ex)", signals,
                           styles=(0, 2))
    return [path]


def _cartpole_drag(problem, run, out: Path) -> list[Path]:
    results = [run("baseline"), run("minphase", gamma=2.0), run("minphase", gamma=10.0)]
    theta_max = float(problem.parameters["theta_max"]) * DEG
    signals = [
        Signal("state", "theta", r"pole angle $\theta$", "deg", DEG,
               ((theta_max, f"+{theta_max:.0f} deg"), (-theta_max, f"-{theta_max:.0f} deg"))),
        Signal("eta", 0, r"cart position $s = \eta_1$"),
        Signal("eta", 1, r"$\eta_2 = \dot s\cos\theta - \dot\theta + b s$"),
        Signal("state", "sdot", r"cart velocity $\dot s$"),
        Signal("input", "u", "force $u$ (axis clipped)", ylim=(-12.0, 12.0)),
        Signal("h", None, r"$h = \cos\theta - \cos\theta_{max}$"),
    ]
    labels = ["Baseline ($\\mu = 0$)", "Min phase ctrl, $\\gamma = 2$", "Min phase ctrl, $\\gamma = 10$"]
    return [plot_comparison(results, labels, out / "cart-pole.png",
                            "Cart-pole with drag (paper Fig. cart-pole)", signals)]


def _linear_mimo(problem, run, out: Path) -> list[Path]:
    results = [run("plain"), run("filter")]
    signals = [
        Signal("state", "x1", "$x_1$ (CBF output h)", lines=((0.0, "x1 = 0"),)),
        Signal("state", "x2", "$x_2$"),
        Signal("state", "x3", r"$x_3 = \eta$"),
        Signal("input", "u1", "input $u_1$"),
        Signal("input", "u2", "input $u_2$"),
    ]
    labels = ["Plain CBF filter", "CBF filter + equality (eq. linear-mimo-ex-internal)"]
    return [plot_comparison(results, labels, out / "linear-mimo.png",
                            "Linear two-input system, a = 1 (paper Fig. linear-mimo)", signals, styles=(0, 2))]


def _cartpole_mimo(problem, run, out: Path) -> list[Path]:
    results = [run("reference"), run("plain"), run("clf-cbf-qp")]
    theta_max = float(problem.parameters["theta_max"]) * DEG
    target = float(problem.parameters["theta_target"]) * DEG
    signals = [
        Signal("state", "theta", r"pole angle $\theta$", "deg", DEG,
               ((theta_max, f"theta_max = {theta_max:.0f} deg"), (target, f"target {target:.0f} deg"))),
        Signal("state", "s", r"cart position $s = \eta_1$", "m"),
        Signal("input", "u1", "force $u_1$"),
        Signal("input", "u2", "torque $u_2$"),
    ]
    labels = ["Reference (IO linearisation)", "Plain CBF filter", "CLF-CBF-QP"]
    return [plot_comparison(results, labels, out / "cart-pole-mimo.png",
                            "Cart-pole with force and torque (paper Fig. cart-pole-mimo)", signals)]


PAPER_FIGURES: dict[str, Callable] = {
    "linear-siso-minphase": lambda p, run, out: _linear_siso(p, run, out, "a = -1 (minimum phase)"),
    "linear-siso-nonminphase": lambda p, run, out: _linear_siso(p, run, out, "a = 1 (not minimum phase)"),
    "cartpole-drag": _cartpole_drag,
    "linear-mimo": _linear_mimo,
    "cartpole-mimo": _cartpole_mimo,
}


def paper_figures(problem, out_dir: str | Path = "results", *, t_final: float | None = None,
                  progress: Callable[[str], None] | None = None) -> list[Path]:
    """Re-create the paper's figure(s) for one of the bundled problems under ``out_dir/<name>/``.

    Runs that blow up are stopped at |x|_inf = 1e3 so the panels keep a readable scale.
    Raises KeyError for a problem without a paper figure.
    """
    from certify.validation.simulate import simulate

    if problem.name not in PAPER_FIGURES:
        raise KeyError(f"no paper figure for problem '{problem.name}' (have: {', '.join(PAPER_FIGURES)})")
    out = Path(out_dir) / problem.name

    def run(controller: str, **options) -> SimulationResult:
        if progress is not None:
            progress(f"{problem.name}: {controller} {options or ''}".strip())
        return simulate(problem, controller, t_final=t_final, blowup_bound=1e3, **options)

    return PAPER_FIGURES[problem.name](problem, run, out)


def gamma_panel(ax, xs: Sequence[float], points) -> None:
    """A 1-D sweep's gamma panel without input bounds: the certified gamma_min and Theorem 2's bound per point."""
    known = [(x, p.gamma_min) for x, p in zip(xs, points) if p.gamma_min is not None]
    if known:
        ax.plot(*zip(*known), "o-", color="#1f4e9c", label=r"certified $\gamma_{\min}$")
    theorem = [(x, p.gamma_min_theorem) for x, p in zip(xs, points) if p.gamma_min_theorem is not None]
    if theorem:
        ax.plot(*zip(*theorem), "s--", color="0.4", label="Theorem 2 bound")
        ax.set_yscale("log")
    ax.set_ylabel(r"$\gamma_{\min}$")
    ax.legend(frameon=False)


def bounded_gamma_panel(ax, xs: Sequence[float], points) -> None:
    """A 1-D sweep's gamma panel under input bounds: the admissible gamma interval [gamma_lo, gamma_max] as a bar per
    parameter value (docs/input-bounds.md, certify/gamma/bounded.py: x0 needs only inputs in U along the certified
    composite W), its top joined across the sweep.

    The bars' lower end is the smallest admissible gamma of the search grid (2^-4 .. 2^2 gamma_ref), so it is where
    the search starts, not a limit: the legend says so. The unbounded gamma_min is drawn as a reference line only
    when it is a threshold (``gamma_matters``); for a fixed input every gamma tried is certified without bounds, and
    its "gamma_min" (the smallest gamma tried) would read as a lower limit that the bounded bars undercut."""
    from matplotlib.lines import Line2D

    step = min((b - a for a, b in zip(xs, xs[1:])), default=1.0)
    bars = [(x, p.gamma_lo_bounded, p.gamma_max_bounded) for x, p in zip(xs, points)
            if p.gamma_lo_bounded is not None and p.gamma_max_bounded is not None]
    ax.bar([x for x, _, _ in bars], [hi - lo for _, lo, hi in bars], bottom=[lo for _, lo, _ in bars],
           width=0.6 * step, color="#b5651d", alpha=0.45, edgecolor="#b5651d",
           label=r"admissible $\gamma$ under the bounds: proved for every $\gamma$ in the bar (x0 needs only u in U)")
    ax.plot([x for x, _, _ in bars], [hi for _, _, hi in bars], "v-", color="#b5651d",
            label=r"its top $\gamma_{\max}$: the input bounds cap $\gamma$")
    missing = [x for x, p in zip(xs, points) if p.gamma_max_bounded is None]
    lows = {p.gamma_grid_low for p in points if p.gamma_grid_low is not None}
    handles_extra = []
    if len(lows) == 1:
        (low,) = lows
        ax.axhline(low, color="0.25", linestyle=":", linewidth=1.4,
                   label=rf"lowest $\gamma$ searched, {low:g} (the first point of the search grid, factor 2 "
                         "apart): the bars' lower end, not a limit")
        if missing:
            ax.plot(missing, [low] * len(missing), "x", color="0.25", label=r"no admissible $\gamma$ on the grid")
    threshold = [(x, p.gamma_min) for x, p in zip(xs, points) if p.gamma_matters and p.gamma_min is not None]
    if threshold:
        ax.plot(*zip(*threshold), "o--", color="#1f4e9c",
                label=r"without bounds: certified $\gamma_{\min}$ (a threshold: smaller $\gamma$ not certified)")
    elif any(p.gamma_matters is False for p in points):
        handles_extra.append(Line2D([], [], linestyle="none", label=r"without bounds every $\gamma$ tried is "
                                    r"certified (fixed input: $\gamma$ does not matter): no unbounded $\gamma_{\min}$"))
    values = [v for _, lo, hi in bars for v in (lo, hi)] + list(lows)
    if values:  # room below the lowest gamma (the dotted line shows) and above the bars for the legend
        ax.set_ylim(min(values) / 1.6, max(values) * 9)
    ax.set_yscale("log")
    ax.set_ylabel(r"CBF rate $\gamma$ (min $\gamma_i$)")
    handles, _ = ax.get_legend_handles_labels()
    ax.legend(handles=handles + handles_extra, frameon=False, fontsize=7.5, loc="upper left")
