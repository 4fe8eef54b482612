"""Solver-free re-verification detects tampered certificates."""

import copy

import numpy as np
import pytest

from certify.errors import CertifyError
from certify.sos import Polynomial, SOSProgram, verify

V2 = ("x", "y")
x, y = Polynomial.variables_of(V2)


@pytest.fixture(scope="module")
def box_certificate():
    prog = SOSProgram(V2)
    prog.add_nonneg_on(2.5 - x**2 - y**2, ineqs=[1 - x**2, 1 - y**2], multiplier_degree=2)
    r = prog.solve(time_limit=20)
    assert r.status == "feasible"
    return r.certificate_data()


def test_untouched_certificate_passes(box_certificate):
    rep = verify(box_certificate)
    assert rep.passed and rep.sound_passed
    assert set(rep.gram_min_eigenvalues) == {g["name"] for g in box_certificate["grams"]}
    assert all(v > 0 for v in rep.gram_min_eigenvalues.values())


def test_negative_eigenvalue_fails(box_certificate):
    data = copy.deepcopy(box_certificate)
    g = next(g for g in data["grams"] if g["role"] == "multiplier")
    q = np.array(g["gram"])
    lam, vec = np.linalg.eigh(q)
    lam[0] = -1e-3
    g["gram"] = ((vec * lam) @ vec.T).tolist()
    rep = verify(data)
    assert not rep.passed and rep.gram_min_eigenvalues[g["name"]] < 0
    assert any(g["name"] in f for f in rep.failures)


def test_broken_identity_fails(box_certificate):
    # A term no Gram entry can produce (x^5) breaks the identity: not absorbable.
    data = copy.deepcopy(box_certificate)
    p = data["identities"][0]["p"]
    p["exponents"].append([5, 0])
    p["coefficients"].append(1e-6)
    rep = verify(data)
    assert not rep.passed and any("absorb" in f for f in rep.failures)
    # A residual much larger than the Gram's smallest eigenvalue cannot be absorbed either.
    data = copy.deepcopy(box_certificate)
    k = data["identities"][0]["p"]["exponents"].index([0, 0])
    data["identities"][0]["p"]["coefficients"][k] -= 5.0
    rep = verify(data)
    assert not rep.passed
    assert rep.identity_residuals[data["identities"][0]["name"]] == pytest.approx(5.0, rel=1e-6)


def test_broken_equal_identity_fails():
    prog = SOSProgram(V2)
    v = prog.free_poly(2)
    prog.add_equal(v, x**2 + 2 * y**2)
    prog.add_sos(v)
    data = prog.solve(time_limit=20).certificate_data()
    assert verify(data).passed
    eq = next(i for i in data["identities"] if i["kind"] == "equal")
    eq["lhs"]["coefficients"][0] += 1e-4
    assert not verify(data).passed


def test_tiny_residual_is_absorbed_but_large_one_is_not():
    prog = SOSProgram(V2)
    prog.add_sos((x**2 + y**2) ** 2 + x**2 + 1)
    data = prog.solve(time_limit=20).certificate_data()
    lam = min(verify(data).gram_min_eigenvalues.values())
    small = copy.deepcopy(data)
    small["identities"][0]["p"]["coefficients"][0] += lam * 1e-3
    assert verify(small).passed
    big = copy.deepcopy(data)
    big["identities"][0]["p"]["coefficients"][0] -= 10 * lam
    assert not verify(big).passed


def test_rejects_foreign_data():
    with pytest.raises(CertifyError, match="not an SOS certificate"):
        verify({"format": "something-else"})
