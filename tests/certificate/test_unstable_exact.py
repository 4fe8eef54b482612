"""The unstable-equilibria refutation is re-proved with enclosures and interval Routh-Hurwitz (issue 14, item 2).

Hand truths: eta' = eta + eta^3 = eta (1 + eta^2) has the one real zero 0 (the others are +-i), with
derivative 1 > 0 there: unstable. a' = a + a^3 - b, b' = a - 2 b (cubic-repeller's header): only (0, 0),
Jacobian [[1, -1], [1, -2]], a saddle. Editing a stored box so it misses the zero, or adding a box around
a point that is no zero, must fail the check.
"""

from __future__ import annotations

import copy

from certify.certificate.check_report import CheckReport
from certify.certificate.comparison import check_unstable_equilibria
from certify.synthesis.refutation_nonlinear import unstable_equilibria


def _data(q, eta):
    found = unstable_equilibria(q, eta)
    return {"proof": {"q": q, "equilibria": found}, "zero_dynamics": {"q": q, "eta": eta}}


def _failed(data) -> list[str]:
    report = CheckReport()
    check_unstable_equilibria(data, report)
    return [name for name, ok, _ in report.checks if not ok]


def test_scalar_repeller_is_proved_with_the_exact_sturm_count():
    data = _data(["eta + eta**3"], ["eta"])
    (equilibrium,) = data["proof"]["equilibria"]
    assert equilibrium["eta"] == [0.0] and equilibrium["unstable_eigenvalues"] == 1
    assert _failed(copy.deepcopy(data)) == []


def test_saddle_is_proved_and_a_moved_box_fails():
    data = _data(["a + a**3 - b", "a - 2*b"], ["a", "b"])
    assert data["proof"]["equilibria"][0]["unstable_eigenvalues"] == 1
    assert _failed(copy.deepcopy(data)) == []
    bad = copy.deepcopy(data)
    bad["proof"]["equilibria"][0]["enclosure"]["midpoint"] = ["1/1000000", "0"]  # misses (0, 0)
    assert any("Krawczyk" in name for name in _failed(bad))
    bad = copy.deepcopy(data)
    bad["proof"]["equilibria"][0]["enclosure"]["radius"] = "3"  # too large to prove uniqueness
    assert any("Krawczyk" in name for name in _failed(bad))
    bad = copy.deepcopy(data)
    del bad["proof"]["equilibria"][0]["enclosure"]
    assert _failed(bad)
