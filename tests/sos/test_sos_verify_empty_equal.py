"""verify's shortcut for an equality identity written with no terms on either side (0 == 0).

Facial reduction can empty a coefficient constraint entirely (the quartic part of a multiplier
forced to 0 when its Gram rows are dropped); verify then skips parsing it. The shortcut must be
exactly the general path's verdict: residual 0, and a nonzero side still fails.
"""

import copy

import numpy as np

from certify.sos import Polynomial, SOSProgram, verify


def _forced_quartic_program():
    """s(x, y) SOS of degree 4 with its x^4 coefficient forced to 0, and s - x^2 - y^2 SOS (feasible)."""
    names = ("x", "y")
    x, y = Polynomial.variables_of(names)
    prog = SOSProgram(names)
    s, _ = prog.sos_poly(4)
    d = s
    for _ in range(4):
        d = d.diff("x")
    prog.add_equal(d.subs({"x": 0.0, "y": 0.0}), Polynomial.zero(names))  # 24 * coefficient of x^4 = 0
    prog.add_sos(s - x**2 - y**2)
    return prog


def test_empty_equal_identity_verifies_and_a_nonzero_side_fails():
    result = _forced_quartic_program().solve()
    assert result.status == "feasible"
    cert = result.certificate_data(exact=False)
    equal = [i for i in cert["identities"] if i["kind"] == "equal"]
    assert equal and all(len(i["lhs"]["coefficients"]) == 0 and len(i["rhs"]["coefficients"]) == 0 for i in equal)
    report = verify(cert)
    assert report.passed and report.identity_residuals[equal[0]["name"]] == 0.0

    broken = copy.deepcopy(cert)
    target = next(i for i in broken["identities"] if i["kind"] == "equal")
    target["rhs"] = {"exponents": np.zeros((1, 2), dtype=np.int64).tolist(), "coefficients": [1e-3]}  # 0 == 0.001
    bad = verify(broken)
    assert not bad.passed
    assert bad.identity_residuals[target["name"]] == 1e-3
