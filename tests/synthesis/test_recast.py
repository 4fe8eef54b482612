"""Exact recasting: sin/cos on the circle, arc constraints, Taylor enclosures, refusals."""

import math

import numpy as np
import pytest
import sympy

from certify.errors import CertifyError
from certify.synthesis.recast import recast

theta, omega, x = sympy.symbols("theta omega x", real=True)


def test_sin_cos_become_circle_variables_and_rational_terms_split():
    q = [omega, (-sympy.sin(theta) - omega) / (2 - sympy.cos(theta))]
    rc = recast(q, [theta, omega], {theta: (-1.0, 1.5)})
    s, c = rc.angles[theta]
    assert rc.variables == (s, c, omega)
    assert rc.equalities == (s**2 + c**2 - 1,)
    numerator, denominator = rc.rewrite(q[1])
    assert sympy.simplify(numerator / denominator - (-s - omega) / (2 - c)) == 0
    # the arc constraint holds exactly on the true circle inside the bounds, and fails outside
    arc = sympy.lambdify([s, c], rc.inequalities[0])
    for angle in np.linspace(-1.0, 1.5, 11):
        assert arc(math.sin(angle), math.cos(angle)) >= -1e-12
    assert arc(math.sin(2.0), math.cos(2.0)) < 0


def test_time_derivatives_of_the_recast_variables():
    rc = recast([sympy.sin(theta)], [theta, omega], {})
    s, c = rc.angles[theta]
    derivatives = rc.time_derivatives({theta: omega, omega: -sympy.sin(theta)})
    assert derivatives[s] == sympy.cos(theta) * omega and derivatives[c] == -sympy.sin(theta) * omega


def test_multiple_angles_are_expanded():
    rc = recast([sympy.sin(2 * theta)], [theta], {})
    s, c = rc.angles[theta]
    numerator, denominator = rc.rewrite(sympy.sin(2 * theta))
    assert sympy.expand(numerator - 2 * s * c) == 0 and denominator == 1


def test_bare_angle_gets_sound_taylor_enclosures():
    rc = recast([-theta + sympy.sin(theta)], [theta], {theta: (-1.0, 1.0)})
    s, c = rc.angles[theta]
    assert theta in rc.variables and rc.bare == (theta,)
    enclosures = [sympy.lambdify([theta, s, c], g) for g in rc.inequalities if g.has(theta)]
    assert len(enclosures) == 2
    for angle in np.linspace(-1.0, 1.0, 41):  # the true (theta, sin, cos) satisfies every enclosure
        assert all(f(angle, math.sin(angle), math.cos(angle)) >= 0 for f in enclosures)
    assert min(f(0.5, math.sin(0.5) + 0.01, math.cos(0.5)) for f in enclosures) < 0  # and they bite


def test_bare_angle_without_bounds_is_refused():
    with pytest.raises(CertifyError, match="give \\[domain\\] bounds"):
        recast([-theta + sympy.sin(theta)], [theta], {})


@pytest.mark.parametrize("expr", [sympy.exp(x), sympy.log(1 + x**2), sympy.sqrt(1 + x**2), sympy.Abs(x),
                                  sympy.Max(x, 0), sympy.sin(x * omega)])
def test_other_non_polynomial_terms_are_refused(expr):
    with pytest.raises(CertifyError, match="recast"):
        recast([expr], [x, omega], {})


def test_irrational_constants_are_not_refused_as_fractional_powers():
    """sqrt(3) (e.g. from cos(pi/6)) is a number, not a fractional power of a variable: (x, s, c) stay exact."""
    rc = recast([sympy.sqrt(3) * sympy.sin(theta) - x / 2], [x, theta], {})
    numerator, denominator = rc.rewrite(sympy.sqrt(3) * sympy.sin(theta) - x / 2)
    s, _ = rc.angles[theta]
    assert sympy.simplify(numerator / denominator - (sympy.sqrt(3) * s - x / 2)) == 0
    with pytest.raises(CertifyError, match="fractional power"):
        recast([sympy.sqrt(x) + 1], [x], {})
