"""`certify analyze`: text, LaTeX and the JSON keys of problem-format.md."""

import json

from certify.cli import main

from helpers import PROBLEMS

REQUIRED = {"relative_degree", "xi", "phi", "mu", "k", "gamma", "Gamma", "A_gamma", "T", "eta",
            "internal_dynamics", "zero_dynamics", "singular_set", "linear", "warnings"}


def test_json_has_the_contract_keys(capsys):
    assert main(["analyze", str(PROBLEMS / "linear-siso-minphase.toml"), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert REQUIRED <= set(data)
    assert {"A_eta", "B_eta"} <= set(data)
    assert data["relative_degree"] == 2 and data["Gamma"] == [1 / 6, 1 / 3]
    assert data["A_gamma"] == [[-2.0, 1.0], [0.0, -3.0]]
    assert data["singular_set"] == [] and data["linear"] is True


def test_json_for_a_folder_is_a_list(capsys):
    assert main(["analyze", str(PROBLEMS), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert len(data) == len(list(PROBLEMS.glob("*.toml")))
    cartpole = next(d for d in data if d["problem"] == "cartpole-drag")
    assert cartpole["singular_set"] == ["theta = 0"] and cartpole["linear"] is False
    assert any("one-to-one" in w for w in cartpole["warnings"])


def test_text_and_latex(capsys):
    assert main(["analyze", str(PROBLEMS / "cartpole-drag.toml")]) == 0
    text = capsys.readouterr().out
    assert "relative degree r = 2" in text and "singular set" in text and "warning:" in text
    assert main(["analyze", str(PROBLEMS / "cartpole-drag.toml"), "--latex"]) == 0
    assert r"\Gamma" in capsys.readouterr().out


def test_usage_errors_exit_2(capsys):
    assert main(["analyze", "no-such-file.toml"]) == 2
    assert "file not found" in capsys.readouterr().err
