"""The filter QP by active sets (certify/validation/active_set.py) against hand solutions and Clarabel.

Hand-solved cases: one barrier row (active and inactive), two rows (a barrier row and a box side),
an equality with a barrier row, the relaxed CLF (its slack trades with the input at the weight),
and an infeasible one (the active set must not pass; Clarabel then says infeasible). Random QPs:
the active-set solution passes KKT conditions checked here with numpy alone (active rows read off
the solution, multipliers by least squares, stationarity residual, signs), and agrees with
Clarabel's solution of the same QP.
"""

import numpy as np
import pytest

from certify.validation.active_set import active_set_filter_qp
from certify.validation.filters import QPData, _clarabel_filter_qp, _solve_filter_qp


def qp(u_ref, mu0, a, E=(), e0=(), clf=None) -> QPData:
    m = len(u_ref)
    V, LfV, LgV = clf if clf is not None else (None, None, None)
    return QPData(np.array(u_ref, float), float(mu0), np.array(a, float), np.array(E, float).reshape(len(e0), m),
                  np.array(e0, float), V, LfV, None if LgV is None else np.array(LgV, float))


def solve(data, relaxed=True, weight=1e3, box=None, rate=1.0):
    z, ok = active_set_filter_qp(data, rate, relaxed, weight, box)
    return z, ok


def test_one_barrier_row_by_hand():
    # min u^2 s.t. -2 + u >= 0: u = 2 (active); with mu0 = 1 the filter is inactive: u = u_ref
    z, ok = solve(qp([0.0], -2.0, [1.0]))
    assert ok and z == pytest.approx([2.0], abs=1e-14)
    z, ok = solve(qp([0.3], 1.0, [1.0]))
    assert ok and z == pytest.approx([0.3], abs=1e-14)


def test_barrier_row_and_box_side_by_hand():
    # min |u|^2 s.t. u1 + u2 >= 2: u = (1, 1); with u1 <= 0.5 the projection onto u1 + u2 = 2, u1 = 0.5: (0.5, 1.5)
    data = qp([0.0, 0.0], -2.0, [1.0, 1.0])
    z, ok = solve(data)
    assert ok and z == pytest.approx([1.0, 1.0], abs=1e-14)
    z, ok = solve(data, box=(np.array([-np.inf, -np.inf]), np.array([0.5, np.inf])))
    assert ok and z == pytest.approx([0.5, 1.5], abs=1e-14)


def test_equality_and_barrier_row_by_hand():
    # u1 - u2 = 0 and u1 + u2 >= 2 from u_ref = (3, -1): the equality gives (1, 1) (u1 + u2 = 2, barrier weakly active)
    z, ok = solve(qp([3.0, -1.0], -2.0, [1.0, 1.0], E=[[1.0, -1.0]], e0=[0.0]))
    assert ok and z == pytest.approx([1.0, 1.0], abs=1e-12)
    # from u_ref = (3, 1) the equality alone gives (2, 2), where the barrier is slack
    z, ok = solve(qp([3.0, 1.0], -2.0, [1.0, 1.0], E=[[1.0, -1.0]], e0=[0.0]))
    assert ok and z == pytest.approx([2.0, 2.0], abs=1e-12)


def test_relaxed_clf_slack_by_hand():
    # LgV u - delta <= -LfV - rate V with LgV = 1, LfV = 1, V = 0: u - delta = -1 at the optimum of
    # u^2 + w delta^2, so u = -w / (1 + w), delta = 1 / (1 + w); the barrier row (mu0 = 10) is slack
    w = 1e3
    z, ok = solve(qp([0.0], 10.0, [1.0], clf=(0.0, 1.0, [1.0])), relaxed=True, weight=w)
    assert ok and z == pytest.approx([-w / (1 + w), 1 / (1 + w)], abs=1e-14)
    outcome = _solve_filter_qp(qp([0.0], 10.0, [1.0], clf=(0.0, 1.0, [1.0])), 1.0, True, w)
    assert outcome.status == "solved" and outcome.slack == pytest.approx(1 / (1 + w), abs=1e-14)


def test_infeasible_qp_is_left_to_clarabel():
    # u >= 2 and u <= 1: no active set passes; Clarabel decides infeasible, as before
    data = qp([0.0], -2.0, [1.0])
    box = (np.array([-np.inf]), np.array([1.0]))
    _, ok = solve(data, box=box)
    assert not ok
    assert _solve_filter_qp(data, 1.0, True, 1e3, box).status == "infeasible"
    # a hard CLF that conflicts with the barrier row: u >= 2 and u <= -1
    hard = qp([0.0], -2.0, [1.0], clf=(0.0, 1.0, [1.0]))
    _, ok = solve(hard, relaxed=False)
    assert not ok and _clarabel_filter_qp(hard, 1.0, False, 1e3).status == "infeasible"


