"""`certify check` proves every SOS and LMI claim in exact rational arithmetic (issue 14).

For each certificate kind (LMI, SOS fixed-input, SOS positive-feedback, composite gamma, recast) the
bundled problem's certificate passes unedited, and editing ONE stored rational of its exact data
makes the exact check fail. The edits are small (1e-12 relative, or a sign) so that only an exact
check can see them where they break the identity.
"""

from __future__ import annotations

import copy
import json
from fractions import Fraction

import pytest

from certify.certificate.check import check_certificate

from helpers import bundled_run


def _certificate(problem: str) -> dict:
    out, _, failures = bundled_run()
    assert not [f for f in failures if problem in f]
    return json.loads((out / problem / "certificate.json").read_text())


def _nudge(text: str, amount: Fraction) -> str:
    return str(Fraction(text) + amount)


def _edit_gram(section: dict, name: str | None, amount: Fraction) -> str:
    """Add ``amount`` to the (0, 1) and (1, 0) entries (symmetric) of an absorbing Gram matrix of the exact
    section (``name`` None: the first larger than 1x1), whose identity must then fail exactly.

    (A multiplier Gram that the checker's own rebuild of p uses may move by 1e-12 and still be a valid
    proof: the rebuilt p absorbs it; its PSD-ness is what must hold, tested by the negative edit.)"""
    absorbing = {b for identity in section["identities"] if identity["kind"] == "sos" for b in identity["grams"]}
    grams = section["exact"]["grams"]
    gram = next(g for g in grams if (name is None and g["name"] in absorbing and len(g["gram"]) > 1)
                or g["name"] == name)
    q = gram["gram"]
    q[0][1] = q[1][0] = _nudge(q[0][1], amount)
    return gram["name"]


def _failures(data: dict) -> list[str]:
    return [name for name, ok, _ in check_certificate(data).checks if not ok]


KINDS = {
    # kind: (problem, where the exact data are, Gram to edit (None: the first block larger than 1x1))
    "sos-fixed-input": ("polynomial-duffing", ("proof", "sos"), None),
    "sos-positive-feedback": ("nonlinear-spiral", ("proof", "sos"), None),
    "composite-gamma": ("nonlinear-spiral", ("gamma", "composite", "sos"), None),
    "composite-gamma-linear": ("linear-complex-pair", ("gamma", "composite", "sos"), None),
    "recast": ("pendulum-internal", ("proof", "sos"), None),
}


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_editing_one_rational_fails_the_exact_check(kind):
    problem, path, gram = KINDS[kind]
    data = _certificate(problem)
    assert _failures(data) == []
    section = data
    for key in path:
        section = section[key]
    assert section["exact"]["format"] == "certify.sos.exact/1"
    bad = copy.deepcopy(data)
    section = bad
    for key in path:
        section = section[key]
    edited = _edit_gram(section, gram, Fraction(1, 10**12))
    failed = _failures(bad)
    assert failed and any("exact" in name for name in failed), (kind, edited, failed)
    worse = copy.deepcopy(data)  # a multiplier (or any) Gram with a negative diagonal: not PSD, exactly
    section = worse
    for key in path:
        section = section[key]
    block = next(g for g in section["exact"]["grams"] if g["name"] not in
                 {b for i in section["identities"] if i["kind"] == "sos" for b in i["grams"]})
    block["gram"][0][0] = "-1/1000000000000"
    failed = _failures(worse)
    assert failed and any("exact" in name for name in failed), (kind, block["name"], failed)


def test_lmi_exact_P_edit_fails():
    data = _certificate("linear-siso-minphase")
    assert _failures(data) == []
    bad = copy.deepcopy(data)
    P = bad["V"]["P_exact"]
    P[0][0] = str(-Fraction(P[0][0]))  # P no longer positive definite: the exact LDL' sees it
    assert any("LDL" in name or "exact" in name for name in _failures(bad))


def test_composite_exact_W_edit_fails():
    data = _certificate("nonlinear-spiral")
    bad = copy.deepcopy(data)
    P = bad["gamma"]["composite"]["P_exact"]
    P[0][1] = P[1][0] = _nudge(P[0][1], Fraction(1, 2**60))  # below float resolution of P, not of the proof
    assert _failures(bad)


def test_bundled_sos_certificates_carry_exact_data():
    out, records, _ = bundled_run()
    for record in records:
        data = json.loads((out / record["problem"] / "certificate.json").read_text())
        for sos in _sos_sections(data):
            assert isinstance(sos.get("exact"), dict), record["problem"]


def _sos_sections(data: dict):
    proof = data.get("proof") or {}
    if isinstance(proof.get("sos"), dict) and proof["sos"].get("grams"):
        yield proof["sos"]
    if isinstance((proof.get("sublevel") or {}).get("sos"), dict):
        yield proof["sublevel"]["sos"]
    composite = (data.get("gamma") or {}).get("composite") or {}
    if isinstance(composite.get("sos"), dict):
        yield composite["sos"]
