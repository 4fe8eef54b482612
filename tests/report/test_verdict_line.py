"""The two-part verdict line: part 1 from the claims only, part 2 from the filter run, labelled as simulation."""

from __future__ import annotations

import pytest

from certify.report.verdict_line import cbf_part, filter_part

SPIRAL_LIKE = {  # the claims of nonlinear-spiral with kappa_alternations = 0 (the designed square: a composite W at one
    # gamma, x0 outside; the default escalates to the alternation's kappa, 3.856 with x0 inside: SPIRAL_DEFAULT)
    "verdict": "certified", "condition": "positive-feedback", "kappa": {"expression": "eta1**2"},
    "gamma": {"x0_in_region": False},
    "claims": [{"kind": "zero-dynamics", "region": {"kind": "sublevel", "rho": 0.1}},
               {"kind": "full-state", "region": {"kind": "sublevel", "rho": 1.0},
                "gamma": {"kind": "at", "values": [3.5355339]}}],
}


SPIRAL_DEFAULT = SPIRAL_LIKE | {"gamma": {"x0_in_region": True},
                                "claims": [SPIRAL_LIKE["claims"][0],
                                           {"kind": "full-state", "region": {"kind": "sublevel", "rho": 1.0},
                                            "gamma": {"kind": "at", "values": [3.8555271]}}]}


def _run(**changes):
    return {"controller": "filter", "gamma": [5.0, 5.0], "gamma_min": 5.0, "min_h": 0.0, "safe": True,
            "bounded": True, "converged": True, "bounded_reason": "stayed in the box"} | changes


def test_one_gamma_claim_is_stated_at_that_gamma_never_as_a_range():
    text = cbf_part(SPIRAL_LIKE)
    assert text == "CBF minimum phase: certified (positive feedback; full state bounded at gamma = 3.536, from a region of x)"
    assert ">=" not in text


def test_every_gamma_claim_and_zero_dynamics_only():
    every = {"verdict": "certified", "condition": "fixed-input",
             "claims": [{"kind": "zero-dynamics", "region": {"kind": "global"}},
                        {"kind": "full-state", "region": {"kind": "global"}, "gamma": {"kind": "every", "min": 0.0}}]}
    assert "full state bounded for every gamma > 0, from every state" in cbf_part(every)
    zd_only = {"verdict": "certified", "condition": "fixed-input",
               "claims": [{"kind": "zero-dynamics", "region": {"kind": "sublevel", "rho": 1.0}}]}
    assert "zero dynamics only, on a region; no full-state claim" in cbf_part(zd_only)


def test_a_certified_verdict_without_claims_is_not_called_certified():
    assert "certified (" not in cbf_part({"verdict": "certified", "condition": "fixed-input", "claims": []})


def test_filter_part_is_simulation_evidence_and_names_the_certified_alternative():
    bounded = filter_part(SPIRAL_LIKE | {"validation": {"filter_from_x0": _run()}})
    assert bounded["verdict"] == "bounded in simulation" and bounded["evidence"] == "simulation"
    assert bounded["text"] == "your filter (reference + CBF filter, gamma = 5): bounded from x0 in simulation"
    diverged = filter_part(SPIRAL_LIKE | {"validation": {"filter_from_x0": _run(bounded=False, bounded_reason="x3 left")}})
    assert diverged["verdict"] == "NOT bounded in simulation"
    assert "does not contain x0" in diverged["text"] and "gamma = 3.536" in diverged["text"]
    inside = SPIRAL_LIKE | {"gamma": {"x0_in_region": True}, "validation": {"filter_from_x0": _run(bounded=False)}}
    assert "use the minimum-phase filter mu = kappa(eta), as the full-state claim states it, at gamma = 3.536" in \
        filter_part(inside)["text"]


def test_the_escalated_default_states_its_own_gamma_and_x0_inside():
    """nonlinear-spiral's default certificate carries one kappa (the alternation's): the verdict line states its
    gamma_min, and the filter part points to it as certified from x0."""
    assert cbf_part(SPIRAL_DEFAULT) == ("CBF minimum phase: certified (positive feedback; full state bounded at "
                                        "gamma = 3.856, from a region of x)")
    diverged = filter_part(SPIRAL_DEFAULT | {"validation": {"filter_from_x0": _run(bounded=False)}})["text"]
    assert "at gamma = 3.856 (certified bounded from x0" in diverged and "does not contain x0" not in diverged


def test_a_sampled_safety_violation_is_unsafe_not_unbounded():
    run = _run(safe=False, min_h=-9e-6, bounded=True, dt=0.001)
    part = filter_part(SPIRAL_LIKE | {"validation": {"filter_from_x0": run}})
    assert part["verdict"] == "UNSAFE in simulation" and "the state stayed bounded" in part["text"]
    assert "min h = -9e-06" in part["text"] and "use the minimum-phase filter" not in part["text"]


@pytest.mark.parametrize("validation", [None, {}])
def test_no_run_means_not_simulated(validation):
    assert filter_part({"verdict": "refuted", "validation": validation})["verdict"] == "not simulated"