def rows(data, relaxed, weight, box, rate):
    """The QP written out here with numpy: weights w, target r, A_eq z = b_eq, G z <= g."""
    m = len(data.u_ref)
    slack = data.V is not None and relaxed
    nz = m + slack
    pad = np.zeros(nz - m)
    w = np.concatenate([np.ones(m), [weight] * slack])
    r = np.concatenate([data.u_ref, pad])
    A_eq = np.array([np.concatenate([row, pad]) for row in data.E]).reshape(-1, nz)
    b_eq = -np.asarray(data.e0)
    G, g = [np.concatenate([-data.a, pad])], [data.mu0]
    if data.V is not None:
        G.append(np.concatenate([data.LgV, [-1.0] * slack]))
        g.append(-data.LfV - rate * data.V)
    if box is not None:
        for i, (lo, hi) in enumerate(zip(*box)):
            unit = np.eye(nz)[i]
            if np.isfinite(hi):
                G.append(unit), g.append(hi)
            if np.isfinite(lo):
                G.append(-unit), g.append(-lo)
    return w, r, A_eq, b_eq, np.array(G), np.array(g)


def kkt_residual(z, w, r, A_eq, b_eq, G, g):
    """(primal violation, stationarity residual, most negative multiplier), the multipliers by least squares."""
    scale = 1.0 + np.abs(z).max() + np.abs(r).max()
    primal = max(np.max(G @ z - g, initial=0.0), np.max(np.abs(A_eq @ z - b_eq), initial=0.0)) / scale
    active = np.abs(G @ z - g) <= 1e-7 * scale
    gradient = 2 * w * (z - r)
    M = np.vstack([A_eq, G[active]])
    if not len(M):
        return primal, np.abs(gradient).max() / scale, 0.0
    lam, *_ = np.linalg.lstsq(M.T, -gradient, rcond=None)
    stationarity = np.abs(gradient + M.T @ lam).max() / scale
    return primal, stationarity, float(np.min(lam[len(A_eq):], initial=0.0)) / scale


def random_qp(rng):
    m = int(rng.integers(1, 4))
    p = int(rng.integers(0, m))
    clf = rng.random() < 0.5
    data = qp(rng.normal(size=m), rng.normal(), rng.normal(size=m), rng.normal(size=(p, m)), rng.normal(size=p),
              (rng.random(), rng.normal(), rng.normal(size=m)) if clf else None)
    box = None
    if m < 3 and rng.random() < 0.5:  # (three inputs with a box: 2 s to build the enumeration's graph)
        low, high = -2 * rng.random(m), 2 * rng.random(m)
        low[rng.random(m) < 0.3] = -np.inf
        box = (low, high)
    return data, bool(rng.random() < 0.5), box


def test_random_qps_pass_kkt_and_agree_with_clarabel():
    rng = np.random.default_rng(15)
    solved = 0
    for _ in range(150):
        data, relaxed, box = random_qp(rng)
        z, ok = solve(data, relaxed=relaxed, box=box)
        reference = _clarabel_filter_qp(data, 1.0, relaxed, 1e3, box)
        if not ok:  # then the QP is infeasible: Clarabel must not find a solution either
            assert reference.status != "solved"
            continue
        solved += 1
        primal, stationarity, negative = kkt_residual(z, *rows(data, relaxed, 1e3, box, 1.0))
        assert primal < 1e-9 and stationarity < 1e-10 and negative > -1e-9  # KKT_TOL of the module
        assert reference.status == "solved"
        assert np.max(np.abs(z[:len(data.u_ref)] - reference.u)) < 1e-6
    assert solved > 80


def test_too_many_active_sets_go_to_clarabel():
    # five inputs with a two-sided box: more candidate sets than MAX_CANDIDATES; Clarabel solves it (u = (1, .., 1)
    # projects u_ref = 0 onto sum u >= 5 inside the box [-2, 2]^5)
    data = qp([0.0] * 5, -5.0, [1.0] * 5)
    box = (np.full(5, -2.0), np.full(5, 2.0))
    _, ok = solve(data, box=box)
    assert not ok
    outcome = _solve_filter_qp(data, 1.0, True, 1e3, box)
    assert outcome.status == "solved" and np.allclose(outcome.u, 1.0, atol=1e-7)
