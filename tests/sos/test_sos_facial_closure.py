"""Boundary-of-cone polynomials whose exact Gram lies on a face the solver does not reach (issue 14).

Hand analysis (f = x^3 - 2 x y^2 + y^3, c = (1, 0, -2, 1) its coefficients on m3 = (x^3, x^2 y, x y^2, y^3);
f(t, 1) = (t - 1)(t^2 + t - 1) has three distinct real roots, so f vanishes on three real lines w_i).

A kernel of two irrational directions. p = (y - x^2)^2 + (y^2 - x - 1)^2 vanishes at (t, t^2) for the two
real roots t of t^4 = t + 1 (the other two are complex). On m = (1, x, y, x^2, x y, y^2) every Gram Q
annihilates m(w) = (1, t, t^2, t^2, t^3, t + 1) at both real zeros: a 2-dimensional irrational kernel. A
rational Q also annihilates the Galois conjugates (Q m(w) = 0 is a rational identity in t), so its kernel
holds all four m(w), which span {u : u_y = u_x2, u_y2 = u_1 + u_x} (1, t, t^2, t^3 are independent over Q):
Q = U R U' on u1 = e_y - e_x2 (g = y - x^2) and u2 = e_y2 - e_1 - e_x (h = y^2 - x - 1). Then
p = R11 g^2 + 2 R12 g h + R22 h^2: x^4 only in g^2, y^4 only in h^2, y^3 only in g h, so R = I and
Q = u1 u1' + u2 u2' is the unique rational Gram.

p = f^2 + x^2 + y^2 (blocks by parity: (x^2, x y, y^2) and (x, y) + m3). The degree-6 part gives
m3' Q33 m3 = f^2, so Q33 m3(w_i) = 0 for three independent m3(w_i): Q33 = c c', and PSD makes the cross
block a c'. Degree 2: Q on (x, y) is I. Degree 4: 2 (a . (x, y)) f + m2' Q22 m2 = 0 with m2 = (x^2, x y, y^2),
so m2(w_i)' Q22 m2(w_i) = 0 at the three lines: Q22 = 0, then a = 0. Unique Gram: 0 on the even block, I (+) c c'
on the odd one. p = f^2 + 1: the same with the even block (1, m2) = [[1, b'], [b, Q22]]: Q22 = 0 and a = 0,
then b = 0 (a PSD matrix with Q22 = 0 has zero rows there), and the degree-2 coefficients (those of
(x, y) Q11 (x, y)' + 2 b' m2, p has none) make Q11 = 0: diag(1, 0, 0, 0) and 0 (+) c c'. Every Gram of these is singular, so the float sound test fails; the exact one must hold.

The Motzkin polynomial x^4 y^2 + x^2 y^4 - 3 x^2 y^2 + 1 is nonnegative and not a sum of squares (Motzkin
1967), and a polynomial negative somewhere is not SOS: no exact certificate may exist for either.
"""

import copy
from fractions import Fraction

import sympy

from certify.sos import Polynomial, RationalPolynomial, SOSProgram, verify, verify_exact
from certify.sos.exact import solve_exact

x, y = Polynomial.variables_of(("x", "y"))
F = x ** 3 - 2 * x * y ** 2 + y ** 3
C = (1, 0, -2, 1)
EVEN2 = [[2, 0], [1, 1], [0, 2]]
ODD = [[1, 0], [0, 1], [3, 0], [2, 1], [1, 2], [0, 3]]


def _solved(p):
    prog = SOSProgram(("x", "y"))
    prog.add_sos(p, name="p")
    result = prog.solve(time_limit=20)
    assert result.feasible, result.message
    return result, result.certificate_data()


def _block(data, basis) -> list[list[Fraction]]:
    g = next(g for g in data["exact"]["grams"] if g["basis"] == basis)
    return [[Fraction(v) for v in row] for row in g["gram"]]


def _total(data) -> dict:
    total = RationalPolynomial(len(data["variables"]))
    for g in data["exact"]["grams"]:
        total = total + RationalPolynomial.from_gram(g["basis"], g["gram"])
    return total.terms


def _expanded(expr) -> dict:
    """The coefficients of a sympy expression in x, y (an independent expansion of p)."""
    X, Y = sympy.symbols("x y")
    poly = sympy.Poly(sympy.expand(expr(X, Y)), X, Y)
    return {tuple(m): Fraction(int(c)) for m, c in zip(poly.monoms(), poly.coeffs())}


def _psd_by_sympy(data) -> bool:
    return all(sympy.Matrix([[sympy.Rational(v) for v in row] for row in g["gram"]]).is_positive_semidefinite
               for g in data["exact"]["grams"])


def _odd(corner: int) -> list[list[int]]:
    """corner * I on (x, y) (+) c c' on m3."""
    v = (0, 0) + C
    return [[(corner if i == j and i < 2 else 0) + v[i] * v[j] for j in range(6)] for i in range(6)]


def test_a_two_dimensional_irrational_kernel_is_closed_to_its_rational_span():
    result, data = _solved((y - x * x) ** 2 + (y * y - x - 1) ** 2)
    assert not verify(data).passed and verify_exact(data).passed
    assert any("rational closure" in line for line in result.exact_report.checked)
    u1, u2 = (0, 0, 1, -1, 0, 0), (-1, -1, 0, 0, 0, 1)
    expected = [[u1[i] * u1[j] + u2[i] * u2[j] for j in range(6)] for i in range(6)]
    assert _block(data, [[0, 0], [1, 0], [0, 1], [2, 0], [1, 1], [0, 2]]) == expected
    assert _total(data) == _expanded(lambda X, Y: (Y - X ** 2) ** 2 + (Y ** 2 - X - 1) ** 2)
    assert _psd_by_sympy(data)


