"""Re-prove the ``input_bounds`` section (filter feasibility under input bounds) from the file alone.

The section says that under the admissible set U (the box, and the rows A u <= b of a polytope) the CBF
condition mu(x, u) >= 0 is satisfiable on the cascade's safe set S_phi = {phi_1, .., phi_r >= 0} within the
domain box (linear systems: multipliers y_i >= 0 of the affine phi_i with an exact lower bound L(y) >= 0;
other systems: an interval subdivision) or is not, at a witness state. Everything is recomputed from the problem text the file
carries, exactly (sympy rationals), with code that does not call the synthesis module:

* the box, the polytope, the domain box and the gamma profile equal the problem's;
* sigma_U(c) = max over U of c'u (certify/model/polytope.py) is used only with its proof re-checked here:
  a point of U (every row exactly) with c'u* = sigma and multipliers z >= 0 of U's rows with A'z = c and
  b'z = sigma (so no u in U does better); sigma = oo only when no such z exists (U open along c);
* certified: the system is linear; a(x), b and the bound are rebuilt from the normal form's mu, with
  beta = sigma_U(b) reached at the stored ``input_point`` (a point of U); for the stored y >= 0 (one per
  phi_i), L(y) = min over the domain box of
  mu_max(x) - sum_i y_i phi_i(x) is evaluated coordinate by coordinate and equals the stored lower
  bound, which is >= 0;
* refuted: the witness is a rational state with phi_1 = h, .., phi_r >= 0, inside the domain box and its
  constraints, and a(witness) + sigma_U(b(witness)) (re-proved as above: no u in U does better) is at most
  the stored mu_max_at_witness < 0; an open side of U that mu could use makes it no witness.

* certified by an interval cover (nonlinear systems, on S_phi = {phi_1, .., phi_r >= 0} within the
  domain box): mu_max is rebuilt as a(x) + Max over the vertices v of U of b(x)'v from the normal form's mu
  (each v re-checked to lie in U, so the Max is a lower bound of mu_max whatever the enumeration did),
  and every leaf of the stored subdivision is re-evaluated by interval arithmetic
  (certify.analysis.interval_cover.walk): outside S_phi, or mu_max >= 0 on the whole cell.

A problem with input bounds must carry the section, and a file without them must not.
"""

from __future__ import annotations

from typing import Any

import sympy

from certify.certificate.bounded_full_state import check_bounded_full_state
from certify.certificate.bounded_minphase import check_bounded_zero_dynamics
from certify.certificate.check_report import CheckReport
from certify.certificate.input_support import proved_support
from certify.model import polytope as poly
from certify.model.input_bounds import input_rows, polytope_json


def _exact(text: str) -> sympy.Expr:
    """An exact number written by sympy.sstr (a rational, an integer, oo); never eval'd code."""
    value = sympy.Rational(text) if text not in ("oo", "-oo") else (sympy.oo if text == "oo" else -sympy.oo)
    return value


def _box_strings(box) -> dict[str, list[str]]:
    return {str(s): [sympy.sstr(low), sympy.sstr(high)] for s, (low, high) in box.items()}


def check_input_bounds(data: dict[str, Any], derived, report: CheckReport) -> None:
    """The ``input_bounds`` section against the problem re-derived from the file (``derived``, or None)."""
    section = data.get("input_bounds")
    if derived is None:
        if section is not None:
            report.add("input bounds: the problem is re-derived", False, "the problem text could not be re-derived")
        return
    problem, nf = derived.problem, derived.nf
    if not problem.has_input_bounds:
        report.add("input bounds: none in the problem, none claimed", section is None,
                   "the file has an input_bounds section but its problem has no [inputs] bounds")
        return
    if section is None:
        report.add("input bounds: the feasibility section is present", False,
                   "the problem has [inputs] bounds but the file says nothing about filter feasibility")
        return
    same = (section.consume("box") == _box_strings(problem.input_bounds)
            and section.consume("polytope") == (polytope_json(problem.input_polytope, problem.inputs)
                                                if problem.input_polytope else None)
            and section.consume("domain") == _box_strings(problem.bounds)
            and section.consume("gamma") == [sympy.sstr(g) for g in nf.cascade.gamma])
    report.add("input bounds: box, polytope, domain and gamma are the problem's", same,
               f"box {section.get('box')}, domain {section.get('domain')}, gamma {section.get('gamma')}")
    check_bounded_zero_dynamics(section, data, derived, report)
    check_bounded_full_state(section, data, derived, report)
    verdict = section.get("verdict")
    report.add("input bounds: the set is the cascade's S_phi", section.get("set") == "cascade",
               f"set {section.get('set')!r}")
    if verdict == "certified" and section.get("method") == "interval-cover":
        _check_cover(section, derived, report)
    elif verdict == "certified":
        _check_multiplier(section, derived, report)
    elif verdict == "refuted":
        _check_witness(section, derived, report)
    else:
        report.add("input bounds: inconclusive claims nothing", verdict == "inconclusive" and section.get(
            "method") == "witness-search", f"verdict {verdict!r}, method {section.get('method')!r}")


