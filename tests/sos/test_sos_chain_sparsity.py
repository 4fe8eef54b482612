"""Correlative sparsity on a quartic Lyapunov program for a chain: the clique blocks by hand, a sound certificate.

The open chain x_i' = -x_i - x_i^3 + (x_{i+1} - x_{i-1}) (x_0 = x_5 = 0), n = 4, is globally stable
(by hand: V = |x|^2 gives V' = -2|x|^2 - 2 sum x_i^4, the coupling sum telescoping to 0), so the
program below is feasible (V = |x|^2 is a feasible point). V = sum_i (SOS over the monomials of
degree 1..2 in {x_i, x_{i+1}}).

By hand: V - eps|x|^2 has monomials in {x_i, x_{i+1}} only, so its variables graph is the path
x1 - x2 - x3 - x4 and its cliques are the pairs: one block per pair, the five monomials
{x_i, x_{i+1}, x_i^2, x_i x_{i+1}, x_{i+1}^2} (no sign symmetry: V has cubic terms such as x_i^2 x_{i+1}).
-V' = -sum_j dV/dx_j x_j': dV/dx_j lives on {x_{j-1}, x_j, x_{j+1}} and so does x_j', so -V' couples
neighbours and next neighbours (x1^3 x3 from x1^3 x2 in V); the variables graph is the band
{x1,x2,x3} u {x2,x3,x4} (chordal), cliques the two triples. -V' - eps|x|^2 contains every x_i^2 and
x_i^6, so its Newton polytope is {a >= 0, 2 <= |a| <= 6} and its Newton basis is every monomial of
degree 1..3 in 4 variables: 4 + 10 + 20 = 34. Correlatively split: the 19 = 3 + 6 + 10 monomials of
degree 1..3 on each triple; the 5 with both x1 and x4 are in no clique and must be dropped (their
squares are not in the support, so their Gram diagonal is forced to 0, and the Gram margin would make
the program infeasible).
"""

import itertools

import numpy as np

from certify.sos import Polynomial, SOSProgram, verify

N = 4
EPS = 1e-3


def _monomials_on(variables, low, high):
    """Exponent tuples (length N) of every monomial of degree low..high in the given variable indices."""
    out = set()
    for degree in range(low, high + 1):
        for combo in itertools.combinations_with_replacement(variables, degree):
            e = [0] * N
            for v in combo:
                e[v] += 1
            out.add(tuple(e))
    return out


def _chain_program():
    names = tuple(f"x{i + 1}" for i in range(N))
    x = Polynomial.variables_of(names)
    zero = Polynomial.zero(names)
    norm2 = sum((v * v for v in x), zero)
    flow = [-1.0 * x[i] - x[i] ** 3 + ((x[i + 1] if i + 1 < N else zero) - (x[i - 1] if i > 0 else zero))
            for i in range(N)]
    prog = SOSProgram(names, margin=1e-6)
    V = zero
    pair_bases = [np.array(sorted(_monomials_on((i, i + 1), 1, 2)), dtype=np.int64) for i in range(N - 1)]
    for k, basis in enumerate(pair_bases):
        V = V + prog.sos_poly(basis, name=f"V{k}")[0]
    union = np.unique(np.vstack(pair_bases), axis=0)
    positive = prog.add_sos(V - EPS * norm2, basis=union, name="V_positive", sparsity="correlative")
    v_dot = sum((V.diff(v) * f for v, f in zip(names, flow)), zero)
    decrease = prog.add_sos(-v_dot - EPS * norm2, name="V_decrease", sparsity="correlative")
    trace = sum((V.diff(v).diff(v) for v in names), zero).subs({v: 0.0 for v in names})
    prog.add_equal(trace, Polynomial.constant(2.0 * N, names))
    return prog, positive, decrease


def _block_sets(handle):
    return sorted((frozenset(tuple(int(a) for a in m) for m in b.basis) for b in handle.blocks), key=sorted)


def test_chain_cliques_are_the_hand_computed_blocks():
    _, positive, decrease = _chain_program()
    pairs = sorted((frozenset(_monomials_on((i, i + 1), 1, 2)) for i in range(N - 1)), key=sorted)
    assert _block_sets(positive) == pairs
    assert [b.size for b in positive.blocks] == [5, 5, 5] and positive.dense_sizes == (11,)  # 4 + 4 + 3 before
    triples = sorted((frozenset(_monomials_on((0, 1, 2), 1, 3)), frozenset(_monomials_on((1, 2, 3), 1, 3))), key=sorted)
    assert _block_sets(decrease) == triples
    assert decrease.dense_sizes == (34,) and [b.size for b in decrease.blocks] == [19, 19]


def test_chain_with_correlative_sparsity_has_a_sound_certificate():
    prog, _, _ = _chain_program()
    result = prog.solve(time_limit=120)
    assert result.status == "feasible", result.message
    data = result.certificate_data()
    assert verify(data, level="sound").passed
    # tamper: one Gram entry of the first V_decrease block raised by 0.5. The sound check absorbs the identity
    # residual into that absorbing block and needs lambda_min above the residual bound (0.5 here), which fails
    tampered = {**data, "grams": [dict(g) for g in data["grams"]]}
    target = next(g for g in tampered["grams"] if g["name"].startswith("V_decrease"))
    gram = np.array(target["gram"], dtype=float)
    gram.flat[0] += 0.5
    target["gram"] = gram.tolist()
    report = verify(tampered, level="sound")
    assert not report.passed and any("V_decrease" in str(f) for f in report.failures)
