"""certify.gamma.search on a recast closed loop: pendulum-internal (sin, cos and 1 / (2 - cos theta)), fixed input."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from certify.certificate.check import check_certificate
from certify.gamma.checks import check_composite, independent_check
from certify.gamma.closed_loop import closed_loop
from certify.gamma.recast_loop import recast_y, recast_y_dot
from certify.gamma.search import find_gamma_min
from certify.gamma.settings import CERTIFIED
from certify.analysis.normal_form import normal_form
from certify.model.problem import load_problem
from certify.sos import Polynomial
from certify.synthesis.verdict import certify_problem


@pytest.fixture(scope="module")
def pendulum():
    problem = load_problem("problems/pendulum-internal.toml")
    nf = normal_form(problem)
    certificate = certify_problem(problem, nf=nf)
    assert certificate.verdict == "certified" and certificate.kappa["kind"] == "constant"
    return problem, nf, certificate


@pytest.fixture(scope="module")
def pendulum_result(pendulum):
    _, nf, certificate = pendulum
    return find_gamma_min(nf, certificate)


def _failed(data: dict) -> list[str]:
    return [name for name, ok, _ in check_composite(copy.deepcopy(data)) if not ok]


def test_recast_loop_is_exact_on_the_circle(pendulum):
    """F / D of the recast loop equals the TRUE closed loop (sin, cos, rational) at random states."""
    _, nf, certificate = pendulum
    loop = closed_loop(nf, certificate)
    assert loop.is_recast and loop.fixed_input
    rd = loop.recast
    assert [a[0] for a in rd.angles] == ["e1"]
    # the circle equality has no constant term (the shift is (sin, cos - 1), exact in floating point)
    (eq,) = rd.equalities
    assert float(eq.evaluate(np.zeros(len(loop.variables)))) == 0.0
    rng = np.random.default_rng(0)
    coords = rng.uniform(-1.4, 1.4, size=(500, len(rd.coordinates)))
    for s in (0.5, 2.0):
        y = recast_y(rd, loop.variables, coords)
        assert np.allclose(eq.evaluate(y), 0.0, atol=1e-12)
        flow = loop.flow_at(loop.pieces[0], s)
        recast_dot = np.column_stack([f.evaluate(y) for f in flow]) / rd.denominator.evaluate(y)[:, None]
        true_dot = recast_y_dot(rd, loop.variables, coords, rd.true_flow(coords, s))
        assert np.allclose(recast_dot, true_dot, rtol=1e-9, atol=1e-9)
        assert rd.denominator.evaluate(y).min() > 0


def test_pendulum_fixed_input_composite_is_certified_at_every_gamma(pendulum_result):
    r = pendulum_result
    assert not r.gamma_matters and "only a composite certificate bounds the full state" in r.reason
    assert len(r.steps) >= 5 and all(s.outcome == CERTIFIED for s in r.steps)
    assert r.gamma_min == min(s.gamma for s in r.steps)
    data = r.certificate
    assert data["recast"]["angles"] == [["e1", "s_e1", "c_e1m1"]]
    assert data["sos_verification"]["passed"]
    assert r.region["kind"] == "sublevel" and 0 < data["rho"] < np.inf
    independent = data["independent_check"]
    assert independent["passed"] and independent["samples"] > 1000
    assert "true closed loop" in independent["method"] and independent["falsification_converged"]
    assert independent["max_sampled"] < 0


def test_recast_composite_rechecks_from_the_file_and_tampering_fails(pendulum, pendulum_result, tmp_path):
    _, nf, certificate = pendulum
    path = tmp_path / "certificate.json"
    path.write_text(certificate.with_(gamma=pendulum_result.to_json()).dumps())
    data = json.loads(path.read_text())
    report = check_certificate(data)
    assert report.passed, report.failures()
    names = [name for name, _, _ in report.checks]
    assert any("denominator > 0 identities all rebuilt" in n for n in names)
    composite = data["gamma"]["composite"]
    assert not _failed(composite)

    def tampered(edit) -> list[str]:
        bad = copy.deepcopy(composite)
        edit(bad)
        return _failed(bad)

    def gram(bad, name):
        return next(g for g in bad["sos"]["grams"] if g["name"] == name)

    def scale_gram_entry(bad):
        gram(bad, "piece0")["gram"][0][0] *= 0.5

    def scale_denominator_gram(bad):
        g = next(g for g in bad["sos"]["grams"] if g["name"].startswith("denominator > 0"))
        g["gram"][0][0] *= -1.0

    def scale_flow(bad):
        f = bad["pieces"][0]["flow"][-1]
        f["coefficients"] = [1.5 * c for c in f["coefficients"]]

    def scale_multiplier(bad):
        (m,) = bad["recast"]["equality_multipliers"].values()
        m["coefficients"] = [3.0 * c + 0.1 for c in m["coefficients"]]

    def change_equality(bad):
        bad["recast"]["equalities"][0]["coefficients"][0] *= 1.01

    def enlarge_region(bad):
        bad["rho"] *= 10

    def scale_P(bad):
        bad["P"][0][0] *= 0.5

    def drop_denominator_identity(bad):
        bad["sos"]["identities"] = [i for i in bad["sos"]["identities"] if not i["name"].startswith("denominator")]

    for edit in (scale_gram_entry, scale_denominator_gram, scale_flow, scale_multiplier, change_equality,
                 enlarge_region, scale_P, drop_denominator_identity):
        assert tampered(edit), edit.__name__


def test_true_system_check_rejects_a_wrong_claim(pendulum, pendulum_result):
    """The independent check runs on the true closed loop: a decay rate the certificate does not have fails it."""
    _, nf, certificate = pendulum
    loop = closed_loop(nf, certificate)
    bad = copy.deepcopy(pendulum_result.certificate)
    bad["lambda"] = 50.0
    out = independent_check(loop, bad)
    assert not out["passed"] and "W' + lambda W" in out["failure"]
    # and from the numbers alone
    assert any("sampled" in name for name in _failed(bad))


def test_polynomial_closed_loops_are_not_recast():
    problem = load_problem("problems/polynomial-duffing.toml")
    nf = normal_form(problem)
    certificate = certify_problem(problem, nf=nf)
    loop = closed_loop(nf, certificate)
    assert not loop.is_recast
    assert isinstance(loop.pieces[0].flow[0][next(iter(loop.pieces[0].flow[0]))], Polynomial)
