"""The [synthesis] table and `certify run --synthesis KEY=VALUE`: degrees, cone, time budget.

Truths: the cubic problem (tests/system/nonlinear_suite/cubic-user-kappa-regional.toml) has a
quadratic certificate (its header), so asking for degree 4 only must give a degree-4 V; a budget
that is spent before the first solve must stop the escalation and say so; every certificate checks.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest

from certify.certificate.check import check_certificate
from certify.cli import main
from certify.errors import ProblemError
from certify.model.problem import problem_from_text
from certify.model.synthesis_settings import SynthesisSettings, parse_overrides, parse_synthesis, with_overrides
from certify.synthesis.verdict import certify_problem

SUITE = Path(__file__).resolve().parents[1] / "system" / "nonlinear_suite"


def _problem(name: str, synthesis: dict | None = None):
    """The suite problem with a [synthesis] table appended to its text (so the certificate's provenance holds)."""
    text = (SUITE / f"{name}.toml").read_text()
    if synthesis is not None:
        text += "\n[synthesis]\n" + "".join(f"{k} = {json.dumps(v)}\n" for k, v in synthesis.items())
    assert tomllib.loads(text).get("synthesis", {}) == (synthesis or {})
    return problem_from_text(text, source=f"{name}.toml")


def _fail(key, message):
    return ProblemError(message, where="test", key=key)


def test_defaults_and_parsing():
    assert parse_synthesis({}, _fail) == SynthesisSettings()
    settings = parse_synthesis({"v_degree": 4, "multiplier_degree": 2, "cone": "dsos", "time_budget": 5}, _fail)
    assert settings == SynthesisSettings((4,), 2, "dsos", 5.0)
    assert parse_overrides(["v_degree=2,4", "cone=sdsos", "time_budget=2.5"], _fail) == {
        "v_degree": [2, 4], "cone": "sdsos", "time_budget": 2.5}
    for bad in ({"v_degree": 0}, {"v_degree": []}, {"v_degree": True}, {"multiplier_degree": 3},
                {"cone": "psd"}, {"time_budget": float("inf")}, {"alternations": -1}, {"alternations": 2.5},
                {"alternation": 3}):
        with pytest.raises(ProblemError):
            parse_synthesis(bad, _fail)


def test_degree_four_only_gives_a_degree_four_certificate():
    certificate = certify_problem(_problem("cubic-user-kappa-regional", {"v_degree": [4]}))
    data = json.loads(certificate.dumps())
    assert data["verdict"] == "certified" and data["V"]["degree"] == 4
    assert check_certificate(data).passed


@pytest.mark.parametrize("cone", ["sdsos", "dsos"])
def test_inner_cones_give_checked_certificates_or_say_what_was_tried(cone):
    data = json.loads(certify_problem(_problem("angle-cbf-trig-kappa", {"cone": cone})).dumps())
    assert check_certificate(data).passed
    if data["verdict"] != "certified":
        assert f"cone {cone}" in data["reason"]


def test_a_spent_budget_stops_the_escalation_and_says_so():
    data = json.loads(certify_problem(_problem("angle-cbf-trig-kappa", {"time_budget": 1e-9})).dumps())
    assert data["verdict"] == "inconclusive"
    assert "time budget 1e-09 s spent" in data["reason"] and "V degree 2 then 4" in data["reason"]


def test_the_command_line_overrides_the_table(tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["run", str(SUITE / "cubic-user-kappa-regional.toml"), "--out", str(out), "--no-validation",
                 "--quiet", "--synthesis", "v_degree=4"])
    assert code == 0
    data = json.loads((out / "cubic-user-kappa-regional" / "certificate.json").read_text())
    assert data["V"]["degree"] == 4
    code = main(["run", str(SUITE / "cubic-user-kappa-regional.toml"), "--out", str(out), "--synthesis", "cone=psd"])
    assert code == 2 and "synthesis.cone" in capsys.readouterr().err
    assert with_overrides(_problem("exp-slope"), []).synthesis == SynthesisSettings()
