"""certify.gamma.search: composite Lyapunov certificate of the closed loop and the gamma_min bisection."""

from __future__ import annotations

import copy
import json
from fractions import Fraction

import numpy as np
import pytest

from certify.model.certificate import Certificate
from certify.certificate.check import check_certificate
from certify.gamma.checks import check_composite
from certify.gamma.closed_loop import closed_loop
from certify.gamma.composite import build_program, solve_at
from certify.gamma.search import find_gamma_min
from certify.gamma.settings import CERTIFIED, NOT_CERTIFIED
from certify.analysis.normal_form import normal_form
from certify.pipeline.run import gamma_stage
from certify.model.problem import load_problem
from certify.synthesis.verdict import certify_problem

from helpers import shared_certificate, spiral_one_shot


@pytest.fixture(scope="module")
def complex_pair():
    problem = load_problem("problems/linear-complex-pair.toml")
    nf = normal_form(problem)
    return problem, nf, certify_problem(problem, nf=nf)


@pytest.fixture(scope="module")
def complex_pair_result(complex_pair):
    _, nf, certificate = complex_pair
    return find_gamma_min(nf, certificate, tol=0.05)


def test_saturated_feedback_has_finite_nontrivial_gamma_min(complex_pair_result):
    r = complex_pair_result
    assert r.gamma_matters
    lo, hi = r.bracket
    assert r.gamma_min == hi and lo < hi <= lo * 1.05 + 1e-12
    # the unsaturated closed loop is Hurwitz exactly for gamma > 2.686 (docs/gamma.md), a lower bound of every
    # certificate; the S-procedure (with the half-space product) certifies the problem's gamma = 5 and halving to
    # 2.5 fails
    assert 2.686 < r.gamma_min <= 5.0
    assert r.x0_in_region is True
    outcomes = {s.gamma: s.outcome for s in r.steps}
    assert outcomes[5.0] == CERTIFIED and outcomes[2.5] == NOT_CERTIFIED and outcomes[r.gamma_min] == CERTIFIED
    assert r.gamma_min_theorem is not None and r.gamma_min <= r.gamma_min_theorem
    assert r.clf_cbf_qp["feasible_on_region"] and r.clf_cbf_qp["lambda"] > 0


def test_below_the_bracket_is_infeasible_not_unknown(complex_pair):
    """At gamma = 2 the unsaturated piece's closed loop matrix is not Hurwitz: no P exists (provable)."""
    problem, nf, certificate = complex_pair
    loop = closed_loop(nf, certificate)
    piece = loop.pieces[0]
    s = 2.0 / loop.gamma_ref
    flow = loop.flow_at(piece, s)
    M = np.array([[f.diff(v).evaluate(np.zeros(len(loop.variables))) for v in loop.variables] for f in flow])
    assert np.max(np.linalg.eigvals(M).real) > 0
    cp = build_program(loop, x0=True, global_=False)
    step = solve_at(cp, 2.0, zd_decay=0.2, x0=np.array(problem.x0, dtype=float), check=False)
    assert step.outcome == NOT_CERTIFIED
    assert "PrimalInfeasible" in step.detail and "unknown" not in step.detail


def test_certificate_at_gamma_min_rechecks_from_the_file(complex_pair, complex_pair_result, tmp_path):
    _, nf, certificate = complex_pair
    full = certificate.with_(gamma=complex_pair_result.to_json())
    path = tmp_path / "certificate.json"
    path.write_text(full.dumps())
    data = json.loads(path.read_text())
    report = check_certificate(data)
    assert report.passed, report.failures()
    assert any(name.startswith("composite:") for name, _, _ in report.checks)
    # tampering with W breaks the composite re-check
    bad = copy.deepcopy(data)
    bad["gamma"]["composite"]["P"][0][0] *= 0.5
    assert not all(ok for _, ok, _ in check_composite(bad["gamma"]["composite"]))
    # so does a flow from another gamma (changes the identity)
    bad = copy.deepcopy(data)
    composite = bad["gamma"]["composite"]
    composite["pieces"][0]["flow"][0]["coefficients"] = [2 * c for c in composite["pieces"][0]["flow"][0]["coefficients"]]
    assert not all(ok for _, ok, _ in check_composite(composite))



def _failing(composite: dict) -> list[str]:
    try:
        return [name for name, ok, _ in check_composite(composite) if not ok]
    except (KeyError, ValueError, ZeroDivisionError) as error:  # a dropped field is a failed check too
        return [repr(error)]


def test_halfspace_product_of_the_saturated_piece_is_rechecked(complex_pair, complex_pair_result):
    """The product g L (g = h/|h(0)|, L = l_0 + l'z >= 0 on {W <= 1} by L - c (1 - W) SOS): every stored number is
    used, float and exact."""
    composite = json.loads(json.dumps(complex_pair_result.to_json()["composite"]))
    assert not _failing(composite)
    (product,) = [p["product"] for p in composite["pieces"] if p.get("product")]
    assert product["c"] > 0 and len(product["L"]) == len(composite["variables"]) + 1
    assert all(name in composite["sos"]["scalars"] for name in product["L"])

    def edit_l(c, k, factor):
        name = product["L"][k]
        value = c["sos"]["scalars"][name] * factor + (1e-3 if factor == 1 else 0)
        c["sos"]["scalars"][name] = value
        c["sos"]["exact"]["scalars"][name] = str(Fraction(value))

    tampers = {
        "a larger c": lambda c: c["pieces"][1]["product"].__setitem__("c", product["c"] * 1.01),
        "a smaller c": lambda c: c["pieces"][1]["product"].__setitem__("c", product["c"] * 0.99),
        "c < 0": lambda c: c["pieces"][1]["product"].__setitem__("c", -product["c"]),
        "l_0 edited": lambda c: edit_l(c, 0, 1.0),
        "l_1 edited": lambda c: edit_l(c, 1, 1.01),
        "L cut short": lambda c: c["pieces"][1]["product"].__setitem__("L", product["L"][:-1]),
        "product identity dropped": lambda c: c["sos"]["identities"].__setitem__(
            slice(None), [i for i in c["sos"]["identities"] if i["name"] != product["identity"]]),
        "product removed from the piece": lambda c: c["pieces"][1].pop("product"),
    }
    for label, tamper in tampers.items():
        bad = copy.deepcopy(composite)
        tamper(bad)
        assert _failing(bad), label


