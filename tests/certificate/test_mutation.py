"""Mutation check (issue #8, part 3): disable a re-verification step and show that a known-false
certificate is then accepted; without the mutation it is rejected. So each check is the one that
protects us, and the suite would notice if it were broken."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

import certify.synthesis.lmi as lmi
import importlib

sos_verify = importlib.import_module("certify.sos.verify")  # the package attribute is the function
from certify.certificate.check import check_certificate
from certify.sos import verify

from helpers import bundled, shared_certificate


def _fake_motzkin_certificate():
    """Motzkin's coefficients reproduced exactly by an indefinite Gram matrix (diag -3 on x y)."""
    basis = [[0, 0], [1, 0], [0, 1], [2, 1], [1, 2], [1, 1]]
    Q = np.diag([1.0, 0.0, 0.0, 1.0, 1.0, -3.0])
    return {"format": "certify.sos.certificate/1", "variables": ["x", "y"], "margin": 0.0, "parameters": {},
            "scalars": {}, "objective": None,
            "grams": [{"name": "g", "cone": "sos", "role": "absorbing", "margin": 0.0, "basis": basis,
                       "gram": Q.tolist()}],
            "identities": [{"name": "motzkin", "kind": "sos", "grams": ["g"], "ineq_terms": [], "eq_terms": [],
                            "p": {"exponents": [[0, 0], [4, 2], [2, 4], [2, 2]],
                                  "coefficients": [1.0, 1.0, 1.0, -3.0]}}],
            "inequalities": []}


def test_gram_eigenvalue_test_is_what_rejects_a_fake_motzkin_certificate(monkeypatch):
    assert not verify(_fake_motzkin_certificate()).passed
    monkeypatch.setattr(sos_verify, "_absorb", lambda *args, **kwargs: None)  # mutation: no Gram test
    assert verify(_fake_motzkin_certificate()).passed  # the false certificate now gets through


@pytest.fixture(scope="module")
def saved():
    return {name: json.loads(json.dumps(shared_certificate(bundled(name)).to_json()))
            for name in ("linear-siso-minphase", "polynomial-duffing")}


def test_exact_ldl_test_is_what_rejects_an_indefinite_P(saved, monkeypatch):
    data = copy.deepcopy(saved["linear-siso-minphase"])
    data["V"]["P_exact"] = [["-" + v if not v.startswith("-") else v[1:] for v in row] for row in data["V"]["P_exact"]]
    data["V"]["P"] = [[-v for v in row] for row in data["V"]["P"]]
    assert not check_certificate(copy.deepcopy(data)).passed
    monkeypatch.setattr(lmi, "exact_positive_definite", lambda M: True)  # mutation
    assert check_certificate(copy.deepcopy(data)).passed


def test_sos_gram_test_is_what_rejects_a_tampered_polynomial_certificate(saved, monkeypatch):
    data = copy.deepcopy(saved["polynomial-duffing"])
    gram = next(g for g in data["proof"]["sos"]["grams"] if g["name"].startswith("V_decrease"))
    gram["gram"][0][0] -= 10.0  # a negative eigenvalue; the identity residual is absorbed by E
    assert not check_certificate(copy.deepcopy(data)).passed
    monkeypatch.setattr(sos_verify, "_absorb", lambda *args, **kwargs: None)  # mutation
    report = check_certificate(copy.deepcopy(data))
    failed = [name for name, ok, _ in report.checks if not ok]
    assert "SOS identities rebuilt from V hold with PSD Gram matrices (sound test)" not in failed


def test_pipeline_relies_on_verification_when_the_solver_lies(monkeypatch):
    """If the engine's verify always passed, a post-processed garbage solution would be 'feasible'."""
    import certify.sos.result as result_module
    from certify.sos import Polynomial, SOSProgram

    def solve_motzkin():
        prog = SOSProgram(("x", "y"))
        x, y = Polynomial.variables_of(prog.variables)
        prog.add_sos(x**4 * y**2 + x**2 * y**4 - 3 * x**2 * y**2 + 1)
        return prog.solve(time_limit=20)

    import certify.sos.lowering as lowering

    real = lowering.run_solver

    def lying(comp, theta, **kwargs):  # the solver claims optimality whatever happened
        outcome = real(comp, theta, **kwargs)
        outcome.cvx_status = "optimal"
        if outcome.z is None:
            outcome.z = np.zeros(comp.form.nz)
        return outcome

    monkeypatch.setattr(lowering, "run_solver", lying)
    assert solve_motzkin().status != "feasible"  # verify() catches the lie
    passed = sos_verify.VerificationReport(True, {}, {}, {}, 0.0)
    monkeypatch.setattr(result_module, "verify", lambda *args, **kwargs: passed)  # mutation
    assert solve_motzkin().status == "feasible"
