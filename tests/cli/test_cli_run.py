"""`certify run`: certificates written atomically, the run JSON contract, bad input writes nothing."""

import json
import shutil

from certify.cli import main

from helpers import PROBLEMS


def _umask() -> int:
    import os

    mask = os.umask(0)
    os.umask(mask)
    return mask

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
    assert data["filter"] == {"verdict": "bounded in simulation", "evidence": "simulation",
                              "reason": "from x0 h stayed >= 0 and the whole state stayed bounded (converged)"}
    assert data["verdict_line"][0].startswith("CBF minimum phase: certified (fixed input; full state bounded for every")
    written = sorted(p.name for p in (out / "linear-siso-minphase").iterdir())
    assert {"certificate.json", "report.html", "report.md", "run-info.json"} <= set(written)
    assert not [name for name in written if name.startswith(".")]  # no temporary files left behind
    for name in written:  # the mode a plain open() gives under the umask, not mkstemp's 0600
        assert (out / "linear-siso-minphase" / name).stat().st_mode & 0o777 == 0o666 & ~_umask(), name
    info = json.loads((out / "linear-siso-minphase" / "run-info.json").read_text())
    assert info["timings"] and "wall_time" not in json.dumps(saved)  # timings live beside the certificate
    assert main(["check", data["certificate"]]) == 0


def test_a_bad_file_in_a_folder_is_reported_and_the_others_still_run(tmp_path, capsys):
    folder = tmp_path / "problems"
    folder.mkdir()
    shutil.copy(PROBLEMS / "acc.toml", folder / "acc.toml")
    shutil.copy(PROBLEMS.parent / "tests" / "bad_problems" / "huge-exponent.toml", folder / "zz-bad.toml")
    out = tmp_path / "out"
    assert main(["run", str(folder), "--out", str(out), "--no-validation", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "power too large" in err and "zz-bad.toml" in err
    assert (out / "acc" / "certificate.json").exists()  # the good problem was still run


def test_a_single_bad_file_writes_nothing(tmp_path, capsys):
    out = tmp_path / "out"
    bad = PROBLEMS.parent / "tests" / "bad_problems" / "huge-exponent.toml"
    assert main(["run", str(bad), "--out", str(out)]) == 2
    assert "power too large" in capsys.readouterr().err
    assert not out.exists()


def test_check_takes_several_certificates(capsys):
    committed = PROBLEMS.parent / "results"
    paths = [str(committed / name / "certificate.json") for name in ("acc", "unicycle-wall")]
    assert main(["check", *paths, "--json"]) == 0
    records = json.loads(capsys.readouterr().out)
    assert [r["certificate"] for r in records] == paths and all(r["passed"] for r in records)
    assert main(["check", *paths, "--x0", "0", "0"]) == 2  # --x0 needs one certificate
