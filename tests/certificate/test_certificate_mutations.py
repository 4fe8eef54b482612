"""A certificate whose claims were edited does not pass ``certify check``.

Two suites on the certificates the bundled problems produce (one shared ``certify run``):

* a seeded mutation of numeric, boolean and enumerated leaves, one at a time: ``check`` must fail,
  or the schema must declare the field informational (prose, search logs, evidence);
* hand-written false claims of the kinds seen in the field: a refutation relabelled certified,
  gamma_min lowered, mu_e moved off the equilibrium, the affine term of a refutation edited,
  kappa's gain divided or its sign flipped, x0_in_region flipped, the certificate relabelled to
  another problem, a claim list that says more than the proofs.
"""

from __future__ import annotations

import copy
import json
import random

import pytest

from certify.certificate.check import check_certificate
from certify.certificate.coverage import is_informational, leaves
from helpers import PROBLEMS, bundled_run

ENUMS = {"verdict": ("certified", "refuted", "inconclusive"),
         "condition": ("fixed-input", "positive-feedback", "closed-loop"),
         "kind": ("global", "sublevel", "none", "constant", "saturated-linear", "polynomial", "user", "linear",
                  "nonlinear", "quadratic")}
PER_CERTIFICATE = 14


def _certificates() -> dict[str, dict]:
    out, records, failures = bundled_run()
    assert not failures, failures
    return {r["problem"]: json.loads((out / r["problem"] / "certificate.json").read_text()) for r in records}


@pytest.fixture(scope="module")
def certificates() -> dict[str, dict]:
    return _certificates()


def _get(data, path: str):
    node = data
    for token in path.replace("[", ".[").split("."):
        if not token:
            continue
        node = node[int(token[1:-1])] if token.startswith("[") else node[token]
    return node


def _set(data, path: str, value) -> None:
    tokens = [t for t in path.replace("[", ".[").split(".") if t]
    node = data
    for token in tokens[:-1]:
        node = node[int(token[1:-1])] if token.startswith("[") else node[token]
    last = tokens[-1]
    if last.startswith("["):
        node[int(last[1:-1])] = value
    else:
        node[last] = value


def _mutated(value, key: str):
    """A different value of the same type, far enough from the original to change any claim using it."""
    if isinstance(value, bool):
        return not value
    if isinstance(value, int):
        return value + 1
    if isinstance(value, float):
        return value * 3.0 + (1.0 if value >= 0 else -1.0)  # moves every value by at least 1
    if isinstance(value, str) and key in ENUMS and value in ENUMS[key]:
        return next(v for v in ENUMS[key] if v != value)
    if isinstance(value, list) and value and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                 for v in value):
        return [_mutated(value[0], key), *value[1:]]
    if isinstance(value, list) and value and isinstance(value[0], list) and value[0] and \
            isinstance(value[0][0], (int, float)) and not isinstance(value[0][0], bool):
        return [[_mutated(value[0][0], key), *value[0][1:]], *value[1:]]
    return None


def _candidates(data: dict) -> list[str]:
    found = []
    for path in leaves(data):
        if is_informational(path) or path.startswith("claims"):
            continue
        if path == "condition" and data["verdict"] == "inconclusive":
            continue  # the condition an inconclusive search examined: a label, no claim rests on it
        key = path.rsplit(".", 1)[-1].split("[")[0]
        if _mutated(_get(data, path), key) is not None:
            found.append(path)
    return found


def _cases() -> list[tuple[str, str]]:
    cases = []
    for name, data in sorted(_certificates().items()):
        paths = _candidates(data)
        random.Random(f"mutations-{name}").shuffle(paths)
        cases += [(name, path) for path in paths[:PER_CERTIFICATE]]
    return cases


def test_the_bundled_certificates_pass_check(certificates):
    failing = {name: check_certificate(data).failures() for name, data in certificates.items()
               if not check_certificate(data).passed}
    assert not failing, failing


