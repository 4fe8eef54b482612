"""Facial reduction along non-coordinate kernel directions (certify/sos/kernel_facial.py, issue 14 item 3).

Hand analysis. p = (x^2 - y^2)^2 + 1 in the basis (1, x^2, y^2) (and x, y, xy in their own blocks): the
x^4, y^4 and x^2 y^2 coefficients force Q(x2,x2) = Q(y2,y2) = 1 and 2 Q(x2,y2) + Q(xy,xy) = -2; PSD forces
|Q(x2,y2)| <= 1, so Q(x2,y2) = -1 and Q(xy,xy) = 0, and the 2 x 2 block [[1, -1], [-1, 1]] has the kernel
(1, 1): x^2 + y^2, not a coordinate. PSD then forces Q(1,x2) = -Q(1,y2), while the x^2 and y^2 coefficients
give Q(x,x) = -2 Q(1,x2) >= 0 and Q(y,y) = -2 Q(1,y2) >= 0: all 0. The unique Gram is diag(1) + the block.
p = (x^2 - 2 y^2)^2 + x^2 + 1: likewise Q(x2,x2) = 1, Q(y2,y2) = 4, Q(x2,y2) = -2, Q(xy,xy) = 0, kernel
(2, 1) in (x^2, y^2). Every Gram is singular, so the float sound test fails; the exact certificate must
hold (summed here by hand from the stored rationals) and an edit of one rational must break it.
"""

import copy
from fractions import Fraction

from certify.sos import Polynomial, RationalPolynomial, SOSProgram, verify, verify_exact

x, y = Polynomial.variables_of(("x", "y"))


def _solved(p):
    prog = SOSProgram(("x", "y"))
    prog.add_sos(p, name="p")
    r = prog.solve(time_limit=20)
    assert r.feasible, r.message
    return r.certificate_data()


def _total(data) -> dict:
    total = RationalPolynomial(2)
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
