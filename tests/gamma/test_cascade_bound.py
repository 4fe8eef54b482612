"""cartpole-mimo's full-state claim (certify/gamma/cascade_bound.py) against the truth, and its re-check.

The truth comes from the plant itself, integrated here with our own RK4: the cart-pole of the paper's
eq. cart-pole-mimo, u solved at every stage from the two equations the designed law enforces (the barrier
constraint held active, mu(x, u) = 0, and certify's equality (1 + sin^2) (s'' + s + 433/250 s') = 0).
Hand analysis of that loop: h'' + (g1 + g2) h' + g1 g2 h = 0 and s'' = -s - 433/250 s' exactly, so the
loop is well posed exactly while sup_t h(t) < 1/2 (h = 1/2 is theta = 0, where the two rows in u are
dependent). The certified region must imply that, and the bounds the claim states must hold.
"""

from __future__ import annotations

import copy
import math
from fractions import Fraction

import pytest

from certify.certificate.check import check_certificate
from certify.pipeline.run import run_problem
from helpers import bundled

K2 = 433 / 250


def _inputs(x, g1, g2):
    """u = (u1, u2) with mu(x, u) = 0 and the designed equality, from the plant's equations (2x2 solve)."""
    s, th, sd, thd = x
    S, C = math.sin(th), math.cos(th)
    m = 1 + S * S
    h, hd = C - 0.5, -S * thd
    # h'' = -C thd^2 - S thdd, (1 + S^2) thdd = -thd^2 S C + 2 S + C u1 + 2 u2; the target h'' of mu = 0:
    target = -(g1 + g2) * hd - g1 * g2 * h
    a11, a12 = -S * C / m, -2 * S / m
    b1 = target + C * thd**2 + S * (-thd**2 * S * C + 2 * S) / m
    # the equality: s S^2 + s + K2 sd S^2 + K2 sd - thd^2 S + u1 + u2 C + S C = 0
    a21, a22 = 1.0, C
    b2 = -(s * S * S + s + K2 * sd * S * S + K2 * sd - thd**2 * S + S * C)
    det = a11 * a22 - a12 * a21
    return (b1 * a22 - a12 * b2) / det, (a11 * b2 - a21 * b1) / det, det


def _plant(x, g1, g2):
    s, th, sd, thd = x
    u1, u2, _ = _inputs(x, g1, g2)
    S, C = math.sin(th), math.cos(th)
    m = 1 + S * S
    return (sd, thd, (-thd**2 * S + C * S + u1 + C * u2) / m, (-thd**2 * C * S + 2 * S + C * u1 + 2 * u2) / m)


def _rk4(x, g1, g2, t_final, dt=1e-3):
    """The trajectory (every 10th step) and the smallest |det M| met (the loop breaks where it vanishes)."""
    path, smallest = [tuple(x)], abs(_inputs(x, g1, g2)[2])
    for k in range(int(round(t_final / dt))):
        try:
            k1 = _plant(x, g1, g2)
            k2 = _plant([a + dt / 2 * b for a, b in zip(x, k1)], g1, g2)
            k3 = _plant([a + dt / 2 * b for a, b in zip(x, k2)], g1, g2)
            k4 = _plant([a + dt * b for a, b in zip(x, k3)], g1, g2)
        except (OverflowError, ZeroDivisionError):  # a stage landed on the singular set (det M = 0)
            return path, 0.0
        x = [a + dt / 6 * (p + 2 * q + 2 * r + w) for a, p, q, r, w in zip(x, k1, k2, k3, k4)]
        smallest = min(smallest, abs(_inputs(x, g1, g2)[2]))
        if smallest < 1e-4:  # at the singular set: u is unbounded, the loop ends here
            break
        if k % 10 == 9:
            path.append(tuple(x))
    return path, smallest


@pytest.fixture(scope="module")
def certificate() -> dict:
    outcome = run_problem(bundled("cartpole-mimo"), validation=False)
    return outcome.certificate.to_json()


def _numbers(certificate):
    cascade = certificate["gamma"]["cascade"]
    frac = lambda t: float(Fraction(t))  # noqa: E731
    return cascade, frac(cascade["H"]), [frac(v) for v in cascade["arc"]], frac(cascade["rate_bound"])


def _in_box(x, g1, H, arc):
    h = math.cos(x[1]) - 0.5
    phi2 = -math.sin(x[1]) * x[3] + g1 * h
    return arc[0] < x[1] < arc[1] and 0 <= h <= H and 0 <= phi2 <= g1 * H


def test_cartpole_mimo_claims_every_gamma_from_x0(certificate):
    full = next(c for c in certificate["claims"] if c["kind"] == "full-state")
    assert full["gamma"] == {"kind": "every", "min": 0.0} and full["region"] == {"kind": "cascade-box"}
    assert certificate["gamma"]["x0_in_region"] is True and certificate["gamma"]["gamma_min"] is None
    _, H, arc, _ = _numbers(certificate)
    assert math.cos(0.1) - 0.5 <= H < 0.5 and arc[0] < 0.1 < math.pi / 3 < arc[1]
    assert check_certificate(certificate).passed


GAMMAS = [(0.5, 0.5), (2, 2), (10, 10), (40, 40), (1, 20)]
STARTS = [(0, 0.1, 0, 0), (2, 0.5, -1, 0), (-1, 0.9, 3, 0.2)]
# (-1, 0.9, 3, 0.2) has phi_2 = -sin(0.9) 0.2 + g1 (cos(0.9) - 1/2) >= 0 only for g1 >= 1.29 (by hand): it is in the
# box from gamma_1 = 2 on, and outside it at gamma_1 = 0.5 and 1.
IN_BOX = [(g, x0) for g in GAMMAS for x0 in STARTS if not (x0 == STARTS[2] and g[0] < 1.29)]


