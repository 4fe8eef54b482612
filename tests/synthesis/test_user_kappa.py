"""A [feedback] kappa is either certified as given (origin "user") or its fate is stated.

Before: a kappa that is not >= 0 was replaced by a designed one without a word in the reason or
the certificate. The problems are z' = z + z^3 + h (x' = u, h = x, gamma = 1, so h = mu on the
zero-dynamics manifold): 1 + 3 z^2 > 0, so no constant mu >= 0 has a Hurwitz linearisation and a
feedback is needed. Truths are by hand (docstrings) and by our own scipy integration.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from certify.cli import main
from certify.model.problem import load_problem, problem_from_data
from certify.synthesis.verdict import certify_problem

HERE = Path(__file__).resolve().parent / "problems"


def _certify(name: str, tmp_path: Path, capsys) -> dict:
    certificate = certify_problem(load_problem(HERE / f"{name}.toml"))
    path = tmp_path / f"{name}.json"
    path.write_text(certificate.dumps())
    assert main(["check", str(path)]) == 0, capsys.readouterr().out
    capsys.readouterr()
    return json.loads(path.read_text())


def test_a_negative_user_kappa_is_refused_and_the_refusal_is_stated(tmp_path, capsys):
    """kappa = 0.5 + z on the domain z in [-1, 1]: kappa(-1) = -0.5 < 0 (by hand), so it is refused.

    The designed kappa that is certified instead must be labelled as such, in the reason, the
    notes and the kappa section; and it must be >= 0 and make z converge (our integration).
    """
    data = _certify("user-kappa-negative", tmp_path, capsys)
    assert data["verdict"] == "certified"
    kappa = data["kappa"]
    assert kappa["origin"] == "designed" and "user_kappa_refused" in kappa
    assert "not >= 0 on the domain" in kappa["user_kappa_refused"]
    witness = float(kappa["user_kappa_refused"].split("min ")[1].split(" at")[0])
    assert -0.5 - 1e-3 <= witness < 0  # 0.5 + z >= -0.5 on [-1, 1]
    assert "The [feedback] kappa was refused" in data["reason"] and "certify's own design" in data["reason"]
    assert any("refused" in note for note in data["notes"])
    mu_e, K, z_e = kappa["mu_e"], kappa["K"][0], kappa["eta_e"][0]
    designed = lambda z: (2 * mu_e - K * (z - z_e)) ** 2 / (4 * mu_e)  # the documented square design
    zs = np.linspace(-1, 1, 201)
    assert min(designed(z) for z in zs) >= 0
    run = solve_ivp(lambda t, z: [z[0] + z[0] ** 3 + designed(z[0])], (0, 40), [z_e + 0.02], rtol=1e-10, atol=1e-12)
    assert abs(run.y[0, -1] - z_e) < 1e-6


def test_a_valid_user_kappa_is_certified_as_given(tmp_path, capsys):
    """kappa = 0.625 - 3 w + 4 w^2 (w = z + 0.5) > 0, with z_e = -0.5 locally exponentially stable.

    By hand (see the problem file): the closed loop z' = z^3 + 4 z^2 + 2 z + 1/8 = (z + 1/2)(z^2 +
    7/2 z + 1/4) has the roots -0.5 (slope -1.25, stable), -0.073 (unstable) and -3.43 (outside the
    domain): the certificate is about -0.5, and states between -0.073 and -1 converge to it.
    """
    data = _certify("user-kappa-accepted", tmp_path, capsys)
    assert data["verdict"] == "certified" and data["kappa"]["origin"] == "user"
    assert "user_kappa_refused" not in data["kappa"] and "user_kappa_not_tried" not in data["kappa"]
    assert abs(data["eta_e"][0] + 0.5) < 1e-8
    kappa = lambda z: 0.625 - 3 * (z + 0.5) + 4 * (z + 0.5) ** 2
    for start in (-0.9, -0.3, -0.1):
        run = solve_ivp(lambda t, z: [z[0] + z[0] ** 3 + kappa(z[0])], (0, 40), [start], rtol=1e-10, atol=1e-12)
        assert abs(run.y[0, -1] + 0.5) < 1e-6


def test_a_user_kappa_on_linear_zero_dynamics_is_stated_as_not_examined(tmp_path, capsys):
    """z' = h/4 - 1 with [feedback] kappa = eta1 - 10: linear zero dynamics take the LMI path.

    The given kappa is not used; that must be said, with the sampled witness that it is negative
    (eta1 - 10 < 0 for every z in the default box |z| <= DEFAULT_HALF_WIDTH < 10, by hand).
    """
    import tomllib

    data = tomllib.loads((HERE / "singular-affine-1d.toml").read_text())
    data["feedback"] = {"kappa": "eta1 - 10"}
    certificate = certify_problem(problem_from_data(data, source="singular-affine-1d (with kappa)"))
    kappa = certificate.kappa
    assert certificate.verdict == "certified" and kappa["origin"] == "designed"
    assert "linear zero dynamics" in kappa["user_kappa_not_tried"]
    assert "not >= 0 on the domain" in kappa["user_kappa_not_tried"]
    assert "The [feedback] kappa was not examined" in certificate.reason


def test_without_a_user_kappa_the_origin_is_designed(tmp_path, capsys):
    data = _certify("singular-affine-2d", tmp_path, capsys)
    assert data["kappa"]["origin"] == "designed"
    assert not any(key.startswith("user_kappa") for key in data["kappa"]) and data["notes"] == []


def test_the_new_keys_keep_certificates_valid_against_the_schema(tmp_path, capsys):
    """kappa.origin / user_kappa_refused and proof.scope are optional keys inside sections."""
    from importlib import resources

    import jsonschema

    schema = json.loads(resources.files("certify.certificate").joinpath("schema/certificate.schema.json").read_text())
    validator = jsonschema.Draft202012Validator(schema)
    for name in ("user-kappa-negative", "jordan-fed-by-h"):
        data = _certify(name, tmp_path, capsys)
        assert not list(validator.iter_errors(data)), name
