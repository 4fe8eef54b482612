"""Re-check of ``proof.equilibrium``: the exact equilibrium, or the Krawczyk box, from the file alone.

certify.synthesis.exact_equilibrium stores, with a nonlinear SOS certificate, either

* "exact": mu_e and eta_e as exact numbers ("p/q"; an angle as "2*atan(p/q)", whose sin and cos are
  the rationals 2t/(1+t^2), (1-t^2)/(1+t^2)). Here q(eta, mu) of the RE-DERIVED zero dynamics is
  evaluated at that point in exact arithmetic and must be exactly 0 (for a feedback kappa, mu is
  kappa(eta) of the stored kappa expression, also exactly); the stored floats eta_e, mu_e and the
  shift V.z_e must be that point's roundings. The claims' equilibrium is then exact, not "within
  rounding" of a float; or
* "enclosure": mu read as a rational, and a box that the Krawczyk test (certify.analysis.enclosure,
  interval arithmetic) proves to hold exactly one zero of q(., mu); eta_e must lie in it. With
  ``closed_loop`` (the saturated feedback max(0, p)) there is no mu: the box holds exactly one zero of the
  closed loop q(., p(.)) and p > 0 on it, so it is the one rest point of q(., max(0, p)) there; with
  ``closed_loop`` "kappa" (a polynomial positive feedback) it holds exactly one zero of q(., kappa(.)).
"""

from __future__ import annotations

from fractions import Fraction
from typing import Any

import numpy as np
import sympy

from certify.analysis.enclosure import PRECISION_BITS, Enclosure, box_intervals, interval_precision, \
    interval_value, krawczyk
from certify.analysis.zero_dynamics import MU
from certify.certificate.check_report import CheckReport
from certify.model.expressions import parse_expression

ROUNDING = 1e-12
"""Relative agreement required between a stored float and the exact number it rounds."""


def check_exact_equilibrium(data: dict[str, Any], derived, report: CheckReport) -> None:
    """The checks of the module docstring, when the proof carries ``equilibrium``."""
    record = (data.get("proof") or {}).get("equilibrium")
    if record is None:
        return
    zd = derived.zd
    if record["kind"] == "exact":
        _check_exact(data, zd, record, report)
    elif record["kind"] == "enclosure":
        _check_enclosure(data, zd, record, report)
    else:
        report.add("equilibrium: a known kind (exact, enclosure)", False, f"kind {record['kind']!r}")


def _check_exact(data: dict, zd, record: dict, report: CheckReport) -> None:
    eta = [parse_expression(text, {}, key="proof.equilibrium.eta") for text in record["eta"]]
    mu = sympy.Rational(str(Fraction(str(record["mu"]))))
    at = dict(zip(zd.eta, eta))
    kappa_text = (data.get("kappa") or {}).get("expression") if data.get("method") == "sos-positive-feedback" else None
    if kappa_text is not None:
        names = {str(s): s for s in zd.eta}
        kappa_at = exact_value(parse_expression(kappa_text, names, key="kappa.expression").subs(at))
        report.add("equilibrium: mu_e = kappa(eta_e) exactly at the exact point", kappa_at is not None and
                   kappa_at == mu, f"kappa(eta_e) = {kappa_at}, mu = {mu}")
    residuals = [exact_value(q.subs(at).subs(MU, mu)) for q in zd.q]
    report.add("equilibrium: q(eta_e, mu_e) = 0 exactly at the stored exact point (re-derived zero dynamics)",
               len(eta) == len(zd.eta) and all(r == 0 for r in residuals),
               f"mu_e = {mu}, eta_e = ({', '.join(record['eta'])})")
    floats_ok = _rounds(data.get("mu_e"), mu) and len(data.get("eta_e") or []) == len(eta) and all(
        _rounds(x, v) for x, v in zip(data["eta_e"], eta))
    V = data.get("V") or {}
    z_ok = True
    if V.get("z_of_eta") is not None:
        names = {str(s): s for s in zd.eta}
        z = [exact_value(parse_expression(V["z_of_eta"][w], names, key="V.z_of_eta").subs(at))
             for w in V["z_of_eta"]]
        z_ok = all(v is not None for v in z) and all(_rounds(x, v) for x, v in zip(V["z_e"], z))
    report.add("equilibrium: eta_e, mu_e and the shift z_e are the roundings of the exact point", floats_ok and z_ok,
               "" if floats_ok and z_ok else "a stored float is not the exact point's rounding")


def _check_enclosure(data: dict, zd, record: dict, report: CheckReport) -> None:
    box = Enclosure.from_dict(record["enclosure"])
    if record.get("closed_loop") is not None:
        _check_closed_loop_box(data, zd, record, box, report)
        return
    mu = Fraction(str(record["mu"]))
    q = [qi.subs(MU, sympy.Rational(mu.numerator, mu.denominator)) for qi in zd.q]
    proved = record["enclosure"]["method"] == "krawczyk" and len(box.midpoint) == len(zd.eta) and \
        krawczyk(q, zd.eta, box)
    inside = proved and mu == Fraction(float(data["mu_e"])) and box.contains(data["eta_e"])
    report.add("equilibrium: the stored box holds exactly one zero of q(., mu_e) (Krawczyk test, interval "
               "arithmetic) and eta_e lies in it", inside, f"radius {float(box.radius):.1e}")


