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
        SOSProgram(names).add_sos(p, sparsity="correlative")
