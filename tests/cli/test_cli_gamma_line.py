"""`certify gamma`'s first line: every blank says why, and a fixed input is not presented as a bisection."""

from certify.cli.gamma import _summary_line


def test_fixed_input_lists_the_gammas_checked_and_explains_blanks():
    out = {"gamma_min": None, "gamma_min_theorem": None, "gamma_matters": False, "bracket": [None, None],
           "theorem": {"reason": "the zero-dynamics certificate has no alpha constants"},
           "steps": [{"outcome": "not certified"}] * 7, "reason": "fixed input (kappa constant): ...; not at 1"}
    line = _summary_line("p", out)
    assert line.startswith("p: no certified gamma_min (fixed input (kappa constant): ...)")
    assert "theorem bound not available (the zero-dynamics certificate has no alpha constants)" in line
    assert line.endswith("fixed input: 7 gammas checked, W certified at 0") and "bracket" not in line


def test_positive_feedback_shows_its_bracket():
    out = {"gamma_min": 9.576, "gamma_min_theorem": 50.0, "gamma_matters": True, "bracket": [9.47, 9.576],
           "steps": [], "reason": ""}
    assert _summary_line("p", out) == "p: gamma_min = 9.576 (certified); theorem bound 50; bisection bracket [9.47, 9.576]"