def test_the_hand_box_membership_matches_the_certificate(certificate):
    _, H, arc, _ = _numbers(certificate)
    assert all(_in_box(x0, g[0], H, arc) for g, x0 in IN_BOX)
    assert not any(_in_box(STARTS[2], g1, H, arc) for g1 in (0.5, 1.0, 1.28))


@pytest.mark.parametrize(("gammas", "x0"), IN_BOX)
def test_the_stated_bounds_hold_on_the_plant(certificate, gammas, x0):
    g1, g2 = gammas
    _, H, arc, rate = _numbers(certificate)
    assert _in_box(x0, g1, H, arc)
    path, smallest = _rk4(list(x0), g1, g2, t_final=12.0 if min(g1, g2) >= 1 else 30.0)
    P = certificate["V"]["P"]
    V = [sum(P[i][j] * x[2 * i] * x[2 * j] for i in range(2) for j in range(2)) for x in path]  # eta = (s, sdot)
    assert smallest > 1e-3  # never near the singular set: the loop is well posed all along
    assert all(arc[0] < x[1] < arc[1] and -1e-9 <= math.cos(x[1]) - 0.5 <= H + 1e-12 for x in path)
    assert max(abs(x[3]) for x in path) <= g1 * rate
    assert all(b <= a * (1 + 1e-9) + 1e-12 for a, b in zip(V, V[1:]))
    end = path[-1]
    assert abs(math.cos(end[1]) - 0.5) < 1e-3 and abs(end[3]) < 1e-2 and abs(end[0]) + abs(end[2]) < 1e-2


def _sup_h(h0, v0, g):
    """sup over t >= 0 of the critically damped h = e^(-g t) (h0 + (v0 + g h0) t) (g1 = g2 = g; hand solution)."""
    c = v0 + g * h0
    t = max(0.0, (c - g * h0) / (g * c)) if c > 0 else 0.0
    return max(h0, math.exp(-g * t) * (h0 + c * t))


def test_outside_the_box_a_small_gamma_crosses_the_singular_set(certificate):
    """theta0 = 0.3 moving towards 0: the true threshold (sup h < 1/2) is below the gamma the box certifies."""
    _, H, arc, _ = _numbers(certificate)
    x0 = [0, 0.3, 0, -1.5]
    h0, v0 = math.cos(0.3) - 0.5, -math.sin(0.3) * -1.5
    lo, hi = 0.01, 100.0  # bisect the true threshold on the hand solution
    for _ in range(60):
        mid = math.sqrt(lo * hi)
        lo, hi = (lo, mid) if _sup_h(h0, v0, mid) < 0.5 else (mid, hi)
    certified = v0 / (H - h0)  # the box at gamma_1 needs L_f h + g1 h <= g1 H
    assert hi <= certified and not _in_box(x0, 0.99 * certified, H, arc) and _in_box(x0, 1.01 * certified, H, arc)
    _, smallest = _rk4(list(x0), 0.5 * hi, 0.5 * hi, t_final=1.0)
    assert smallest < 1e-2  # below the threshold the plant reaches theta ~ 0: M is singular, u unbounded
    path, smallest = _rk4(list(x0), 1.01 * certified, 1.01 * certified, t_final=3.0)
    assert smallest > 1e-3 and all(x[1] > arc[0] for x in path)


@pytest.mark.parametrize(("path", "value"), [
    (("H",), "1/2"), (("H",), "1/3"), (("arc", 0), "1/100"), (("arc", 1), "1"), (("slope", "delta"), "1/10"),
    (("joint", "delta"), "1/100"), (("slope", "proof"), "SF"), (("joint", "proof"), "O"), (("slope", "expression"), "-cos(theta)"),
    (("rate_bound",), "7"), (("angle",), "s"), (("method",), "composite")])
def test_a_tampered_cascade_fails_check(certificate, path, value):
    data = copy.deepcopy(certificate)
    node = data["gamma"]["cascade"]
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    assert not check_certificate(data).passed


@pytest.mark.parametrize("edit", ["x0", "gamma_min", "region", "drop", "mu_e"])
def test_the_cascade_numbers_around_it_are_checked(certificate, edit):
    data = copy.deepcopy(certificate)
    if edit == "x0":
        data["gamma"]["x0_in_region"] = False
    elif edit == "gamma_min":
        data["gamma"]["gamma_min"] = 1.0
    elif edit == "region":
        data["gamma"]["region"]["kind"] = "global"
    elif edit == "drop":
        del data["gamma"]["cascade"]
    else:
        data["mu_e"] = 0.5
    assert not check_certificate(data).passed


@pytest.mark.parametrize(("x", "inside"), [((0, 0.1, 0, 0), True), ((3, 0.5, -2, 0), True),
                                           ((0, 0.3, 0, -1.5), False), ((0, 0.05, 0, 0), False)])
def test_check_x0_places_states_in_the_cascade_box(certificate, x, inside):
    """`certify check --x0`: in the box for every gamma iff thetadot = 0, 0 <= h <= H and theta in the arc."""
    import contextlib
    import io
    import json

    from certify.cli.main import main
    from helpers import scratch_dir

    path = scratch_dir("cascade-x0") / "certificate.json"
    path.write_text(json.dumps(certificate))
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        code = main(["check", str(path), "--x0", *map(str, x), "--json"])
    assert code == 0
    assert json.loads(out.getvalue())["x0"]["inside"] is inside
