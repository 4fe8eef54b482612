"""Term sparsity: chordal extension cliques, block sizes before / after, same bound as dense on a chain."""

import numpy as np
import pytest

from certify.errors import CertifyError
from certify.sos import Polynomial, SOSProgram, verify
from certify.sos.sparsity import chordal_cliques


def _sets(cliques):
    return sorted(tuple(int(v) for v in c) for c in cliques)


def test_chordal_cliques_of_small_graphs():
    # path 0-1-2-3: already chordal, its cliques are the edges
    assert _sets(chordal_cliques(4, np.array([0, 1, 2]), np.array([1, 2, 3]))) == [(0, 1), (1, 2), (2, 3)]
    # 4-cycle: one chord is filled in, two triangles
    cl = _sets(chordal_cliques(4, np.array([0, 1, 2, 3]), np.array([1, 2, 3, 0])))
    assert len(cl) == 2 and all(len(c) == 3 for c in cl)
    assert set(cl[0]) & set(cl[1]) and len(set(cl[0]) | set(cl[1])) == 4
    # complete graph: one clique; isolated vertices: singletons
    i, j = np.triu_indices(5, 1)
    assert _sets(chordal_cliques(5, i, j)) == [(0, 1, 2, 3, 4)]
    assert _sets(chordal_cliques(3, np.zeros(0, int), np.zeros(0, int))) == [(0,), (1,), (2,)]


def chain(n):
    names = tuple(f"x{i}" for i in range(n))
    xs = Polynomial.variables_of(names)
    p = Polynomial.constant(1.0, names)
    for i in range(n):
        p = p + xs[i] ** 4 + 0.5 * xs[i] ** 2
        if i + 1 < n:
            p = p + (xs[i] - xs[i + 1]) ** 4 - 2.0 * xs[i] * xs[i + 1] + xs[i] ** 2 * xs[i + 1]
    return names, p


def test_term_sparsity_splits_a_chain_and_keeps_its_bound():
    names, p = chain(6)
    out = {}
    for mode in ("none", "term"):
        prog = SOSProgram(names, verification="numerical")
        g = prog.scalar("g")
        h = prog.add_sos(p - g, sparsity=mode)
        prog.maximize(g)
        r = prog.solve(time_limit=60, solver="clarabel")
        assert r.status == "feasible", (mode, r.message)
        assert verify(r.certificate_data(), level="numerical").passed
        out[mode] = (r.objective, h)
    dense, sparse = out["none"][1], out["term"][1]
    assert dense.dense_sizes == () and [b.size for b in dense.blocks] == [28]
    assert sparse.dense_sizes == (28,) and max(b.size for b in sparse.blocks) <= 8 < 28
    # every basis monomial is in some clique; a restriction, so its bound is not above the dense one
    assert {tuple(m) for b in sparse.blocks for m in b.basis} == {tuple(m) for m in dense.blocks[0].basis}
    assert out["term"][0] <= out["none"][0] + 1e-7
    assert out["term"][0] == pytest.approx(out["none"][0], rel=1e-6)  # and here it is the same bound


def test_sparsity_option_is_checked():
    names, p = chain(2)
    with pytest.raises(CertifyError, match="sparsity"):
        SOSProgram(names).add_sos(p, sparsity="chordal")


def test_correlative_sparsity_splits_a_chain_and_keeps_its_bound():
    # p = sum_i (x_i^2 - 1)^2 + sum_i (x_i - x_{i+1})^2 couples only neighbours: the variables graph is a
    # path, its cliques the pairs {x_i, x_{i+1}}. p is a sum of clique-local squares and p(1, ..., 1) = 0,
    # so the best lower bound is 0, dense and sparse alike (by hand).
    from certify.sos.sparsity import variable_cliques

    n = 7
    names = tuple(f"x{i}" for i in range(n))
    xs = Polynomial.variables_of(names)
    p = sum(((v * v - 1) ** 2 for v in xs), Polynomial.constant(0, names))
    p = p + sum(((xs[i] - xs[i + 1]) ** 2 for i in range(n - 1)), Polynomial.constant(0, names))
    assert sorted(tuple(c.tolist()) for c in variable_cliques(p.exponents)) == [(i, i + 1) for i in range(n - 1)]
    bounds, sizes = {}, {}
    for sparsity in ("none", "correlative"):
        prog = SOSProgram(names)
        g = prog.scalar("g")
        handle = prog.add_sos(p - g, sparsity=sparsity)
        prog.maximize(g)
        r = prog.solve(time_limit=30)
        assert r.status in ("feasible", "unknown"), r.message
        bounds[sparsity] = r.objective
        sizes[sparsity] = (handle.dense_sizes, [b.size for b in handle.blocks])
    assert bounds["none"] == pytest.approx(0.0, abs=1e-6) and bounds["correlative"] == pytest.approx(0.0, abs=1e-6)
    dense_largest = max(sizes["none"][1])
    sparse_largest = max(sizes["correlative"][1])
    assert sparse_largest <= 6 < dense_largest  # a pair's basis {1, x_i, x_j, x_i^2, x_i x_j, x_j^2}, within a sign class


def test_correlative_sparsity_of_a_fully_coupled_polynomial_is_dense():
    names = ("x", "y", "z")
    x, y, z = Polynomial.variables_of(names)
    p = (x * x + y * y + z * z) ** 2 + 1  # x^2 y^2, y^2 z^2, x^2 z^2: every pair coupled, one clique
    prog = SOSProgram(names)
    handle = prog.add_sos(p, sparsity="correlative")
    assert [b.size for b in handle.blocks] == list(handle.dense_sizes)
