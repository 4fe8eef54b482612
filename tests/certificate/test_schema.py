"""Every certificate that `certify run problems/` writes validates against the versioned JSON Schema."""

from __future__ import annotations

import dataclasses
import json
from importlib import resources

import jsonschema
import pytest

from certify.model.certificate import SCHEMA_VERSION, Certificate
from helpers import bundled_run


@pytest.fixture(scope="module")
def validator() -> jsonschema.Draft202012Validator:
    schema = json.loads(resources.files("certify.certificate").joinpath("schema/certificate.schema.json").read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def _errors(validator, data) -> list[str]:
    return [f"{'/'.join(map(str, e.absolute_path)) or '<root>'}: {e.message[:200]}" for e in validator.iter_errors(data)]


def test_schema_describes_every_certificate_field(validator):
    properties = set(validator.schema["properties"])
    fields = {f.name for f in dataclasses.fields(Certificate)} | {"schema_version", "claims"}
    assert properties == fields, (f"certify/certificate/schema/certificate.schema.json and Certificate disagree: only in the "
                                  f"dataclass {sorted(fields - properties)}, only in the schema "
                                  f"{sorted(properties - fields)}; update the schema (and SCHEMA_VERSION)")
    assert validator.schema["properties"]["schema_version"]["pattern"].startswith("^" + SCHEMA_VERSION.split(".")[0])


def test_bundled_certificates_validate(validator):
    out, records, _ = bundled_run()
    assert records
    for record in records:
        data = json.loads((out / record["problem"] / "certificate.json").read_text())
        assert not _errors(validator, data), (record["problem"], _errors(validator, data))


def test_certificate_with_validation_and_gamma_sections_validates(validator):
    import certify as cf

    certificate = cf.certify(cf.load_problem("problems/linear-siso-minphase.toml"), validation=False)
    run = {"controller": "filter", "min_h": 0.1, "bounded": True, "converged": True, "events": [], "t_final": 2.0,
           "gamma": [2.0, 3.0], "max_abs_eta": [1.0], "final_state": [0.0, 0.0, 0.0]}
    full = certificate.with_(validation={"filter_from_x0": run, "monte_carlo": {"runs": 3}},
                             gamma={"gamma_min": 2.5, "gamma_min_theorem": 40.0, "bracket": [2.4, 2.5],
                                    "steps": [{"gamma": 2.5, "outcome": "certified"}]})
    assert not _errors(validator, full.to_json())


@pytest.mark.parametrize("damage", [
    lambda d: d.update(verdict="probably"),
    lambda d: d.update(condition="sometimes"),
    lambda d: d.pop("meta"),
    lambda d: d["meta"].update(problem_sha256="not-a-hash"),
    lambda d: d.update(surprise=1),
    lambda d: d["region"].update(kind="everywhere"),
])
def test_schema_rejects_malformed_certificates(validator, damage):
    out, records, _ = bundled_run()
    data = json.loads((out / records[0]["problem"] / "certificate.json").read_text())
    damage(data)
    assert _errors(validator, data)
