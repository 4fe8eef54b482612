"""A refutation by an unstable complex mode that mu cannot reach is re-proved by ``certify check``.

unreachable-focus: x' = u, h = x, eta = (e1, e2) with e' = [[0.2, 1], [-1, 0.2]] e. By hand the
internal dynamics do not see u or h at all, and their eigenvalues are 0.2 +- 1i, so |e(t)| =
exp(0.2 t) |e(0)| whatever the filter does: every equilibrium is unstable (refuted, local sense).
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

import certify as cf
from certify.certificate.check import check_certificate

PROBLEM = Path(__file__).parent / "problems" / "unreachable-focus.toml"


def _certificate() -> dict:
    return json.loads(json.dumps(cf.certify(cf.load_problem(PROBLEM), validation=False).to_json()))


def test_the_truth_by_integration():
    run = solve_ivp(lambda t, e: [0.2 * e[0] + e[1], -e[0] + 0.2 * e[1]], (0, 10), [1e-3, 0], rtol=1e-10, atol=1e-14)
    assert np.linalg.norm(run.y[:, -1]) / 1e-3 > 0.9 * np.exp(2.0)


def test_refuted_in_the_local_sense_and_check_re_proves_it():
    data = _certificate()
    assert data["verdict"] == "refuted" and data["method"] == "eigenvector-refutation"
    assert [c["sense"] for c in data["claims"]] == ["local"]
    report = check_certificate(data)
    assert report.passed, report.failures()


def test_an_edited_complex_eigenvector_fails():
    data = _certificate()
    bad = copy.deepcopy(data)
    bad["proof"]["left_eigenvector_imag"] = [0.0, 0.0]
    assert not check_certificate(bad).passed
    bad = copy.deepcopy(data)
    bad["proof"]["eigenvalue"] = [-0.2, 1.0]
    assert not check_certificate(bad).passed