@pytest.mark.parametrize("name", ["linear-siso-minphase", "linear-mimo"])
def test_fixed_input_gamma_does_not_matter(name):
    problem = load_problem(f"problems/{name}.toml")
    nf = normal_form(problem)
    certificate = certify_problem(problem, nf=nf)
    r = find_gamma_min(nf, certificate, check=False)
    assert not r.gamma_matters
    assert all(s.outcome == CERTIFIED for s in r.steps) and len(r.steps) >= 5
    assert r.gamma_min == min(s.gamma for s in r.steps)
    assert r.gamma_min_theorem == r.gamma_min
    assert "decouples from eta" in r.reason and "the smallest certified one is stored and is the claim" in r.reason
    assert r.region["kind"] == "global" and r.x0_in_region is True


def test_pipeline_stage_fills_the_gamma_section(complex_pair):
    _, nf, certificate = complex_pair
    out = gamma_stage(certificate, nf, tol=0.2)
    section = out.gamma
    for key in ("gamma_min", "gamma_min_theorem", "bracket", "steps", "region", "x0_in_region", "composite"):
        assert key in section
    assert Certificate.from_json(out.to_json()).gamma["gamma_min"] == section["gamma_min"]


# ----------------------------------------------------------------------------------------
# polynomial kappa (nonlinear-spiral with kappa_alternations = 0: the square of an LQR-linearised feedback; the
# default escalates to the V <-> kappa alternation, tests/synthesis/test_kappa_alternation.py)


@pytest.fixture(scope="module")
def spiral():
    problem = spiral_one_shot()
    nf = normal_form(problem)
    certificate = shared_certificate(problem)  # certify_problem(problem), shared with tests/synthesis/
    assert certificate.kappa["kind"] == "polynomial"
    return problem, nf, certificate


@pytest.fixture(scope="module")
def spiral_result(spiral):
    _, nf, certificate = spiral
    return find_gamma_min(nf, certificate, tol=0.45, x0_doublings=0)


def test_polynomial_kappa_has_finite_nontrivial_gamma_min(spiral_result):
    r = spiral_result
    assert r.gamma_matters and r.gamma_min is not None
    lo, hi = r.bracket
    assert r.gamma_min == hi and lo < hi <= lo * 1.45 + 1e-12
    # the linearised closed loop (with the lambda shift) is not Hurwitz at 2.5: a provable lower end
    low = next(s for s in r.steps if s.gamma == lo)
    assert low.outcome == NOT_CERTIFIED and "not Hurwitz" in low.detail
    assert 2.5 < r.gamma_min <= 5.0
    data = r.certificate
    assert data["target"]["kind"] == "zero-dynamics" and r.x0_in_region is False
    assert any("x0 is outside" in n for n in r.notes)
    assert data["independent_check"]["passed"]
    assert data["domain"]["fraction_inside_sampled"] > 0.99 and data["domain"]["kappa_min_sampled"] >= 0
    assert r.gamma_min_theorem is not None and r.gamma_min <= r.gamma_min_theorem


def test_polynomial_composite_rechecks_from_the_file(spiral, spiral_result, tmp_path):
    _, nf, certificate = spiral
    path = tmp_path / "certificate.json"
    path.write_text(certificate.with_(gamma=spiral_result.to_json()).dumps())
    data = json.loads(path.read_text())
    report = check_certificate(data)
    assert report.passed, report.failures()
    names = [name for name, _, _ in report.checks]
    assert any("kappa = (2 mu_e - K e)^2" in n for n in names)
    composite = data["gamma"]["composite"]
    for tamper in ("M", "flow", "kappa"):
        bad = copy.deepcopy(composite)
        if tamper == "M":
            bad["outer"]["M"] = [[2 * v for v in row] for row in bad["outer"]["M"]]  # a larger claimed region
            bad["outer"]["M"] = [[v / 4 for v in row] for row in bad["outer"]["M"]]
        elif tamper == "flow":
            bad["pieces"][0]["flow"][2]["coefficients"] = [3 * c for c in bad["pieces"][0]["flow"][2]["coefficients"]]
        else:
            bad["kappa_ref"]["coefficients"] = [c * 1.01 for c in bad["kappa_ref"]["coefficients"]]
        assert not all(ok for _, ok, _ in check_composite(bad)), tamper


def test_polynomial_kappa_expression_follows_gamma(spiral):
    import sympy

    from certify.gamma.closed_loop import kappa_expression
    from certify.model.problem import GAMMA

    _, nf, certificate = spiral
    k = kappa_expression(certificate, nf)
    at = dict(zip(nf.eta_symbols, certificate.eta_e))
    assert float(k.subs(at).subs(GAMMA, 5.0)) == pytest.approx(certificate.mu_e, rel=1e-9)
    assert float(k.subs(at).subs(GAMMA, 10.0)) == pytest.approx(4 * certificate.mu_e, rel=1e-9)
    assert isinstance(k, sympy.Expr)
