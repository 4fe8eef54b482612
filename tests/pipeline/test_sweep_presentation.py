"""Sweep presentation: grid values at the grid's precision, condition changes shown, blank gamma_min explained."""

from __future__ import annotations

from certify.pipeline.sweep import SweepPoint, SweepResult, grid_values, parse_grid, plot_sweep


def test_grid_values_are_rounded_to_the_grids_precision():
    values = grid_values(-2.0, 2.0, 41)
    assert values[17] == -0.3 and values[20] == 0.0 and repr(values[17]) == "-0.3"
    assert grid_values(0.0, 1.0, 5) == [0.0, 0.25, 0.5, 0.75, 1.0]
    assert parse_grid("a=-1:1:21")[1][7] == -0.3
    assert all(abs(v - (-2 + 0.1 * i)) < 1e-12 for i, v in enumerate(values))  # rounding moves no value


def _points(*cells):
    return [SweepPoint({"a": a}, verdict, condition) for a, verdict, condition in cells]


def test_a_change_of_condition_is_a_switch_and_is_drawn(tmp_path):
    result = SweepResult("p", ("a",), {"a": [0.0, 1.0, 2.0, 3.0]},
                         _points((0.0, "certified", "fixed-input"), (1.0, "certified", "fixed-input"),
                                 (2.0, "certified", "positive-feedback"), (3.0, "refuted", "positive-feedback")))
    assert result.switches() == [({"a_low": 1.0, "a_high": 2.0}, "certified (fixed-input)",
                                  "certified (positive-feedback)"),
                                 ({"a_low": 2.0, "a_high": 3.0}, "certified", "refuted")]
    path = plot_sweep(result, tmp_path / "sweep.png")
    assert path.read_bytes()[:4] == b"\x89PNG"


def test_blank_gamma_min_reason_round_trips_through_the_csv_row():
    point = SweepPoint({"a": 1.0}, "certified", "fixed-input", note="gamma_min blank: no composite certificate")
    names = ("a",)
    header = list(names) + ["verdict", "condition", "method", "gamma_min", "gamma_min_theorem", "seconds", "error",
                            "note"]
    again = SweepPoint.from_row(names, dict(zip(header, point.row(names))))
    assert again.note == point.note and again.gamma_min is None


def _bounded_panel_labels(points):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from certify.report.figures import bounded_gamma_panel

    figure, ax = plt.subplots()
    bounded_gamma_panel(ax, [p.values["u_max"] for p in points], points)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    low, _ = ax.get_ylim()
    plt.close(figure)
    return labels, low


def test_bounded_panel_names_the_grid_floor_and_draws_gamma_min_only_as_a_threshold():
    def point(u_max, top, matters, gamma_min=0.25):
        return SweepPoint({"u_max": u_max}, "certified", "fixed-input", gamma_min=gamma_min,
                          gamma_max_bounded=top, gamma_lo_bounded=None if top is None else 0.125,
                          gamma_grid_low=0.125, gamma_matters=matters)

    fixed = [point(1.0, None, False), point(2.0, 0.37, False), point(3.0, 0.55, False)]
    labels, low = _bounded_panel_labels(fixed)
    assert any("lowest" in t and "0.125" in t and "not a limit" in t for t in labels)
    assert any("no admissible" in t for t in labels)  # u_max = 1 has no bar: marked on the floor
    assert not any("certified $\\gamma_{\\min}$" in t for t in labels)  # gamma does not matter: no unbounded line
    assert any("does not matter" in t for t in labels)
    assert low < 0.125  # the floor line is inside the axes, not on its edge
    threshold = [point(2.0, 0.37, True, 0.2), point(3.0, 0.55, True, 0.3)]
    labels, _ = _bounded_panel_labels(threshold)
    assert any("without bounds: certified" in t for t in labels) and not any("does not matter" in t for t in labels)
