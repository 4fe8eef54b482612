"""Filter feasibility under input bounds, against truths established by hand.

Double integrator p' = v, v' = u (and a stable internal state w' = p - w), h = 1 - p, gamma = [1, 2] (k: (s + 1)(s + 2) = s^2 + 3 s + 2):
mu(x, u) = -u - 3 v + 2 (1 - p). Over |u| <= u_max, mu_max = u_max - 3 v + 2 (1 - p); on p <= 1 with
p in [-1, 1], v in [-1, 1] its minimum is u_max - 3 at (p, v) = (1, 1). So the filter is feasible on
the safe set iff u_max >= 3.
"""

import sympy

from certify.analysis.normal_form import normal_form
from certify.model.problem import problem_from_text
from certify.synthesis.filter_feasibility import exact_witness_value, feasibility_section

DOUBLE_INTEGRATOR = """
[problem]
name = "double-integrator"
[system]
states = ["p", "v", "w"]
inputs = ["u"]
[parameters]
u_max = 3.0
[dynamics]
f = ["v", "0", "p - w"]
g = [["0"], ["1"], ["0"]]
[cbf]
h = "1 - p"
gamma = [1, 2]
"""


def section(text: str, **overrides):
    return feasibility_section(normal_form(problem_from_text(text, source="t.toml", overrides=overrides or None)))


def bounded(box: str = '["-u_max", "u_max"]', domain: str = "p = [-1, 1], v = [-1, 1]") -> str:
    return DOUBLE_INTEGRATOR + f"[inputs]\nbounds = {{ u = {box} }}\n[domain]\nbounds = {{ {domain} }}\n"


def test_no_bounds_no_section():
    assert section(DOUBLE_INTEGRATOR) is None


def test_threshold_u_max_3_is_exact():
    at = section(bounded())
    assert at["verdict"] == "certified" and at["method"] == "linear-lagrangian"
    assert sympy.Rational(at["lower_bound"]) == 0
    above = section(bounded(), u_max=4.0)
    assert sympy.Rational(above["lower_bound"]) == 1
    below = section(bounded(), u_max=2.9)
    assert below["verdict"] == "refuted"
    p, v, _ = (sympy.Rational(w) for w in below["witness"])
    # the witness is in S and the box, and mu_max there is negative by hand: 2.9 - 3 v + 2 (1 - p)
    assert p <= 1 and -1 <= p and -1 <= v <= 1
    assert sympy.Rational(29, 10) - 3 * v + 2 * (1 - p) < 0
    assert sympy.Rational(below["mu_max_at_witness"]) >= sympy.Rational(29, 10) - 3 * v + 2 * (1 - p)


def test_unbounded_velocity_is_never_feasible():
    out = section(bounded(domain="p = [-1, 1]"), u_max=100.0)
    assert out["verdict"] == "refuted"
    p, v, _ = (sympy.Rational(w) for w in out["witness"])
    assert 100 - 3 * v + 2 * (1 - p) < 0 and p <= 1


def test_one_sided_bounds():
    # u >= 0 cannot push mu up (mu decreases in u): mu_max = -3 v + 2 (1 - p), min -3 at (1, 1)
    assert section(bounded(box="[0, inf]"))["verdict"] == "refuted"
    # u <= 0 unbounded below: mu can be made as large as needed everywhere
    assert section(bounded(box="[-inf, 0]"))["verdict"] == "certified"


def test_multiplier_of_h_is_needed_when_the_box_leaves_the_safe_set():
    # p in [-1, 3]: the box alone allows p = 3 (outside S); L(0) = u_max - 3 + 2 (1 - 3) < 0, but
    # t = 2 (p_j / c_j for p) removes p and gives the LP's exact value u_max - 3.
    out = section(bounded(domain="p = [-1, 3], v = [-1, 1]"), u_max=5.0)
    assert out["verdict"] == "certified"
    assert sympy.Rational(out["multiplier"]) == 2 and sympy.Rational(out["lower_bound"]) == 2


TWO_INPUTS = """
[problem]
name = "two-inputs"
[system]
states = ["x1", "x2"]
inputs = ["u1", "u2"]
[dynamics]
f = ["0", "x1 - x2"]
g = [["1", "1"], ["0", "0"]]
[cbf]
h = "1 - x1"
gamma = [1]
[inputs]
bounds = { u1 = [-1, 1], u2 = [-2, 2] }
[domain]
bounds = { x1 = [-5, 5] }
"""


def test_two_inputs_sum_their_best_sides():
    # mu = -(u1 + u2) + (1 - x1): mu_max = 3 + 1 - x1 >= 3 on x1 <= 1 (multiplier t = 1 of h)
    out = section(TWO_INPUTS)
    assert out["verdict"] == "certified" and sympy.Rational(out["lower_bound"]) == 3


PENDULUM = """
[problem]
name = "pendulum-rate"
[system]
states = ["x1", "x2"]
inputs = ["u"]
[parameters]
u_max = 0.5
[dynamics]
f = ["x2", "-sin(x1)"]
g = [["0"], ["1"]]
[cbf]
h = "1 - x2"
gamma = [1]
[inputs]
bounds = { u = ["-u_max", "u_max"] }
[domain]
bounds = { x1 = [-3, 3], x2 = [-3, 3] }
"""


def test_nonlinear_witness_by_hand():
    # mu = sin(x1) - u + 1 - x2: mu_max = sin(x1) + 1.5 - x2, min on x2 <= 1 is -0.5 at (-pi/2, 1)
    out = section(PENDULUM)
    assert out["verdict"] == "refuted"
    x1, x2 = (sympy.Rational(w) for w in out["witness"])
    assert x2 <= 1 and (sympy.sin(x1) + sympy.Rational(3, 2) - x2).is_negative


def test_nonlinear_without_witness_is_proved_by_interval_subdivision():
    # u_max = 2: mu_max >= -1 + 3 - 1 = 1 on S, so on S_phi too: the interval subdivision proves it
    out = section(PENDULUM, u_max=2.0)
    assert out["verdict"] == "certified" and out["method"] == "interval-cover" and out["set"] == "cascade"


def test_exact_value_rejects_states_outside_the_safe_set():
    nf = normal_form(problem_from_text(bounded(), source="t.toml"))
    from fractions import Fraction
    assert exact_witness_value(nf, [Fraction(11, 10), Fraction(0), Fraction(0)]) is None  # h < 0
    assert exact_witness_value(nf, [Fraction(0), Fraction(2), Fraction(0)]) is None  # outside the domain box
    assert exact_witness_value(nf, [Fraction(1), Fraction(1), Fraction(0)]) == 0  # mu_max = 3 - 3 + 0