def _check_multiplier(section: dict[str, Any], derived, report: CheckReport) -> None:
    """L(y) >= 0 for the stored multipliers y >= 0 of phi_1 .. phi_r, recomputed exactly (linear systems only).

    mu_max(x) - sum_i y_i phi_i(x) is affine in x and at most mu_max(x) on S_phi; its minimum over the
    domain box, taken coordinate by coordinate, is L(y). Domain constraints only shrink the set."""
    problem, nf = derived.problem, derived.nf
    states, inputs = problem.states, problem.inputs
    stored_y = section.get("multipliers")
    ok_method = (section.get("method") == "linear-lagrangian" and problem.is_linear
                 and isinstance(stored_y, list) and len(stored_y) == len(nf.phi))
    y = [_exact(v) for v in stored_y] if ok_method else []
    stored = _exact(section["lower_bound"])
    a = sympy.expand(nf.mu.subs({u: 0 for u in inputs}))
    rows, b = input_rows(problem), [sympy.diff(nf.mu, u) for u in inputs]
    beta, proof = proved_support(rows, b)
    stored_point = section.get("input_point")
    point = [_exact(v) for v in stored_point] if isinstance(stored_point, list) else None
    reached = (point is None and beta == sympy.oo) or (
        point is not None and len(point) == len(inputs) and poly.contains(rows, point)
        and sum((b_i * v for b_i, v in zip(b, point)), sympy.Integer(0)) == beta)
    ok_method = ok_method and proof is None and bool(reached)
    # mu_max(x) - sum_i y_i phi_i(x), affine in x
    remainder = sympy.expand(a + beta - sum((y_i * phi for y_i, phi in zip(y, nf.phi)), sympy.Integer(0)))
    bound = remainder.subs({x: 0 for x in states})
    for x in states:
        low, high = problem.bounds.get(x, (-sympy.oo, sympy.oo))
        slope = remainder.coeff(x)
        bound += 0 if slope == 0 else min(slope * low, slope * high)
    ok = ok_method and all(y_i >= 0 for y_i in y) and bound == stored and stored >= 0
    report.add("input bounds: mu_max >= L(y) >= 0 on S_phi within the domain (exact)", bool(ok),
               f"y = {stored_y}, L(y) = {bound} (stored {stored}), beta = max over U of b'u = {beta} at "
               f"{stored_point}")


def _check_cover(section: dict[str, Any], derived, report: CheckReport) -> None:
    """Every leaf of the interval subdivision re-proved: outside S_phi, or mu_max >= 0 on the cell."""
    from certify.analysis.interval_cover import walk

    problem, nf = derived.problem, derived.nf
    b = [sympy.diff(nf.mu, u) for u in problem.inputs]
    rows = input_rows(problem)
    points = [v for v in poly.basic_points(rows, len(b)) if poly.contains(rows, v)]  # points of U: a lower bound
    terms = [sympy.expand(sum((b_i * v_i for b_i, v_i in zip(b, v)), sympy.Integer(0))) for v in points]
    mu_max = nf.mu.subs({u: 0 for u in problem.inputs}) + (sympy.Max(*terms) if len(terms) > 1 else terms[0])
    inequalities = [*nf.phi, *problem.constraints]
    used = [x for x in problem.states if any(x in e.free_symbols for e in (mu_max, *inequalities))]
    box = [problem.bounds.get(x, (-sympy.oo, sympy.oo)) for x in used]
    ok = section.consume("variables") == [str(x) for x in used] and all(lo.is_finite and hi.is_finite
                                                                        for lo, hi in box)
    passed, leaves, failure = walk(section.consume("proof"), mu_max, inequalities, used, box) if ok else \
        (False, 0, "the variables or their bounds are not the problem's")
    ok = ok and passed and section.consume("leaves") == leaves
    report.add("input bounds: mu_max >= 0 on S_phi within the domain, every cell of the interval subdivision "
               "re-proved (outward-rounded interval arithmetic)", bool(ok), failure or f"{leaves} cells")


def _check_witness(section: dict[str, Any], derived, report: CheckReport) -> None:
    """The witness is in S_phi within the domain and no vertex of U gives mu >= its stored (negative) value."""
    problem, nf = derived.problem, derived.nf
    witness = [_exact(v) for v in section["witness"]]
    claimed = _exact(section["mu_max_at_witness"])
    ok = section.get("method") == "witness-state" and len(witness) == problem.n and claimed < 0
    point = dict(zip(problem.states, witness))
    for x in problem.states:
        low, high = problem.bounds.get(x, (-sympy.oo, sympy.oo))
        ok = ok and bool(low <= point[x] <= high)
    for g in (problem.h, *problem.constraints, *nf.phi):
        ok = ok and sympy.sympify(g.subs(point)).is_nonnegative is True
    mu = nf.mu.subs(point)
    b = [sympy.simplify(sympy.diff(mu, u)) for u in problem.inputs]
    top, failed = proved_support(input_rows(problem), b)
    value = sympy.simplify(mu.subs({u: 0 for u in problem.inputs}) + top)
    ok = ok and failed is None and top != sympy.oo and (value - claimed).is_nonpositive is True
    report.add("input bounds: no admissible u meets the CBF condition at the witness (exact)", bool(ok),
               f"witness {section['witness']}, max over U of mu = {value} (stored {claimed}){failed or ''}")
