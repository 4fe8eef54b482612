"""Facial reduction along non-coordinate kernel directions (certify/sos/kernel_facial.py, issue 14 item 3).

Hand analysis. p = (x^2 - y^2)^2 + 1 in the basis (1, x^2, y^2) (and x, y, xy in their own blocks): the
x^4, y^4 and x^2 y^2 coefficients force Q(x2,x2) = Q(y2,y2) = 1 and 2 Q(x2,y2) + Q(xy,xy) = -2; PSD forces
|Q(x2,y2)| <= 1, so Q(x2,y2) = -1 and Q(xy,xy) = 0, and the 2 x 2 block [[1, -1], [-1, 1]] has the kernel
(1, 1): x^2 + y^2, not a coordinate. PSD then forces Q(1,x2) = -Q(1,y2), while the x^2 and y^2 coefficients
give Q(x,x) = -2 Q(1,x2) >= 0 and Q(y,y) = -2 Q(1,y2) >= 0: all 0. The unique Gram is diag(1) + the block.
p = (x^2 - 2 y^2)^2 + x^2 + 1: likewise Q(x2,x2) = 1, Q(y2,y2) = 4, Q(x2,y2) = -2, Q(xy,xy) = 0, kernel
(2, 1) in (x^2, y^2). Every Gram is singular, so the float sound test fails; the exact certificate must
hold (summed here by hand from the stored rationals) and an edit of one rational must break it.

Kernels spanned by irrational zeros. p = (x^2 + x y - y^2)^2 + 1: the quartic coefficients force, on
(x^2, x y, y^2), Q = [[1, 1, t], [1, -1 - 2t, -1], [t, -1, 1]]; its real zeros (1, r) with
r = (1 +- sqrt 5) / 2 give p(s, s r) = 1 for every s, so the s^4 coefficient (1, r, r^2) Q (1, r, r^2)' = 0
and (1, r, r^2) is in the kernel: t = -1, Q = v v' with v = (1, 1, -1) (the square root's coefficients).
The kernel {a + b - c = 0} = span{(1, 0, 1), (0, 1, 1)} is rational although each zero direction is not.
As in the first case, PSD then forces Q(1, .) = s v with Q(x, x) = -2 s and Q(y, y) = 2 s, so s = 0: the
unique Gram is 1 (+) v v' (+) 0 on (x, y). p = (x^2 + x z - y^2)^2 + (y z)^2 + 1 (three variables): its
quartic part vanishes on the real directions w = (1, 1, 0), (1, -1, 0), (1, 0, -1), (0, 0, 1) (y z = 0 and
x^2 + x z = y^2), and p(s w) = 1 for every s, so the s^4 coefficient m2(w)' Q m2(w) is 0 (m2 the degree-2
basis monomials) and every Gram has m2(w) in its kernel: for w = (1, 1, 0) the vector x^2 = xy = y^2 = 1,
not a coordinate direction. The float test must fail and the exact one hold.

An irrational minimal face. p = (x^2 + 3 x y - y^2)^2 + (x y - 1)^2 vanishes at x^2 = a = (sqrt 13 - 3)/2,
y = 1/x (x y = 1 and y^2 - x^2 = 3), so every Gram annihilates (1, a, 1, a + 3) on (1, x^2, x y, y^2) and
(x, y) = (sqrt a, 1/sqrt a) on the odd block. A rational Gram annihilates the rational span of these too:
span{(1, -3, 1, 0), (0, 1, 0, 1)} (1 and a are independent over Q) and all of Q^2 (y/x = 1/a is
irrational). So the odd block is 0 and the even block is R on the complement, spanned by the square roots'
coefficients u1 = (-1, 0, 1, 0) (x y - 1) and u2 = (0, 1, 3, -1); p = u1^2 + u2^2 and the cross term
u1 u2 would bring an x^2 term p lacks, so R = I: Q = u1 u1' + u2 u2', the unique rational Gram.
"""

import copy
from fractions import Fraction

import sympy

from certify.sos import Polynomial, RationalPolynomial, SOSProgram, verify, verify_exact

x, y = Polynomial.variables_of(("x", "y"))


def _solved(p, variables=("x", "y")):
    prog = SOSProgram(variables)
    prog.add_sos(p, name="p")
    r = prog.solve(time_limit=20)
    assert r.feasible, r.message
    return r.certificate_data()


def _total(data) -> dict:
    total = RationalPolynomial(len(data["variables"]))
    for g in data["exact"]["grams"]:
        total = total + RationalPolynomial.from_gram(g["basis"], g["gram"])
    return total.terms


def _block(data, basis) -> list[list[Fraction]]:
    g = next(g for g in data["exact"]["grams"] if g["basis"] == basis)
    return [[Fraction(v) for v in row] for row in g["gram"]]


