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
