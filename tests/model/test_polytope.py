"""Exact support values sigma_U(c) = max over U of c'u (certify/model/polytope.py) against hand geometry.

The sets, drawn by hand:

* the triangle T = {u1 + u2 <= 2, u1 - u2 <= 2, u1 >= -1, |u2| <= 3}: u1 + u2 <= 2 meets u1 = -1 at
  (-1, 3), u1 - u2 <= 2 meets it at (-1, -3), the two slanted rows meet at (2, 0); |u2| <= 3 is slack except at
  the two left corners. So sigma_T(1, 0) = 2, sigma_T(0, 1) = 3, sigma_T(-1, -1) = 1 + 3 = 4, sigma_T(-1, 0) = 1.
* the half-plane H = {u1 <= 1} in R^2: sigma_H(c) = c1 for c = (c1, 0) with c1 >= 0, oo otherwise (H recedes
  along -e1 and +-e2); its one basic point is (1, 0) (the vertex of H n rowspace = the u1-axis).
* the box [0, inf) x [-2, 5]: sigma((3, -1)) = oo (u1 grows), sigma((-3, -1)) = 0 + 2 = 2 at (0, -2).
"""

import sympy

from certify.model import polytope as poly

R = sympy.Rational
TRIANGLE = [((R(1), R(1)), R(2)), ((R(1), R(-1)), R(2)), ((R(-1), R(0)), R(1)), ((R(0), R(1)), R(3)),
            ((R(0), R(-1)), R(3))]


def _proof_holds(rows, c, found):
    """The support's proof by hand arithmetic: its point is in U and reaches the value, the multipliers are
    >= 0 and combine the rows into c with right-hand side the value."""
    z, u = found.multipliers, found.point
    assert all(z_k >= 0 for z_k in z)
    assert [sum(z_k * a[i] for z_k, (a, _) in zip(z, rows)) for i in range(len(c))] == list(c)
    assert sum(z_k * b for z_k, (_, b) in zip(z, rows)) == found.value
    assert all(sum(a_i * u_i for a_i, u_i in zip(a, u)) <= b for a, b in rows)
    assert sum(c_i * u_i for c_i, u_i in zip(c, u)) == found.value


def test_triangle_vertices_and_support_values():
    assert sorted(poly.basic_points(TRIANGLE, 2)) == sorted([(2, 0), (-1, 3), (-1, -3)])
    for c, value in (((1, 0), 2), ((0, 1), 3), ((-1, -1), 4), ((-1, 0), 1), ((0, 0), 0)):
        found = poly.support(TRIANGLE, c)
        assert found.value == value
        _proof_holds(TRIANGLE, c, found)
    assert poly.bounded(TRIANGLE, 2) and poly.full_dimensional(poly.basic_points(TRIANGLE, 2), 2)


def test_half_plane_is_open_in_every_direction_but_one():
    half = [((R(1), R(0)), R(1))]
    assert poly.support(half, (R(5, 2), 0)).value == R(5, 2)
    assert poly.support(half, (0, 1)).value == sympy.oo and poly.support(half, (-1, 0)).value == sympy.oo
    assert poly.basic_points(half, 2) == [(1, 0)] and not poly.bounded(half, 2)


def test_one_sided_box_and_irrational_directions():
    box = [((R(0), R(1)), R(5)), ((R(-1), R(0)), R(0)), ((R(0), R(-1)), R(2))]  # u1 >= 0, -2 <= u2 <= 5
    assert poly.support(box, (3, -1)).value == sympy.oo
    found = poly.support(box, (-3, -1))
    assert found.value == 2 and found.point == (0, -2)
    # an exact irrational direction (a nonlinear system's b at a rational state): sigma(-sqrt(2), 1) = 5 at (0, 5)
    assert poly.support(box, (-sympy.sqrt(2), 1)).value == 5


def test_flat_and_empty_sets_are_told_apart():
    segment = [((R(1), R(1)), R(0)), ((R(-1), R(-1)), R(0)), ((R(1), R(0)), R(1)), ((R(-1), R(0)), R(1))]
    points = poly.basic_points(segment, 2)
    assert sorted(points) == [(-1, 1), (1, -1)] and not poly.full_dimensional(points, 2)
    empty = [((R(1), R(0)), R(-1)), ((R(-1), R(0)), R(-1)), ((R(0), R(1)), R(1)), ((R(0), R(-1)), R(1))]
    assert poly.basic_points(empty, 2) == []  # u1 <= -1 and u1 >= 1
