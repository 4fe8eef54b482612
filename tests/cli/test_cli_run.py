"""`certify run`: certificates written atomically, the run JSON contract, bad input writes nothing."""

import json
import shutil

from certify.cli import main

from helpers import PROBLEMS

RUN_KEYS = {"problem", "verdict", "condition", "reason", "gamma_min", "gamma_min_theorem", "region",
            "x0_in_region", "certificate", "validation"}


def test_run_writes_a_certificate_and_prints_the_contract(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", str(PROBLEMS / "linear-siso-minphase.toml"), "--out", str(out), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert RUN_KEYS <= set(data)
    assert data["verdict"] == "certified" and data["condition"] == "fixed-input"
    saved = json.loads((out / "linear-siso-minphase" / "certificate.json").read_text())
    assert saved["schema_version"] and saved["meta"]["problem_sha256"]
    assert data["validation"]["filter_from_x0"]["bounded"] is True
    written = sorted(p.name for p in (out / "linear-siso-minphase").iterdir())
    assert written == ["certificate.json", "report.html", "report.md"]  # and no temporary files left behind
    assert main(["check", data["certificate"]]) == 0


def test_bad_input_writes_nothing(tmp_path, capsys):
    folder = tmp_path / "problems"
    folder.mkdir()
    shutil.copy(PROBLEMS / "acc.toml", folder / "acc.toml")
    shutil.copy(PROBLEMS.parent / "tests" / "bad_problems" / "huge-exponent.toml", folder / "zz-bad.toml")
    out = tmp_path / "out"
    assert main(["run", str(folder), "--out", str(out)]) == 2
    assert "power too large" in capsys.readouterr().err
    assert not out.exists()  # every file is validated before anything is written