def test_x2_minus_y2_squared_plus_one_is_proved_with_its_unique_gram():
    data = _solved((x * x - y * y) ** 2 + 1)
    assert not verify(data).passed and verify_exact(data).passed
    assert _block(data, [[0, 0], [2, 0], [0, 2]]) == [[1, 0, 0], [0, 1, -1], [0, -1, 1]]
    assert _total(data) == {(0, 0): 1, (4, 0): 1, (2, 2): -2, (0, 4): 1}
    assert any("kernel direction" in note for note in data["exact"]["facial_reduction"])


def test_x2_minus_2y2_squared_plus_x2_plus_one_has_kernel_2_1():
    data = _solved((x * x - 2 * y * y) ** 2 + x * x + 1)
    assert not verify(data).passed and verify_exact(data).passed
    Q = _block(data, [[0, 0], [2, 0], [0, 2]])
    assert [row[1:] for row in Q[1:]] == [[1, -2], [-2, 4]]
    assert [sum(Q[i][j] * v for j, v in enumerate((0, 2, 1))) for i in range(3)] == [0, 0, 0]  # Q (0, 2, 1) = 0
    assert _total(data) == {(0, 0): 1, (2, 0): 1, (4, 0): 1, (2, 2): -4, (0, 4): 4}


def test_an_edited_rational_breaks_the_kernel_certificate():
    data = _solved((x * x - y * y) ** 2 + 1)
    bad = copy.deepcopy(data)
    block = next(g for g in bad["exact"]["grams"] if g["basis"] == [[0, 0], [2, 0], [0, 2]])
    block["gram"][1][2] = block["gram"][2][1] = str(Fraction(block["gram"][1][2]) + Fraction(1, 2**70))
    assert not verify_exact(bad).passed


def _psd_by_sympy(data) -> bool:
    """Every stored exact Gram PSD, decided by sympy's exact test (independent of certify's LDL')."""
    return all(sympy.Matrix([[sympy.Rational(v) for v in row] for row in g["gram"]]).is_positive_semidefinite
               for g in data["exact"]["grams"])


def test_x2_plus_xy_minus_y2_squared_plus_one_has_a_rational_kernel_of_irrational_zeros():
    data = _solved((x * x + x * y - y * y) ** 2 + 1)
    assert not verify(data).passed and verify_exact(data).passed
    assert _block(data, [[0, 0], [2, 0], [1, 1], [0, 2]]) == [[1, 0, 0, 0], [0, 1, 1, -1], [0, 1, 1, -1],
                                                              [0, -1, -1, 1]]
    assert _block(data, [[1, 0], [0, 1]]) == [[0, 0], [0, 0]]
    assert _total(data) == {(0, 0): 1, (4, 0): 1, (3, 1): 2, (2, 2): -1, (1, 3): -2, (0, 4): 1}
    assert _psd_by_sympy(data)
    bad = copy.deepcopy(data)
    block = next(g for g in bad["exact"]["grams"] if g["basis"] == [[0, 0], [2, 0], [1, 1], [0, 2]])
    block["gram"][1][2] = block["gram"][2][1] = str(Fraction(block["gram"][1][2]) + Fraction(1, 2**60))
    assert not verify_exact(bad).passed


def test_a_three_variable_boundary_polynomial_with_a_tilted_kernel():
    X, Y, Z = Polynomial.variables_of(("x", "y", "z"))
    data = _solved((X * X + X * Z - Y * Y) ** 2 + (Y * Z) ** 2 + 1, ("x", "y", "z"))
    assert not verify(data).passed and verify_exact(data).passed
    expected = {(0, 0, 0): 1, (4, 0, 0): 1, (3, 0, 1): 2, (2, 0, 2): 1, (2, 2, 0): -2, (1, 2, 1): -2,
                (0, 4, 0): 1, (0, 2, 2): 1}  # (x^2 + x z - y^2)^2 + y^2 z^2 + 1 expanded by hand
    assert _total(data) == expected
    assert _psd_by_sympy(data)
    assert any("kernel direction" in note for note in data["exact"]["facial_reduction"])


def test_an_irrational_kernel_is_replaced_by_its_rational_closure():
    data = _solved((x * x + 3 * x * y - y * y) ** 2 + (x * y - 1) ** 2)
    assert not verify(data).passed and verify_exact(data).passed
    u1, u2 = (-1, 0, 1, 0), (0, 1, 3, -1)
    expected = [[u1[i] * u1[j] + u2[i] * u2[j] for j in range(4)] for i in range(4)]
    assert _block(data, [[0, 0], [2, 0], [1, 1], [0, 2]]) == expected
    assert _block(data, [[1, 0], [0, 1]]) == [[0, 0], [0, 0]]
    assert _total(data) == {(0, 0): 1, (1, 1): -2, (4, 0): 1, (3, 1): 6, (2, 2): 8, (1, 3): -6, (0, 4): 1}
    assert _psd_by_sympy(data)