def test_a_kernel_in_one_block_and_a_zero_block_beside_it():
    _, data = _solved(F ** 2 + x * x + y * y)
    assert not verify(data).passed and verify_exact(data).passed
    assert _block(data, EVEN2) == [[0] * 3 for _ in range(3)]
    assert _block(data, ODD) == _odd(1)
    f = lambda X, Y: X ** 3 - 2 * X * Y ** 2 + Y ** 3  # noqa: E731
    assert _total(data) == _expanded(lambda X, Y: f(X, Y) ** 2 + X ** 2 + Y ** 2)
    assert _psd_by_sympy(data)


def test_another_solver_after_an_inaccurate_solve():
    prog = SOSProgram(("x", "y"))
    prog.add_sos(F ** 2 + 1, name="p")
    result = solve_exact(prog, time_limit=20)
    assert result.feasible, result.message
    data = result.certificate_data()
    assert not verify(data).passed and verify_exact(data).passed
    assert _block(data, [[0, 0]] + EVEN2) == [[1, 0, 0, 0]] + [[0] * 4 for _ in range(3)]
    assert _block(data, ODD) == _odd(0)
    f = lambda X, Y: X ** 3 - 2 * X * Y ** 2 + Y ** 3  # noqa: E731
    assert _total(data) == _expanded(lambda X, Y: f(X, Y) ** 2 + 1)
    assert _psd_by_sympy(data)


def test_an_edited_rational_of_a_closure_certificate_fails_the_exact_check():
    _, data = _solved((y - x * x) ** 2 + (y * y - x - 1) ** 2)
    assert verify_exact(data).passed
    for i, j, delta in ((2, 3, Fraction(1, 2**50)), (0, 0, Fraction(-1, 3))):
        bad = copy.deepcopy(data)
        gram = bad["exact"]["grams"][0]["gram"]
        gram[i][j] = gram[j][i] = str(Fraction(gram[i][j]) + delta)
        assert not verify_exact(bad).passed


def test_the_motzkin_polynomial_stays_without_a_certificate():
    prog = SOSProgram(("x", "y"))
    prog.add_sos(x ** 4 * y ** 2 + x ** 2 * y ** 4 - 3 * x ** 2 * y ** 2 + 1, name="p")
    result = prog.solve(time_limit=20)
    assert not result.feasible and result.status in ("infeasible", "unknown")


def test_near_feasible_polynomials_that_are_negative_somewhere_get_no_certificate():
    # p_a - 2^-30 is -2^-30 at the real zeros of p_a; f^2 + 1 - 2^-30 x^2 y^4 is negative on f's zero lines far
    # out: neither is nonnegative, so neither is SOS, although the solver returns a near-feasible point for both
    for p in ((y - x * x) ** 2 + (y * y - x - 1) ** 2 - 2.0 ** -30, F ** 2 + 1 - 2.0 ** -30 * x ** 2 * y ** 4):
        prog = SOSProgram(("x", "y"))
        prog.add_sos(p, name="p")
        result = prog.solve(time_limit=20)
        assert result.status == "unknown", result.message  # the solver's near-feasible point, refused
        assert result.exact_certificate() is None and not result.exact_report.passed


def test_a_point_off_its_face_is_closed_to_the_face_not_to_a_zero_block():
    # Clarabel's inaccurate even block of f^2 + 1 on (1, x^2, x y, y^2) (4 digits): the face (above) is
    # diag(1, 0, 0, 0), so the kernel closure is the three coordinates x^2, x y, y^2. Its near-kernel vectors
    # carry 2e-3 on the coordinate 1 (the off-face entries) beside eigenvalues up to 2e-4: the relation e_1 must
    # be accepted at that distance (sqrt 2e-4 = 1.4e-2), or the closure would be everything and Q(1, 1) = 1 lost.
    import numpy as np

    from certify.sos.kernel_facial import closure_vectors

    q = np.array([[1.0, -2.1393e-03, 8.2064e-04, -2.1361e-03],
                  [-2.1393e-03, 6.5251e-05, 4.7743e-05, -6.7921e-05],
                  [8.2064e-04, 4.7743e-05, 5.4085e-05, -6.6391e-05],
                  [-2.1361e-03, -6.7921e-05, -6.6391e-05, 9.7377e-05]])
    assert closure_vectors(q, [0, 1, 2, 3], 1e-3) == [{1: 1}, {2: 1}, {3: 1}]


def test_a_thin_kernel_in_many_rows_is_not_closed():
    # one kernel direction in 20 rows: the relation lattice's expected shortest vector (Gaussian heuristic,
    # sqrt(20 / (2 pi e)) 1e8^(1/20) = 2.7) is below the coefficient bound 12, so small integer vectors nearly
    # orthogonal to a random direction exist whatever the direction: no closure is guessed
    import numpy as np

    from certify.sos.kernel_facial import CLOSURE_SCALES, _integer_relations, closure_vectors

    v = np.random.default_rng(1).standard_normal(20)
    v /= np.linalg.norm(v)
    q = np.eye(20) - np.outer(v, v)
    assert _integer_relations(v[:, None], CLOSURE_SCALES[0], 1e-3) is None
    assert closure_vectors(q, list(range(20))) == []
