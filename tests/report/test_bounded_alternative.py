"""Under input bounds the verdict line offers the min-phase law only at the gammas the bounded claim proves.

linear-siso-bounded at u_max = 1.5: the bounded-full-state claim holds at the grid gammas 0.125 and 0.25
(below the hand threshold 0.294, tests/gamma/test_bounded_full_state.py); without that claim nothing is offered.
"""

import copy

from certify.model.claims import derive_claims
from certify.model.problem import load_problem
from certify.pipeline.run import run_problem
from certify.report.verdict_line import certified_alternative
from helpers import PROBLEMS


def test_the_alternative_is_the_bounded_claim():
    data = run_problem(load_problem(PROBLEMS / "linear-siso-bounded.toml"), validation=False).certificate.to_json()
    text = certified_alternative(data)
    assert "from 0.125 to 0.25" in text and "u in U" in text
    without = copy.deepcopy(data)
    without["input_bounds"]["full_state"] = {"status": "not-attempted", "reason": "test"}
    without["claims"] = derive_claims(without)
    assert certified_alternative(without).startswith("no certified alternative under the input bounds")
