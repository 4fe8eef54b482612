"""Re-prove ``gamma.cascade``: the designed cascade's full-state bound for every gamma > 0, from the file alone.

The claim (certify.gamma.cascade_bound, module docstring) rests on five facts, each re-derived here from the
problem text (``derived``), never from the stored prose:

1. the structure: the method is certify's designed policy (its identity eta' = A_des eta and its LMI are
   re-proved by certify.certificate.designed_policy), kappa is the constant mu_e = 0, r = 2, h depends on
   the one state ``angle`` whose derivative is the state ``rate`` with no input, the internal coordinates are
   the other states, and xi = (h, h'(angle) rate);
2. the box: A_gamma (H, gamma_1 H) = (0, -gamma_1 gamma_2 H) over symbolic gamma_1, gamma_2 > 0, H > 0 (the
   box 0 <= phi <= (H, gamma_1 H) is forward invariant for every gamma);
3. the arc: h > H at one end and h < 0 at the other (interval enclosures);
4. on the arc: (dh/dangle)^2 >= delta^2 and det(M)^2 >= delta_J, with M the barrier row and the designed
   equality rows in u rebuilt from the problem, by walking the stored subdivision proofs;
5. the numbers the claim uses: rate_bound = H / delta exactly, gamma_min none (every gamma), the region's kind,
   and x0's membership recomputed (exact rationals and enclosures).
"""

from __future__ import annotations

from typing import Any

import sympy

from certify.analysis.interval_cover import walk
from certify.certificate.check_report import CheckReport
from certify.errors import CertifyError


def check_designed_cascade(data: dict[str, Any], derived, report: CheckReport) -> None:
    """Steps 1-5 of the module docstring (nothing when the gamma section has no cascade bound)."""
    gamma = data.get("gamma") or {}
    section = gamma.get("cascade")
    if not section:
        return
    if derived is None:
        report.add("gamma.cascade: the problem is re-derived from the file", False, "no problem text to re-derive")
        return
    from certify.gamma.cascade_bound import angle_structure, check_ends, input_matrix, invariant_box_gap, x0_in_box

    nf = derived.nf
    kappa = data.get("kappa") or {}
    ok = (data.get("method") == "lmi-designed-policy" and kappa.get("kind") == "constant"
          and float(data.get("mu_e") or 0.0) == 0.0 and float(kappa.get("mu_e", 0.0)) == 0.0
          and nf.relative_degree == 2 and section.get("method") == "designed-cascade")
    try:
        theta, rate, slope = angle_structure(nf)
        structure = ok and str(theta) == section["angle"] and str(rate) == section["rate"]
        detail = f"h = h({theta}), {theta}' = {rate}, eta = the other states"
    except CertifyError as error:
        theta, rate, slope, structure, detail = None, None, None, False, str(error)
    report.add("gamma.cascade: designed policy, mu = mu_e = 0, r = 2, h of one angle whose rate is a state",
               structure, detail)
    if not structure:
        return
    H = sympy.Rational(section["H"])
    gap = invariant_box_gap(H)
    g1, g2 = sympy.symbols("gamma_1 gamma_2", positive=True)
    report.add("gamma.cascade: A_gamma (H, gamma_1 H) = (0, -gamma_1 gamma_2 H) <= 0 for every gamma > 0 (box invariant)",
               bool(H > 0 and gap[0] == 0 and sympy.simplify(gap[1] + g1 * g2 * H) == 0), f"H = {H}")
    arc = tuple(sympy.Rational(v) for v in section["arc"])
    try:
        check_ends(nf.problem.h, theta, H, arc)
        ends = arc[0] < arc[1]
    except CertifyError:
        ends = False
    report.add("gamma.cascade: h > H at one end of the arc and h < 0 at the other (interval enclosures)", ends,
               f"arc {section['arc']}")
    _check_cover(section["slope"], slope**2 - sympy.Rational(section["slope"]["delta"])**2, slope, theta, arc,
                 "(dh/dangle)^2 >= delta^2", report)
    det2 = sympy.simplify(input_matrix(nf).det() ** 2)
    _check_cover(section["joint"], det2 - sympy.Rational(section["joint"]["delta"]), det2, theta, arc,
                 "det(M)^2 >= delta_J (barrier and equality rows independent)", report)
    delta = sympy.Rational(section["slope"]["delta"])
    report.add("gamma.cascade: rate_bound = H / delta exactly", section["rate_bound"] == str(H / delta),
               f"{section['rate_bound']}")
    region = gamma.get("region") or {}
    report.add("gamma.cascade: no gamma_min (every gamma > 0), no composite, the region is the cascade box",
               gamma.get("gamma_min") is None and gamma.get("composite") is None and gamma.get("gamma_matters") is False
               and region.get("kind") == "cascade-box", f"region {region.get('kind')}")
    x0 = derived.problem.x0
    inside = None if x0 is None else x0_in_box(nf, section, x0)
    report.add("gamma.cascade: x0_in_region recomputed (the region for every gamma: L_f h(x0) = 0, 0 <= h(x0) <= H)",
               gamma.get("x0_in_region") == inside, f"recomputed {inside}, stored {gamma.get('x0_in_region')}")


def _check_cover(entry, claim: sympy.Expr, expression: sympy.Expr, theta, arc, label: str,
                 report: CheckReport) -> None:
    """One stored subdivision proof, walked again on the claim rebuilt from the problem."""
    stored = entry.consume("expression")
    same = sympy.simplify(sympy.sympify(0) + expression - _parse(stored, theta)) == 0
    delta = sympy.Rational(entry["delta"])
    passed, leaves, failed = walk(entry["proof"], claim, [], [theta], [arc]) if same and delta > 0 else (False, 0, "")
    report.add(f"gamma.cascade: {label} on the arc (interval subdivision walked again)", bool(same and passed),
               f"{leaves} leaves" + (f"; {failed}" if failed else "") + ("" if same else "; stored expression differs"))


def _parse(text: str, theta) -> sympy.Expr:
    from certify.model.expressions import parse_expression

    return parse_expression(text, {str(theta): theta}, key="gamma.cascade.expression")