@pytest.mark.parametrize(("name", "path"), _cases())
def test_a_mutated_leaf_fails_check(certificates, name, path):
    data = copy.deepcopy(certificates[name])
    key = path.rsplit(".", 1)[-1].split("[")[0]
    before = _get(data, path)
    _set(data, path, _mutated(before, key))
    report = check_certificate(data)
    assert not report.passed, f"{name}: {path} changed from {before!r} and check still passes"


# ----------------------------------------------------------------------------------------
# hand-written false claims


def _fails(data: dict) -> list[str]:
    report = check_certificate(data)
    assert not report.passed, "check passed a false certificate"
    return report.failures()


def test_a_refutation_relabelled_certified_fails(certificates):
    data = copy.deepcopy(certificates["linear-siso-nonminphase"])
    data["verdict"] = "certified"
    assert any("verdict" in f for f in _fails(data))


def test_gamma_min_lowered_fails_with_or_without_the_composite_gamma(certificates):
    data = copy.deepcopy(certificates["linear-complex-pair"])
    data["gamma"]["gamma_min"] = 0.6
    assert any("gamma_min" in f for f in _fails(data))
    data["gamma"]["composite"]["gamma"] = 0.6
    data["gamma"]["composite"]["s"] = 0.6 / data["gamma"]["composite"]["gamma_ref"]
    _fails(data)


def test_mu_e_moved_off_the_equilibrium_fails(certificates):
    data = copy.deepcopy(certificates["linear-siso-minphase"])
    data["mu_e"] = data["mu_e"] + 1.0
    data["kappa"]["mu_e"] = data["mu_e"]
    data["kappa"]["expression"] = repr(data["mu_e"])
    assert any("equilibrium" in f for f in _fails(data))


def test_the_affine_term_of_a_refutation_edited_fails(certificates):
    data = copy.deepcopy(certificates["linear-siso-nonminphase"])
    data["zero_dynamics"]["d"] = [-5.0]
    assert any("zero_dynamics" in f or "v'd" in f for f in _fails(data))
    data = copy.deepcopy(certificates["linear-siso-nonminphase"])
    data["proof"]["v_d"] = 3.0
    assert any("v'd" in f for f in _fails(data))


@pytest.mark.parametrize("edit", ["gain / 10", "negative"])
def test_an_edited_kappa_expression_fails(certificates, edit):
    data = copy.deepcopy(certificates["nonlinear-spiral"])
    expression = data["kappa"]["expression"]
    data["kappa"]["expression"] = f"({expression})/10" if edit == "gain / 10" else f"-({expression})"
    assert any("kappa" in f for f in _fails(data))


def test_x0_in_region_flipped_fails(certificates):
    for name in ("nonlinear-spiral", "linear-complex-pair"):
        data = copy.deepcopy(certificates[name])
        data["gamma"]["x0_in_region"] = not data["gamma"]["x0_in_region"]
        assert any("x0_in_region" in f for f in _fails(data)), name


def test_a_certificate_relabelled_to_another_problem_fails(certificates):
    import hashlib

    data = copy.deepcopy(certificates["linear-siso-minphase"])
    text = (PROBLEMS / "linear-siso-nonminphase.toml").read_text()
    data["meta"]["problem_text"] = text
    data["meta"]["problem_sha256"] = hashlib.sha256(text.encode()).hexdigest()
    failures = _fails(data)
    assert any("zero_dynamics" in f or "normal_form" in f or "name" in f for f in failures)


def test_a_claim_list_saying_more_than_the_proofs_fails(certificates):
    data = copy.deepcopy(certificates["pendulum-internal"])
    full = next(c for c in data["claims"] if c["kind"] == "full-state")
    full["gamma"] = {"kind": "every", "min": 0.0}
    assert any("claims" in f for f in _fails(data))


def test_an_unknown_field_is_an_unchecked_claim(certificates):
    data = copy.deepcopy(certificates["linear-siso-minphase"])
    data["region"]["bounded_for_every_gamma"] = True
    assert any(f.startswith("unchecked claim: region.bounded_for_every_gamma") for f in _fails(data))
