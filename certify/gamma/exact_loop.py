"""The closed loop's pieces, half-spaces and box from exact numbers only (``ClosedLoop.exact_flows``, issue 14).

The float loop of certify.gamma.closed_loop evaluates kappa's numbers (mu_e, K, eta_e) as floats; certify
check's exact flow link needs the same loop with every number exact, so that the composite identities can be
proved for the true closed loop. The shift is the exact equilibrium (certify.gamma.exact_point) where there is
one; else the stored eta_e and mu_e read as the exact rationals their floats are, used only when z = 0 is then
an exact rest point of the loop for every s (a multi-input loop, whose second input comes from the policy, has
no exact equilibrium search of its own; its eta_e = 0, mu_e = 0 is one). kappa's data are read exactly:

* constant: mu = mu_e;
* saturated-linear: kappa = max(0, mu_e - K e) with K's floats read exactly: the pieces mu = mu_e - K e on
  {mu_e - K e >= 0} and mu = 0 on {K e - mu_e >= 0};
* saturated-polynomial: kappa = max(0, p) with p the stored expression's (no floats): mu = p on {p >= 0} and
  mu = 0 on {-p >= 0};
* any other single-piece polynomial kappa: the stored expression (no floats).
"""

from __future__ import annotations

import sympy

from certify.errors import CertifyError
from certify.gamma.loop import S
from certify.model.expressions import parse_expression


def exact_loop_data(kind, kappa, nf, e, eta_e, mu_e, K, pieces, raw_flows, box_inequalities, exact, has_box,
                    require_rest: bool = True):
    """(per piece its flow, the box, per piece its half-spaces, how the numbers were read), sympy in (z, S), or
    why not (a str) where a float must enter the loop. ``exact``: (shift, mu) of the exact equilibrium, or None.
    The piece containing the origin must vanish exactly at z = 0 (a printed kappa whose decimals are not exactly
    mu_e at the shift moves the rest point by a rounding: such a loop is not rebuilt exactly); with
    ``require_rest`` False the loop is returned all the same: for the checks that need no rest point at z = 0
    (the half-spaces, the box, the flows compared per coefficient), and for an irrational (Krawczyk-boxed)
    equilibrium, whose float shift is no rest point (the loop is then exact at that shift, its offset F(0) != 0,
    and certify.certificate.robust_composite proves the identities about the true rest point)."""
    if exact is not None:
        shift, mu = exact
        how = "the exact equilibrium shift"
    else:
        point = [sympy.Rational(float(x)) for x in eta_e]
        shift = dict(zip(nf.eta_symbols, [v + ej for v, ej in zip(point, e)]))
        mu = sympy.Rational(float(mu_e))
        how = "the stored eta_e and mu_e read exactly (an exact rest point of the loop)"
    built = _pieces(kind, kappa, nf, e, K, pieces, raw_flows, shift, mu)
    if built is None:
        return "kappa's stored expression has float coefficients or another form"
    flows, halfspaces, what = built
    if not require_rest and exact is None:
        how = "the stored eta_e and mu_e read exactly (a float point, not a rest point)"
    if require_rest and not _at_rest(flows[0]):
        return ("the loop rebuilt from " + ("the stored eta_e and mu_e read exactly" if exact is None else
                f"the exact equilibrium shift and {what}") + " does not vanish exactly at z = 0 (no exact rest point)")
    box = tuple(box_inequalities(mu, shift)) if has_box else ()
    return flows, box, halfspaces, f"{how}, {what}"


def _pieces(kind, kappa, nf, e, K, pieces, raw_flows, shift, mu):
    """(flows, half-spaces, what) per piece for kappa's kind, or None (a float in kappa's expression)."""
    zero = sympy.Integer(0)
    if kind == "constant":
        return (tuple(raw_flows(mu, at=shift)),), ((),), "the exact mu_e"
    if kind == "saturated-linear":
        linear = mu - sum((sympy.Rational(float(k)) * ej for k, ej in zip(K, e)), zero)
        return ((tuple(raw_flows(linear, at=shift)), tuple(raw_flows(zero, at=shift))), ((linear,), (-linear,)),
                "mu_e and K read exactly")
    stored = _stored_kappa(kappa, nf)
    if stored is None:
        return None
    if kind == "saturated-polynomial":
        if not (isinstance(stored, sympy.Max) and len(stored.args) == 2 and 0 in stored.args):
            return None
        (p,) = [a for a in stored.args if a != 0]
        p = sympy.expand(p.subs(shift))
        return ((tuple(raw_flows(p, at=shift)), tuple(raw_flows(zero, at=shift))), ((p,), (-p,)),
                "the stored kappa expression max(0, p)")
    if len(pieces) != 1 or pieces[0].halfspaces:
        return None
    return (tuple(raw_flows(sympy.expand(stored.subs(shift)), at=shift)),), ((),), "the stored kappa expression"


def _stored_kappa(kappa: dict, nf) -> sympy.Expr | None:
    """The certificate's kappa expression over eta with its exact rationals; None if it has floats or gamma."""
    try:
        stored = parse_expression(kappa["expression"], {str(v): v for v in nf.eta_symbols}, key="kappa.expression")
    except (CertifyError, KeyError):  # (an expression in gamma: not the polynomial kappa at gamma_ref)
        return None
    return None if stored.has(sympy.Float) else stored


def _at_rest(flow) -> bool:
    """Every component of the flow vanishes exactly at z = 0 for every s."""
    for component in flow:
        at_zero = component.subs({x: 0 for x in component.free_symbols if x != S})
        if sympy.simplify(at_zero) != 0:
            return False
    return True
