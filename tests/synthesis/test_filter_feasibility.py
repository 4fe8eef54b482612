"""Filter feasibility under input bounds, against truths established by hand.

Double integrator p' = v, v' = u (and a stable internal state w' = p - w), h = 1 - p, gamma = [1, 2] (k: (s + 1)(s + 2) = s^2 + 3 s + 2):
mu(x, u) = -u - 3 v + 2 (1 - p). Over |u| <= u_max, mu_max = u_max - 3 v + 2 (1 - p). The cascade's
safe set is S_phi = {phi_1 = 1 - p >= 0, phi_2 = phi_1' + phi_1 = 1 - p - v >= 0}. With p in [-1, 1],
v in [-1, 1]: mu_max - 2 phi_2 = u_max - v >= u_max - 1, and (p, v) = (0, 1) is in S_phi (phi_1 = 1,
phi_2 = 0) with mu_max = u_max - 1, so the minimum over S_phi is u_max - 1 and the filter is feasible
on S_phi iff u_max >= 1 (multipliers y = (0, 2)). On the larger S = {p <= 1} the minimum would be
u_max - 3 at (1, 1), a state outside S_phi (phi_2 = -1) that the filter never visits.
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


def test_threshold_u_max_1_on_s_phi_is_exact():
    at = section(bounded(), u_max=1.0)
    assert at["verdict"] == "certified" and at["method"] == "linear-lagrangian" and at["set"] == "cascade"
    assert sympy.Rational(at["lower_bound"]) == 0 and [sympy.Rational(y) for y in at["multipliers"]] == [0, 2]
    assert sympy.Rational(section(bounded())["lower_bound"]) == 2  # u_max = 3: u_max - 1
    below = section(bounded(), u_max=0.9)
    assert below["verdict"] == "refuted"
    p, v, w = (sympy.Rational(x) for x in below["witness"])
    # the witness is in S_phi and the box, and mu_max there is negative by hand: 0.9 - 3 v + 2 (1 - p)
    assert 1 - p >= 0 and 1 - p - v >= 0 and -1 <= p <= 1 and -1 <= v <= 1
    assert sympy.Rational(9, 10) - 3 * v + 2 * (1 - p) < 0
    assert sympy.Rational(below["mu_max_at_witness"]) >= sympy.Rational(9, 10) - 3 * v + 2 * (1 - p)
    assert w == 0  # a state mu and S_phi do not involve is left at 0, not at the LP's far bound


def test_states_outside_s_phi_are_not_witnesses():
    # u_max = 2.9: (1, 1) gives mu_max = -0.1 < 0 but is outside S_phi; on S_phi the filter is feasible
    assert section(bounded(), u_max=2.9)["verdict"] == "certified"


def test_unbounded_velocity_is_bounded_by_the_cascade():
    # v free: S_phi caps v at 1 - p, so min mu_max = u_max + 2 + min (p - 3) over p in [-1, 1] = u_max - 2
    # (v = 1 - p, p = -1; multipliers (0, 3): mu_max - 3 phi_2 = u_max - 1 + p)
    assert section(bounded(domain="p = [-1, 1]"), u_max=2.0)["lower_bound"] == "0"
    out = section(bounded(domain="p = [-1, 1]"), u_max=1.5)
    assert out["verdict"] == "refuted"
    p, v, _ = (sympy.Rational(w) for w in out["witness"])
    assert sympy.Rational(3, 2) - 3 * v + 2 * (1 - p) < 0 and p <= 1 and 1 - p - v >= 0


def test_a_domain_open_where_mu_max_falls_gives_a_far_witness():
    # p and v free: along v = 1 - p (phi_2 = 0) mu_max = u_max - 1 + p, unbounded below as p -> -oo, so
    # no bound on u helps; the witness lies far out on that ray, a genuine state of S_phi in the domain
    out = section(bounded(domain="w = [-1, 1]", box="[-100, 100]"))
    assert out["verdict"] == "refuted"
    p, v, _ = (sympy.Rational(w) for w in out["witness"])
    assert 100 - 3 * v + 2 * (1 - p) < 0 and 1 - p >= 0 and 1 - p - v >= 0


def test_one_sided_bounds():
    # u >= 0 cannot push mu up (mu decreases in u): mu_max = -3 v + 2 (1 - p), min -1 on S_phi at (0, 1)
    assert section(bounded(box="[0, inf]"))["verdict"] == "refuted"
    # u <= 0 unbounded below: mu can be made as large as needed everywhere
    assert section(bounded(box="[-inf, 0]"))["verdict"] == "certified"


def test_multipliers_are_needed_when_the_box_leaves_the_safe_set():
    # p in [-1, 3]: the box alone allows p = 3 (outside S); the multiplier 2 of phi_2 removes p and v and
    # gives the LP's exact value u_max - 1.
    out = section(bounded(domain="p = [-1, 3], v = [-1, 1]"), u_max=5.0)
    assert out["verdict"] == "certified"
    assert [sympy.Rational(y) for y in out["multipliers"]] == [0, 2] and sympy.Rational(out["lower_bound"]) == 4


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
    assert exact_witness_value(nf, [Fraction(1), Fraction(1), Fraction(0)]) is None  # phi_2 = -1: outside S_phi
    assert exact_witness_value(nf, [Fraction(0), Fraction(1), Fraction(0)]) == 2  # mu_max = 3 - 3 + 2


TRIPLE_INTEGRATOR = """
[problem]
name = "triple-integrator"
[system]
states = ["x1", "x2", "x3", "w"]
inputs = ["u"]
[parameters]
u_max = 2.0
[dynamics]
f = ["x2", "x3", "0", "x1 - w"]
g = [["0"], ["0"], ["1"], ["0"]]
[cbf]
h = "x1"
gamma = [1, 1, 1]
[inputs]
bounds = { u = ["-u_max", "u_max"] }
[domain]
bounds = { x1 = [0, 1], x2 = [-1, 1], x3 = [-1, 1] }
"""


def test_relative_degree_three_threshold_by_hand():
    """(w' = x1 - w is the internal state.) phi_1 = x1, phi_2 = x1 + x2, phi_3 = x1 + 2 x2 + x3,
    mu = u + x1 + 3 x2 + 3 x3. Minimise
    x1 + 3 x2 + 3 x3 over S_phi in the box: where x3 = -x1 - 2 x2 >= -1 (phi_3 = 0) it is -(2 x1 + 3 x2)
    with x1 + 2 x2 <= 1, x1 <= 1, largest 2 at (1, 0); where x3 = -1 (x1 + 2 x2 >= 1) it is
    (x1 + 2 x2) + x2 - 3 >= 1 + x2 - 3 >= -2 (x2 >= 0 there since x1 <= 1). So min mu_max = u_max - 2,
    at (1, 0, -1): feasible on S_phi iff u_max >= 2 (three multipliers, one per phi_i; e.g. y = (0, 0, 3/2):
    mu_max - 3/2 phi_3 = u_max - x1 / 2 + 3 x3 / 2 >= u_max - 2 on the box)."""
    at = section(TRIPLE_INTEGRATOR)
    assert at["verdict"] == "certified" and sympy.Rational(at["lower_bound"]) == 0
    assert len(at["multipliers"]) == 3 and all(sympy.Rational(y) >= 0 for y in at["multipliers"])
    assert sympy.Rational(section(TRIPLE_INTEGRATOR, u_max=5.0)["lower_bound"]) == 3
    below = section(TRIPLE_INTEGRATOR, u_max=1.9)
    assert below["verdict"] == "refuted"
    x1, x2, x3, _ = (sympy.Rational(w) for w in below["witness"])
    assert x1 >= 0 and x1 + x2 >= 0 and x1 + 2 * x2 + x3 >= 0 and 0 <= x1 <= 1 and abs(x2) <= 1 and abs(x3) <= 1
    assert sympy.Rational(19, 10) + x1 + 3 * x2 + 3 * x3 < 0
