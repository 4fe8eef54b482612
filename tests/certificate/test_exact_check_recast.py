"""The recast (trigonometric) composite's identities are rebuilt exactly (issue 14, item 3).

pendulum-internal's gamma composite lives in recast coordinates (w, sin e1, cos e1 - 1, e2). ``check``
rebuilds its decrease and denominator identities from W = z' P_exact z, the exact Gram multipliers, the
circles and the stored flow read exactly, so an edit of P_exact below float resolution (invisible to a
float64 rebuild from P) and a multiplier that is not PSD by 1e-12 both fail the exact check.
"""

from __future__ import annotations

import copy
import json
from fractions import Fraction

from certify.certificate.check import check_certificate

from helpers import bundled_run


def _composite() -> dict:
    out, _, failures = bundled_run()
    assert not [f for f in failures if "pendulum-internal" in f]
    data = json.loads((out / "pendulum-internal" / "certificate.json").read_text())
    assert data["gamma"]["composite"].get("recast")
    return data


def _failures(data: dict) -> list[str]:
    return [name for name, ok, _ in check_certificate(data).checks if not ok]


def test_recast_composite_is_proved_exactly_from_P_exact():
    data = _composite()
    report = check_certificate(copy.deepcopy(data))
    assert report.passed, report.failures()
    detail = next(d for name, _, d in report.checks if name.startswith("composite: W' <= -lambda W"))
    assert "p rebuilt exactly from W = z' P_exact z" in detail


def test_recast_composite_P_exact_edit_below_float_resolution_fails():
    bad = copy.deepcopy(_composite())
    P = bad["gamma"]["composite"]["P_exact"]
    P[0][1] = P[1][0] = str(Fraction(P[0][1]) + Fraction(1, 2**60))
    assert _failures(bad)


def test_recast_composite_multiplier_not_psd_fails_exactly():
    bad = copy.deepcopy(_composite())
    sos = bad["gamma"]["composite"]["sos"]
    absorbing = {b for identity in sos["identities"] if identity["kind"] == "sos" for b in identity["grams"]}
    block = next(g for g in sos["exact"]["grams"] if g["name"] not in absorbing and g["name"] != "W")
    block["gram"][0][0] = "-1/1000000000000"
    failed = _failures(bad)
    assert any("exact" in name for name in failed), (block["name"], failed)
