"""Re-check of a closed-loop certificate under certify's designed equalities (method lmi-designed-policy).

The certificate says: whatever u satisfies the stored equalities E_i(x, u) = 0, the internal
state obeys eta' = A_des eta exactly (certify.synthesis.mimo_policy). From the file alone:

1. A_des is rebuilt exactly: the stored A (its unactuated rows) with the actuated rows -K, K the
   stored rationals; the stored float A must be it;
2. for each actuated row i: eta_i' - (A_des eta)_i - E_i / D_i simplifies to 0 exactly (eta_i' is the
   problem's L_f eta_i + L_g eta_i u, re-derived from the problem text) and D_i > 0 by its form;
3. every other row of eta' is free of u and equals (A_des eta)_i identically;
4. the stored ``joint`` (where the barrier row and the equality rows are dependent) is re-derived,
   the policy's label is the one these parts give, and the design re-run on the problem gives the
   same equalities (so the deployed filter is the one certified);
5. the Lyapunov LMI for A_des: the exact rational check of the fixed-input proof
   (certify.certificate.proofs.check_fixed_input).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import sympy

from certify.certificate import proofs
from certify.certificate.check_report import CheckReport
from certify.model.expressions import parse_expression


def designed_linear(data: dict[str, Any], derived) -> tuple:
    """(A_des, 0, 0) of the design re-run on the problem, or Nones when it does not apply."""
    from certify.synthesis.mimo_policy import design_policy

    design = design_policy(derived.nf)
    if isinstance(design, str):
        return None, None, None
    n = len(derived.nf.eta)
    return np.array(design.A, dtype=float), np.zeros(n), np.zeros(n)


def check_designed_proof(data: dict[str, Any], report: CheckReport) -> None:
    """Step 5 of the module docstring (the LMI of A_des, eta_e = 0 its equilibrium)."""
    proofs.check_fixed_input(data, report)
    data["proof"].consume("design")


def check_design(data: dict[str, Any], derived, report: CheckReport) -> None:
    """Steps 1-4 of the module docstring."""
    from certify.synthesis.mimo_policy import DesignedPolicy, design_policy, positive_by_form

    if data.get("method") != "lmi-designed-policy":
        return
    nf = derived.nf
    zd = data["zero_dynamics"]
    design = zd["design"]
    names = {str(s): s for s in (*nf.states, *nf.inputs)} | dict(nf.problem.parameters)
    rows = [int(i) for i in design["actuated_rows"]]
    K = sympy.Matrix([[sympy.Rational(str(k)) for k in row] for row in design["K"]])
    stored_A = np.array(zd["A"], dtype=float)
    n = len(nf.eta)
    A = sympy.Matrix(n, n, lambda i, j: sympy.Rational(float(stored_A[i, j])))
    for j, i in enumerate(rows):
        A[i, :] = -K[j, :]
    report.add("design: A_des = A0 - F K exactly (actuated rows -K)", np.allclose(np.array(A, dtype=float), stored_A,
               rtol=1e-12, atol=1e-12) and K.shape == (len(rows), n), f"rows {rows}, K = {sympy.sstr(K.tolist())}")
    equalities = [parse_expression(t, names, key="zero_dynamics.design.equalities") for t in design["equalities"]]
    denominators = [parse_expression(t, names, key="zero_dynamics.design.denominators") for t in design["denominators"]]
    target = A * sympy.Matrix(list(nf.eta))
    identities = len(equalities) == len(rows) == len(denominators)
    for i, E, D in zip(rows, equalities, denominators):
        gap = sympy.together(nf.internal_x[i] - target[i] - E / D)
        identities = identities and sympy.simplify(sympy.expand(sympy.fraction(gap)[0])) == 0
    report.add("design: eta_i' - (A_des eta)_i = E_i / D_i exactly on every actuated row", bool(identities),
               f"{len(rows)} row(s)")
    report.add("design: every D_i > 0 by its form (constant > 0 plus positive even powers)",
               all(positive_by_form(D) for D in denominators), ", ".join(map(sympy.sstr, denominators)))
    others = [i for i in range(n) if i not in rows]
    free = all(all(sympy.simplify(sympy.diff(nf.internal_x[i], u)) == 0 for u in nf.inputs) and
               sympy.simplify(sympy.expand(nf.internal_x[i] - target[i])) == 0 for i in others)
    report.add("design: the unactuated rows of eta' are (A_des eta)_i identically, free of u", free, f"rows {others}")
    rebuilt = design_policy(nf)
    same = (not isinstance(rebuilt, str) and [sympy.sstr(e) for e in rebuilt.equalities] == list(design["equalities"])
            and sympy.sstr(rebuilt.joint) == design["joint"] and rebuilt.K == K)
    report.add("design: the design re-run on the problem gives these equalities, K and joint", bool(same),
               rebuilt if isinstance(rebuilt, str) else "")
    joint = parse_expression(design["joint"], names, key="zero_dynamics.design.joint")
    label = DesignedPolicy(tuple(rows), A, K, tuple(equalities), tuple(denominators), joint).label
    report.add("design: the policy's label is the one of these equalities", zd["policy"] == label, "")