def _check_closed_loop_box(data: dict, zd, record: dict, box: Enclosure, report: CheckReport) -> None:
    """The saturated feedback's box (certify.synthesis.exact_equilibrium.closed_loop_record): kappa = max(0, p) of
    the stored expression (exact rationals), p > 0 on the box (interval arithmetic, so kappa = p there), and the
    Krawczyk test proves exactly one zero of q(., p(.)) in it: the closed loop's one rest point e* in the box."""
    names = {str(s): s for s in zd.eta}
    kappa = parse_expression((data.get("kappa") or {}).get("expression", ""), names, key="kappa.expression")
    if record["closed_loop"] == "kappa":  # a feedback kappa itself (sos-positive-feedback): no sign needed on the box
        _check_feedback_box(data, zd, record, box, kappa, report)
        return
    line = ("equilibrium: the stored box holds exactly one zero of the closed loop q(., kappa(.)), with kappa = p > 0 "
            "on it (Krawczyk test, interval arithmetic), and eta_e lies in it")
    inner = [a for a in kappa.args if a != 0] if isinstance(kappa, sympy.Max) and len(kappa.args) == 2 else []
    if record["closed_loop"] != "p" or len(inner) != 1 or inner[0].has(sympy.Float) or \
            len(box.midpoint) != len(zd.eta):
        report.add(line, False, "kappa is not max(0, p) with p in exact rationals, or the box has the wrong size")
        return
    p = inner[0]
    with interval_precision(PRECISION_BITS):
        try:
            p_box = interval_value(p, box_intervals(box, zd.eta))
        except (ValueError, ZeroDivisionError):
            p_box = None
    positive = p_box is not None and p_box.a > 0
    proved = positive and record["enclosure"]["method"] == "krawczyk" and \
        krawczyk([qi.subs(MU, p) for qi in zd.q], zd.eta, box)
    report.add(line, proved and box.contains(data["eta_e"]),
               f"radius {float(box.radius):.1e}, p >= {float(p_box.a) if p_box is not None else float('nan'):.3g} "
               "on the box")


def _check_feedback_box(data: dict, zd, record: dict, box: Enclosure, kappa: sympy.Expr, report: CheckReport) -> None:
    """A positive feedback's box (paper Def. 4; certify.synthesis.exact_equilibrium.closed_loop_record, ``of`` kappa):
    kappa read with its exact rationals, and the Krawczyk test proves exactly one zero of q(., kappa(.)) in the box,
    the closed loop's one rest point e* there (kappa >= 0 about e* is proof.kappa_nonnegative's, re-proved robustly
    by certify.certificate.robust_equilibrium.check_robust_kappa)."""
    line = ("equilibrium: the stored box holds exactly one zero of the closed loop q(., kappa(.)) of the exact kappa "
            "(Krawczyk test, interval arithmetic), and eta_e lies in it")
    if data.get("method") != "sos-positive-feedback" or kappa.has(sympy.Float) or isinstance(kappa, sympy.Max) or \
            len(box.midpoint) != len(zd.eta):
        report.add(line, False, "not a positive feedback with kappa in exact rationals, or the box has the wrong size")
        return
    with interval_precision(PRECISION_BITS):
        try:
            k_box = interval_value(kappa, box_intervals(box, zd.eta))
        except (ValueError, ZeroDivisionError):
            k_box = None
    proved = record["enclosure"]["method"] == "krawczyk" and krawczyk([qi.subs(MU, kappa) for qi in zd.q], zd.eta, box)
    report.add(line, proved and box.contains(data["eta_e"]), f"radius {float(box.radius):.1e}" + (
        f", kappa in [{float(k_box.a):.6g}, {float(k_box.b):.6g}] on the box" if k_box is not None else ""))


def exact_value(expr: sympy.Expr) -> sympy.Rational | None:
    """expr as an exact rational (sin/cos of 2 atan(t) expanded), or None when it is not one."""
    value = sympy.expand_trig(sympy.sympify(expr))
    value = value if value.is_Rational else sympy.simplify(value)  # exact symbolic simplification, no floats
    return value if value.is_Rational and not value.has(sympy.Float) else None


def _rounds(stored: Any, exact: sympy.Expr) -> bool:
    """Whether the stored float is the exact number's rounding (relative ROUNDING)."""
    try:
        x, v = float(stored), float(sympy.N(exact, 30))
    except (TypeError, ValueError):
        return False
    return bool(np.isfinite(x)) and abs(x - v) <= ROUNDING * max(1.0, abs(v))
