"""``cf.check``: the Python API's ``certify check``, on a Certificate, its JSON data or a file."""

from __future__ import annotations

import json

import certify as cf
from helpers import PROBLEMS


def test_check_accepts_a_certificate_its_data_and_its_file(tmp_path):
    certificate = cf.certify(cf.load_problem(PROBLEMS / "linear-siso-minphase.toml"), validation=False)
    assert cf.check(certificate).passed
    data = certificate.to_json()
    assert cf.check(data).passed
    path = tmp_path / "certificate.json"
    path.write_text(certificate.dumps())
    assert cf.check(path).passed and cf.check(str(path)).passed
    data["mu_e"] = data["mu_e"] + 1.0  # eta_e is no longer the equilibrium under mu_e
    report = cf.check(data)
    assert not report.passed and any("mu_e" in f or "equilibrium" in f for f in report.failures())


def test_claims_are_what_the_api_shows():
    certificate = cf.certify(cf.load_problem(PROBLEMS / "linear-siso-nonminphase.toml"), validation=False)
    assert [c["kind"] for c in certificate.claims] == ["not-minimum-phase"]
    assert json.loads(certificate.dumps())["claims"] == certificate.claims
