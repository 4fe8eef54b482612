"""The gamma bisection re-solves one composite program as a certify.sos ProgramFamily (issue 17 item 4).

Facts from outside the code (tests/gamma/test_gamma.py, docs/gamma.md): on linear-complex-pair the composite
S-procedure certifies gamma = 5 and fails at gamma = 2.5. Attaching the family must not change that, and
its history must hold every solve the steps made.
"""

import numpy as np
import pytest

from certify.analysis.normal_form import normal_form
from certify.gamma.closed_loop import closed_loop
from certify.gamma.composite import build_program, solve_at
from certify.gamma.search import _Steps, _zd_decay
from certify.gamma.settings import CERTIFIED, NOT_CERTIFIED
from certify.model.problem import load_problem
from certify.sos import ProgramFamily
from certify.synthesis.verdict import certify_problem


@pytest.fixture(scope="module")
def complex_pair():
    problem = load_problem("problems/linear-complex-pair.toml")
    nf = normal_form(problem)
    certificate = certify_problem(problem, nf=nf)
    return problem, nf, certificate, closed_loop(nf, certificate)


def test_bisection_steps_are_one_program_family(complex_pair):
    problem, nf, certificate, loop = complex_pair
    x0 = np.array(problem.x0, dtype=float)
    decay = _zd_decay(certificate, loop)
    cp = build_program(loop, x0=True, global_=False)
    runner = _Steps(nf, loop, cp, decay=decay, check=False, say=lambda message: None)
    steps = [runner.solve(gamma, x0) for gamma in (5.0, 2.5)]
    assert [s.outcome for s in steps] == [CERTIFIED, NOT_CERTIFIED]
    family = cp.prog.family
    assert family is not None and ProgramFamily.of(cp.prog) is family
    assert len(family.history) == sum(s.solves for s in steps)  # every solve of the steps, retries included
    assert family.history[-1].status != "feasible"
    # the same steps on a program no family is attached to: the same outcomes
    plain = build_program(loop, x0=True, global_=False)
    assert [solve_at(plain, g, zd_decay=decay, x0=x0, check=False).outcome for g in (5.0, 2.5)] == [CERTIFIED, NOT_CERTIFIED]
    assert plain.prog.family is None
