"""Every internal error (a bug) is one line on stderr and exit 1; `--debug` adds the traceback.

Before: `certify gamma` printed a raw traceback on the singular-A_eta crash, and only `run` had a
`--debug` flag. The errors here are injected by monkeypatching a pipeline function.
"""

from __future__ import annotations

import json

import pytest

from certify.cli import main

from helpers import PROBLEMS

PROBLEM = str(PROBLEMS / "linear-siso-minphase.toml")


def _boom(*args, **kwargs):
    raise RuntimeError("injected\nfailure")


def _inject(monkeypatch, command: str) -> None:
    if command == "run":
        monkeypatch.setattr("certify.pipeline.run.run_problem", _boom)
    elif command == "gamma":
        monkeypatch.setattr("certify.synthesis.verdict.certify_problem", _boom)
    else:
        monkeypatch.setattr("certify.certificate.check.check_certificate", _boom)


def _arguments(command: str, tmp_path) -> list[str]:
    if command == "run":
        return ["run", PROBLEM, "--out", str(tmp_path / "out"), "--no-validation", "--quiet"]
    if command == "gamma":
        return ["gamma", PROBLEM, "--quiet"]
    certificate = tmp_path / "certificate.json"
    certificate.write_text(json.dumps({"verdict": "certified", "schema_version": "1.0", "method": "lmi-fixed-input"}))
    return ["check", str(certificate)]


@pytest.mark.parametrize("command", ["run", "gamma", "check"])
def test_an_internal_error_is_one_line_and_exit_1(command, monkeypatch, tmp_path, capsys):
    _inject(monkeypatch, command)
    assert main(_arguments(command, tmp_path)) == 1
    lines = capsys.readouterr().err.strip().splitlines()
    subject = " on linear-siso-minphase" if command == "run" else ""
    assert lines == [f"certify: internal error in {command}{subject} (RuntimeError: injected failure): rerun with "
                     "--debug for the traceback"]


@pytest.mark.parametrize("command", ["run", "gamma", "check"])
@pytest.mark.parametrize("where", ["before", "after"])
def test_debug_prints_the_traceback(command, where, monkeypatch, tmp_path, capsys):
    _inject(monkeypatch, command)
    arguments = _arguments(command, tmp_path)
    arguments = ["--debug", *arguments] if where == "before" else [*arguments, "--debug"]
    assert main(arguments) == 1
    err = capsys.readouterr().err
    assert "Traceback (most recent call last)" in err and "RuntimeError: injected" in err
    assert err.strip().splitlines()[-1].startswith(f"certify: internal error in {command}")


def test_without_debug_there_is_no_traceback_even_from_a_deep_crash(monkeypatch, tmp_path, capsys):
    """An exception raised deep inside numpy (the old singular-matrix crash) is one line too."""
    import numpy as np

    def singular(*args, **kwargs):
        return np.linalg.solve(np.zeros((2, 2)), np.ones(2))

    monkeypatch.setattr("certify.synthesis.verdict.certify_problem", singular)
    assert main(["gamma", PROBLEM, "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.count("\n") == 1 and "LinAlgError: Singular matrix" in err
