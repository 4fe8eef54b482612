"""`certify check`: saved certificates re-verify from the file alone; tampering is caught."""

import copy
import json

import pytest

from certify.certificate.check import check_certificate
from certify.cli import main

from helpers import bundled, shared_certificate


@pytest.fixture(scope="module")
def saved():
    names = ["linear-siso-minphase", "linear-siso-nonminphase", "linear-complex-pair", "polynomial-duffing"]
    return {name: json.loads(json.dumps(shared_certificate(bundled(name)).to_json())) for name in names}


@pytest.mark.parametrize("name", ["linear-siso-minphase", "linear-siso-nonminphase", "linear-complex-pair",
                                  "polynomial-duffing"])
def test_untouched_certificates_pass(saved, name):
    report = check_certificate(copy.deepcopy(saved[name]))
    assert report.passed, report.failures()


def _tamper(data, path, factor=1.01, offset=0.0):
    target = data
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = target[path[-1]] * factor + offset
    return data


def test_tampered_gram_entry_fails(saved):
    data = copy.deepcopy(saved["linear-complex-pair"])
    data["proof"]["saturated_piece"]["gram"][1][2] += 1e-3
    report = check_certificate(data)
    assert not report.passed and any("Gram" in f for f in report.failures())


def test_tampered_quadratic_V_fails(saved):
    data = copy.deepcopy(saved["linear-siso-minphase"])
    data["V"]["P_exact"][0][0] = "-1"
    report = check_certificate(data)
    assert not report.passed and any("P" in f for f in report.failures())


def test_tampered_polynomial_V_coefficient_fails(saved):
    data = copy.deepcopy(saved["polynomial-duffing"])
    data["V"]["polynomial"]["coefficients"][0] *= 1.0001
    report = check_certificate(data)
    assert not report.passed and any("V" in f for f in report.failures())


def test_tampered_sos_gram_fails(saved):
    data = copy.deepcopy(saved["polynomial-duffing"])
    gram = next(g for g in data["proof"]["sos"]["grams"] if g["name"].startswith("V_decrease"))
    gram["gram"][0][0] -= 10.0  # a negative eigenvalue
    assert not check_certificate(data).passed


def test_tampered_refutation_fails(saved):
    data = copy.deepcopy(saved["linear-siso-nonminphase"])
    data["proof"]["eigenvalue"] = [-1.0, 0.0]
    assert not check_certificate(data).passed


def test_cli_check_exit_codes(saved, tmp_path, capsys):
    good = tmp_path / "good.json"
    good.write_text(json.dumps(saved["polynomial-duffing"]))
    assert main(["check", str(good)]) == 0
    bad_data = copy.deepcopy(saved["polynomial-duffing"])
    bad_data["V"]["polynomial"]["coefficients"][0] += 0.01
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(bad_data))
    capsys.readouterr()
    assert main(["check", str(bad)]) == 1
    out = capsys.readouterr().out
    # V is proved SOS for the stored V exactly (the edit may still be SOS); its decrease identities fail
    assert "NO LONGER HOLDS" in out and "FAIL  SOS identities rebuilt from V" in out
    assert main(["check", str(tmp_path / "missing.json")]) == 2


def test_structural_refutation_is_rechecked():
    data = json.loads(json.dumps(shared_certificate(bundled("unicycle-wall")).to_json()))
    assert check_certificate(copy.deepcopy(data)).passed
    data["proof"]["equations"] = ["sin(theta)"]  # a zero dynamics that does have equilibria
    assert not check_certificate(data).passed
