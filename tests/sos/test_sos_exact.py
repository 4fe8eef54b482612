"""Exact rational certificates (certify/sos/exact.py): rounding, projection, exact LDL', the exact check.

Truths from outside certify: the hand-written SOS decompositions in each test, exact LDL' of
small matrices worked by hand, and edits of one stored rational that must break the proof.
"""

import copy
from fractions import Fraction

import pytest

from certify.sos import Polynomial, RationalPolynomial, SOSProgram, verify, verify_exact
from certify.sos.rational import psd_by_ldl, round_rational

x, y = Polynomial.variables_of(("x", "y"))


def _solve(p, **kwargs):
    prog = SOSProgram(("x", "y"), **kwargs)
    prog.add_sos(p, name="p")
    return prog.solve(time_limit=20)


def test_ldl_by_hand():
    # [[1, -1], [-1, 1]] = (1, -1)'(1, -1): PSD, singular; [[1, 2], [2, 1]] has eigenvalue -1.
    assert psd_by_ldl([[1, -1], [-1, 1]])[0]
    assert not psd_by_ldl([[1, 2], [2, 1]])[0]
    # a zero pivot with a nonzero row is not PSD ([[0, 1], [1, 1]] has determinant -1)
    ok, why = psd_by_ldl([[0, 1], [1, 1]])
    assert not ok and "pivot 0 is 0" in why
    # 3x3 Schur complements exact: [[2, 1, 0], [1, 2, 1], [0, 1, 2]] is positive definite (pivots 2, 3/2, 4/3)
    assert psd_by_ldl([[Fraction(2), 1, 0], [1, 2, 1], [0, 1, 2]])[0]
    assert not psd_by_ldl([[Fraction(2), 1, 0], [1, Fraction(1, 2), 1], [0, 1, 2]])[0]


def test_rounding_recovers_simple_rationals_and_removes_noise():
    assert round_rational(1 / 3, denominator=10**6) == Fraction(1, 3)
    assert round_rational(0.1, denominator=10**6) == Fraction(1, 10)
    assert round_rational(0.75) == Fraction(3, 4) and round_rational(1 / 3).denominator == 2**40
    assert round_rational(1e-24) == 0
    assert abs(round_rational(0.123456789012345) - Fraction(0.123456789012345)) < Fraction(1, 2**39)


def test_interior_sos_is_proved_exactly():
    # x^4 + x^2 y^2 + y^4 + x y + 1 is strictly inside the SOS cone
    r = _solve(x**4 + x * x * y * y + y**4 + x * y + 1)
    assert r.feasible and r.verification.level == "sound"
    data = r.certificate_data()
    assert data["exact"]["format"] == "certify.sos.exact/1"
    report = verify_exact(data)
    assert report.passed, report.failures
    # the exact identity holds: p equals m'Qm exactly (summed by hand here from the stored rationals)
    exact = data["exact"]
    total = RationalPolynomial(2)
    for g in exact["grams"]:
        total = total + RationalPolynomial.from_gram(g["basis"], g["gram"])
    expected = {(4, 0): 1, (2, 2): 1, (0, 4): 1, (1, 1): 1, (0, 0): 1}
    assert total.terms == {k: Fraction(v) for k, v in expected.items()}


@pytest.mark.parametrize("p, gram", [
    ((x * x - y * y) ** 2, [["1", "-1"], ["-1", "1"]]),  # basis (x^2, y^2): rank 1, every Gram singular
    ((x - y) ** 2, [["1", "-1"], ["-1", "1"]]),          # basis (x, y)
])
def test_boundary_of_the_cone_fails_in_float_and_passes_exactly(p, gram):
    r = _solve(p)
    assert r.feasible, r.message
    assert r.verification.level == "exact" and not r.verification.sound_passed
    data = r.certificate_data()
    assert not verify(data).passed  # the float sound test cannot certify a singular Gram
    assert verify_exact(data).passed
    block = max(data["exact"]["grams"], key=lambda g: len(g["gram"]))
    assert block["gram"] == gram


def test_facial_reduction_drops_the_zero_diagonal_monomial():
    # (x^2 - y^2)^2: the monomial xy must have Q_xy,xy = 0 (its square x^2 y^2 is needed with -2 elsewhere)
    r = _solve((x * x - y * y) ** 2)
    grams = {len(g["gram"]): g for g in r.certificate_data()["exact"]["grams"]}
    for g in r.certificate_data()["exact"]["grams"]:
        if [1, 1] in g["basis"]:
            i = g["basis"].index([1, 1])
            assert g["gram"][i][i] == "0" and all(v == "0" for v in g["gram"][i])
    assert grams


