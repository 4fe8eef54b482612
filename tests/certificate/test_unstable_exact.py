"""The unstable-equilibria refutation is re-proved with enclosures and interval Routh-Hurwitz (issue 14, item 2).

Hand truths: eta' = eta + eta^3 = eta (1 + eta^2) has the one real zero 0 (the others are +-i), with
derivative 1 > 0 there: unstable. a' = a + a^3 - b, b' = a - 2 b (cubic-repeller's header): only (0, 0),
Jacobian [[1, -1], [1, -2]], a saddle. Editing a stored box so it misses the zero, or adding a box around
a point that is no zero, must fail the check.

Two coordinates with real and complex equilibria: a' = b - a^2, b' = a^2 + b^2 - 2. Equilibria: b = a^2 and
b^2 + b - 2 = 0, so b = 1, a = +-1 (real) or b = -2, a = +-i sqrt 2 (complex). The Jacobian is
[[-2a, 1], [2a, 2b]]: at (1, 1) [[-2, 1], [2, 2]], trace 0 and det -6, a saddle (eigenvalues +-sqrt 6);
at (-1, 1) [[2, 1], [-2, 2]], s^2 - 4 s + 6, eigenvalues 2 +- i sqrt 2. Both real equilibria are unstable,
the exact count of real zeros is 2, and dropping one box must fail the count.

Irrational equilibria: a' = b, b' = a^2 - 2 + b has b = 0, a = +-sqrt 2 (and no others); the Jacobian
[[0, 1], [2a, 1]] has trace 1, so each has an eigenvalue with Re > 0: at sqrt 2 the largest is
(1 + sqrt(1 + 8 sqrt 2)) / 2, at -sqrt 2 the pair 1/2 +- i sqrt(8 sqrt 2 - 1) / 2.
"""

from __future__ import annotations

import copy
from fractions import Fraction

from certify.certificate.check_report import CheckReport
from certify.certificate.comparison import check_unstable_equilibria
import math
from types import SimpleNamespace

import sympy

from certify.model.expressions import parse_expression
from certify.synthesis import refutation_nonlinear
from certify.synthesis.refutation_nonlinear import equilibrium_count, unstable_equilibria


def _data(q, eta):
    found = unstable_equilibria(q, eta)
    return {"proof": {"q": q, "equilibria": found, "real_roots": equilibrium_count(q, eta).to_dict()},
            "zero_dynamics": {"q": q, "eta": eta}}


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


PARABOLA = (["b - a**2", "a**2 + b**2 - 2"], ["a", "b"])


def test_two_coordinates_with_complex_equilibria_cover_every_real_one():
    data = _data(*PARABOLA)
    points = sorted(tuple(e["eta"]) for e in data["proof"]["equilibria"])
    assert points == [(-1.0, 1.0), (1.0, 1.0)]  # the complex pair (+-i sqrt 2, -2) is not listed
    assert data["proof"]["real_roots"] == {"real": 2, "complex": 4, "method": "hermite", "dimension": 4}
    growth = {tuple(e["eta"]): e["growth"] for e in data["proof"]["equilibria"]}
    assert abs(growth[(1.0, 1.0)] - math.sqrt(6)) < 1e-9 and abs(growth[(-1.0, 1.0)] - 2) < 1e-9
    assert all(e["unstable_eigenvalues"] >= 1 for e in data["proof"]["equilibria"])
    assert _failed(copy.deepcopy(data)) == []


def test_dropping_a_real_root_box_fails_the_exact_count():
    data = _data(*PARABOLA)
    bad = copy.deepcopy(data)
    del bad["proof"]["equilibria"][0]
    failed = _failed(bad)
    assert any("counted exactly" in name for name in failed)
    bad = copy.deepcopy(data)
    bad["proof"]["real_roots"]["real"] = 1  # a stored count that is not the recomputed one
    assert any("counted exactly" in name for name in _failed(bad))


def test_a_lost_real_root_means_no_refutation(monkeypatch):
    """If the root finder misses a real equilibrium, the exact count refuses the refutation."""
    q, eta = PARABOLA
    found = unstable_equilibria(q, eta)
    monkeypatch.setattr(refutation_nonlinear, "unstable_equilibria", lambda *_: found[:1])
    names = {n: sympy.Symbol(n, real=True) for n in eta}
    zd = SimpleNamespace(leftover=False, manifold=None, eta=list(names.values()),
                         q=[parse_expression(text, names, key="q") for text in q])
    said = []
    assert refutation_nonlinear.unstable_certificate(zd, said.append, "test", {}) is None
    assert said and "exact count of real equilibria (2)" in said[0]


def test_irrational_equilibria_are_enclosed_and_rechecked():
    q, eta = ["b", "a**2 - 2 + b"], ["a", "b"]
    data = _data(q, eta)
    low, high = data["proof"]["equilibria"]
    sqrt2 = Fraction(141421356237309504880, 10**20)
    for equilibrium, sign in ((low, -1), (high, 1)):
        box = equilibrium["enclosure"]
        assert abs(Fraction(box["midpoint"][0]) - sign * sqrt2) < Fraction(1, 10**19)
        assert Fraction(box["midpoint"][1]) == 0
    assert abs(low["growth"] - 0.5) < 1e-9
    assert abs(high["growth"] - (1 + math.sqrt(1 + 8 * math.sqrt(2))) / 2) < 1e-9
    assert _failed(copy.deepcopy(data)) == []  # the float eta is the display of the box, not inside it
