"""The post-processing projection is done densely or sparsely by its cost; both give the same numbers.

The dense normal equations A_J A_J' of an identity system cost rows^2 x columns flops: the dense 84 x 84
program's 455 x 3571 system took seconds that way and milliseconds sparsely (issue 17). Whichever path
runs, the projected z must be the same and satisfy the identities.
"""

import numpy as np
import pytest

import certify.sos.result as result_module
from certify.sos import Polynomial, SOSProgram
from certify.sos.basis import monomials


def test_large_identity_systems_take_the_sparse_path():
    assert result_module._dense_projection((40, 300))
    assert not result_module._dense_projection((455, 3571))  # the dense 84 x 84 program


def _bound_program():
    names = ("x", "y", "z")
    xs = Polynomial.variables_of(names)
    base = Polynomial.constant(1.0, names) + sum((v * v for v in xs), Polynomial.zero(names))
    mons = monomials(3, 5)
    pert = Polynomial.from_terms(mons, np.random.default_rng(3).normal(scale=0.3, size=mons.shape[0]), names)
    prog = SOSProgram(names, verification="numerical")
    g = prog.scalar("g")
    prog.add_sos(base**3 + pert - g)
    prog.maximize(g)
    return prog


def test_dense_and_sparse_projection_agree(monkeypatch):
    prog = _bound_program()
    r = prog.solve(solver="scs")
    assert r.status == "feasible"
    comp, theta = prog._compiled, prog._theta()
    rng = np.random.default_rng(0)
    z = r._z[: prog.kinds.size] + 1e-6 * rng.normal(size=prog.kinds.size)  # off the identities
    dense = result_module._postprocess(prog, comp, z, theta)
    a, b = result_module._identity_system(prog, comp, theta)
    assert isinstance(a, np.ndarray)  # this program is small: dense path
    monkeypatch.setattr(result_module, "_DENSE_PROJECTION", 0)
    sparse = result_module._postprocess(prog, comp, z, theta)
    a_sparse, _ = result_module._identity_system(prog, comp, theta)
    assert not isinstance(a_sparse, np.ndarray)
    assert np.abs(a @ dense + b).max() <= 1e-12 and np.abs(a @ sparse + b).max() <= 1e-12
    assert np.abs(dense - sparse).max() <= 1e-10


@pytest.mark.parametrize("threshold", [0, result_module._DENSE_PROJECTION])
def test_solve_result_is_the_same_on_either_path(monkeypatch, threshold):
    monkeypatch.setattr(result_module, "_DENSE_PROJECTION", threshold)
    r = _bound_program().solve(solver="clarabel")
    reference = _bound_program().solve(solver="cvxopt")
    assert r.status == reference.status == "feasible"
    assert abs(r.objective - reference.objective) <= 1e-6 * max(1.0, abs(reference.objective))