def test_editing_one_rational_breaks_the_exact_check():
    r = _solve(x**4 + x * x * y * y + y**4 + x * y + 1)
    data = r.certificate_data()
    assert verify_exact(data).passed
    for edit in ("gram", "p", "negative"):
        bad = copy.deepcopy(data)
        block = max(bad["exact"]["grams"], key=lambda g: len(g["gram"]))
        if edit == "gram":  # one off-diagonal entry moved by 1/10^12 (and its mirror, to stay symmetric)
            value = Fraction(block["gram"][0][1]) + Fraction(1, 10**12)
            block["gram"][0][1] = block["gram"][1][0] = str(value)
        elif edit == "p":
            p = bad["exact"]["identities"][0]["p"]
            p["coefficients"][0] = str(Fraction(p["coefficients"][0]) + Fraction(1, 2**60))
        else:  # a diagonal entry negative: not PSD
            block["gram"][0][0] = "-1/1000"
        report = verify_exact(bad)
        assert not report.passed, edit


def test_rebuilt_p_is_absorbed_exactly_or_rejected():
    r = _solve(x**4 + x * x * y * y + y**4 + x * y + 1)
    data = r.certificate_data()
    p = RationalPolynomial.from_dict(data["exact"]["identities"][0]["p"], 2)
    tiny = RationalPolynomial(2, {(2, 2): Fraction(1, 10**15)})
    assert verify_exact(data, {"p": p + tiny}).passed  # absorbed into the x^2 y^2 entries, still PSD
    # x^5 y is not a product of two basis monomials of degree <= 2: nothing can absorb it
    assert not verify_exact(data, {"p": p + RationalPolynomial(2, {(5, 1): Fraction(1, 10**15)})}).passed
    # a large change of the constant term (-2) makes the Gram indefinite
    assert not verify_exact(data, {"p": p - RationalPolynomial(2, {(0, 0): Fraction(2)})}).passed


def test_putinar_certificate_with_multipliers_is_exact():
    prog = SOSProgram(("x", "y"))
    prog.add_nonneg_on(2.5 - x**2 - y**2, ineqs=[1 - x**2, 1 - y**2], multiplier_degree=2)
    r = prog.solve(time_limit=20)
    assert r.feasible
    data = r.certificate_data()
    assert verify_exact(data).passed
    bad = copy.deepcopy(data)
    multiplier = next(g for g in bad["exact"]["grams"] if g["name"] != bad["identities"][0]["grams"][0])
    multiplier["gram"][0][0] = str(Fraction(multiplier["gram"][0][0]) + Fraction(1, 10**9))
    assert not verify_exact(bad).passed


def test_optimum_with_a_non_coordinate_kernel_is_proved_exactly():
    # max t with (x^2 + y^2 - 1)^2 + x y + 3 - t SOS: the optimal Gram is singular and its kernel is not a
    # coordinate direction, so neither the float test nor the zero-diagonal facial reduction proves it;
    # the kernel facial reduction (certify/sos/facial.py) does, and solve_exact keeps that certificate
    # (before it, the margin re-solve with Q >= 1e-7 I gave a slightly smaller t).
    from certify.sos.exact import solve_exact

    prog = SOSProgram(("x", "y"))
    t = prog.scalar("t")
    prog.add_sos((x * x + y * y - 1) ** 2 + x * y + 3 - t, name="p")
    prog.maximize(t)
    plain = prog.solve(time_limit=20)
    assert plain.feasible and any("kernel direction" in n for n in plain.certificate_data()["exact"]["facial_reduction"])
    result = solve_exact(prog, time_limit=20)
    assert result.feasible
    data = result.certificate_data()
    assert verify_exact(data).passed
    bound = Fraction(data["exact"]["scalars"]["t"])
    # by hand: on y = -x, p = (2x^2 - 1)^2 - x^2 + 3 = 4u^2 - 5u + 4 (u = x^2), minimum 39/16 at u = 5/8,
    # so every valid lower bound t is <= 39/16; the proved one is within 1e-5 of it
    assert 39 / 16 - 1e-5 < bound <= Fraction(39, 16)
