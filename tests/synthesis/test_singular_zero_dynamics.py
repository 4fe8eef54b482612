"""Linear zero dynamics eta' = A eta + b mu + d with a singular A (eigenvalue 0, Jordan blocks, b = 0).

Each problem file under tests/synthesis/problems/ is a relative-degree-1 system x' = u, h = x,
gamma = 1 (so h = mu on the zero-dynamics manifold) with internal states z. The truth of each is
worked out by hand in the test's docstring and checked with our own scipy integration of the
zero dynamics (never certify's simulator). Before this work every singular A_eta that was not
refuted crashed with `internal error (LinAlgError: Singular matrix)`, and the eigenvalue-0
refutations said "locally ... the state can still converge", which is false for them.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from certify.cli import main
from certify.model.problem import load_problem
from certify.synthesis.verdict import certify_problem

HERE = Path(__file__).resolve().parent / "problems"


def _run(name: str, tmp_path: Path, capsys, *, end_to_end: bool = False) -> tuple[dict, dict]:
    """The zero-dynamics certificate written to a file, then `certify check` on it.

    ``end_to_end``: through `certify run FILE --no-validation --json` (the gamma stage included,
    slower); otherwise the synthesis stage alone (``certify_problem``), which is what is tested here.
    """
    if end_to_end:
        out = tmp_path / "out"
        assert main(["run", str(HERE / f"{name}.toml"), "--out", str(out), "--no-validation", "--json", "--quiet"]) == 0
        record = json.loads(capsys.readouterr().out)
    else:
        certificate = certify_problem(load_problem(HERE / f"{name}.toml"))
        path = tmp_path / f"{name}.json"
        path.write_text(certificate.dumps())
        record = {"verdict": certificate.verdict, "condition": certificate.condition, "reason": certificate.reason,
                  "certificate": str(path)}
    certificate = json.loads(Path(record["certificate"]).read_text())
    assert main(["check", record["certificate"]]) == 0, capsys.readouterr().out
    capsys.readouterr()
    assert "can still converge" not in record["reason"]
    return record, certificate


def _saturated(certificate: dict):
    kappa = certificate["kappa"]
    assert kappa["kind"] == "saturated-linear" and kappa["origin"] == "designed"
    K, mu_e, eta_e = np.array(kappa["K"]), float(kappa["mu_e"]), np.array(kappa["eta_e"])
    return lambda eta: max(0.0, mu_e - float(K @ (eta - eta_e))), mu_e, eta_e


def _converges(flow, starts, eta_e, t_final, tol):
    for start in starts:
        run = solve_ivp(flow, (0.0, t_final), start, method="LSODA", rtol=1e-8, atol=1e-10)
        assert run.success
        assert np.linalg.norm(run.y[:, -1] - eta_e) < tol * max(1.0, np.linalg.norm(start - eta_e)), (start, run.y[:, -1])


def test_eigenvalue_zero_with_affine_term_is_certified_by_a_saturated_feedback(tmp_path, capsys):
    """z' = h/4 - 1, i.e. eta' = mu/4 - 1 (A = 0, b = 1/4, d = -1).

    By hand: an equilibrium needs mu_e/4 = 1, so mu_e = 4 and every z is one; a constant mu never
    attracts (z' = 0 or a drift), but kappa = max(0, 4 - K (z - z_e)) with K > 0 gives
    z' = max(-1, -K (z - z_e)/4): below z_e the unsaturated -K e/4 pulls up, above it z' <= 0 with
    z' = -1 once saturated, so every state converges to z_e (globally, monotonically).
    """
    record, certificate = _run("singular-affine-1d", tmp_path, capsys, end_to_end=True)  # crashed before
    assert (record["verdict"], record["condition"]) == ("certified", "positive-feedback")
    kappa, mu_e, eta_e = _saturated(certificate)
    assert mu_e == pytest.approx(4.0)
    rho, P = certificate["region"]["rho"], np.array(certificate["V"]["P"])
    radius = np.sqrt(rho / P.max())
    starts = [eta_e + s * min(radius, 200.0) for s in (-1.0, -0.3, 0.4, 1.0)]
    K = certificate["kappa"]["K"][0]
    _converges(lambda t, z: [kappa(z) / 4 - 1], [np.array(s) for s in starts], eta_e, 12 / (K / 4), 1e-3)
    # The full loop at the certified gamma_min, by hand: mu = u + gamma x, and mu = kappa_gamma(z) =
    # (gamma / gamma_1)^1 kappa(z) gives x' = kappa_gamma(z) - gamma x, z' = x/4 - 1.
    gamma, scaling = record["gamma_min"], certificate["kappa"]["gamma_scaling"]
    assert gamma is not None and scaling["power"] == 1
    s = gamma / scaling["gamma_min"]
    loop = solve_ivp(lambda t, w: [s * kappa(w[1:]) - gamma * w[0], w[0] / 4 - 1], (0, 40 / gamma), [5.0, 0.5],
                     method="LSODA", rtol=1e-9, atol=1e-11)
    assert loop.success and np.abs(loop.y).max() < 1e3
    assert np.allclose(loop.y[:, -1], [4.0, eta_e[0]], atol=1e-2)


def test_singular_two_dimensional_variant_is_certified(tmp_path, capsys):
    """z1' = h/4 - 1, z2' = z1 - z2: A = [[0, 0], [1, -1]] (eigenvalues 0, -1), b = [1/4, 0], d = [-1, 0].

    By hand: the left eigenvector of 0 is v = [1, 0] with v'b = 1/4 > 0, v'd = -1 < 0, so the only
    balancing input is mu_e = 4 and the equilibria are the line z1 = z2; with z1 converging as in
    the 1-D case, z2 follows it (a stable first-order filter of z1), so the zero dynamics converge.
    """
    record, certificate = _run("singular-affine-2d", tmp_path, capsys)
    assert (record["verdict"], record["condition"]) == ("certified", "positive-feedback")
    kappa, mu_e, eta_e = _saturated(certificate)
    assert mu_e == pytest.approx(4.0) and eta_e[0] == pytest.approx(eta_e[1], abs=1e-9)
    P, rho = np.array(certificate["V"]["P"]), certificate["region"]["rho"]
    rng = np.random.default_rng(0)
    starts = []
    for _ in range(4):
        direction = rng.normal(size=2)
        e = direction * np.sqrt(0.9 * rho / (direction @ P @ direction))
        starts.append(eta_e + e * min(1.0, 50.0 / np.linalg.norm(e)))
    slowest = min(abs(k) for k in certificate["kappa"]["K"] if abs(k) > 1e-3)
    _converges(lambda t, z: [kappa(z) / 4 - 1, z[0] - z[1]], starts, eta_e, 12 / (slowest / 4), 1e-2)
    assert "among them" not in record["reason"] and "v'd = -1 < 0" in record["reason"]


def test_jordan_block_balanced_by_h_is_certified_regionally(tmp_path, capsys):
    """z1' = z2, z2' = h/4 - 1: a Jordan block at 0 (a double integrator) with an affine term.

    By hand: v = [0, 1] (v'A = 0), v'b = 1/4, v'd = -1, so mu_e = 4 and the equilibria are z2 = 0,
    z1 arbitrary; the double integrator z1'' = (kappa - 4)/4 is stabilised by a saturated PD law
    near its equilibrium (only regionally: saturated, z2' = -1 at most).
    """
    record, certificate = _run("jordan-affine", tmp_path, capsys)
    assert (record["verdict"], record["condition"]) == ("certified", "positive-feedback")
    assert certificate["region"]["kind"] == "sublevel"
    kappa, mu_e, eta_e = _saturated(certificate)
    assert mu_e == pytest.approx(4.0) and eta_e[1] == pytest.approx(0.0, abs=1e-9)
    P, rho = np.array(certificate["V"]["P"]), certificate["region"]["rho"]
    rng = np.random.default_rng(1)
    starts = []
    for _ in range(4):
        direction = rng.normal(size=2)
        starts.append(eta_e + direction * np.sqrt(0.9 * rho / (direction @ P @ direction)))
    _converges(lambda t, z: [z[1], kappa(z) / 4 - 1], starts, eta_e, 3000.0, 1e-2)


def _under_inputs(flow, start, t_final=10.0):
    """The zero dynamics under several nonnegative inputs: 0, 5, and a feedback max(0, 3 - 2 z_last)."""
    policies = [lambda z: 0.0, lambda z: 5.0, lambda z: max(0.0, 3.0 - 2.0 * z[-1])]
    runs = []
    for mu in policies:
        run = solve_ivp(lambda t, z: flow(z, mu(z)), (0.0, t_final), start, rtol=1e-9, atol=1e-12, dense_output=True)
        assert run.success
        runs.append(run)
    return runs


def test_jordan_block_fed_by_h_is_refuted_locally_and_globally(tmp_path, capsys):
    """z1' = z2, z2' = h (A = [[0, 1], [0, 0]], b = [0, 1], d = 0).

    By hand: v = [0, 1], so z2' = mu >= 0: z2 never decreases. An equilibrium needs z2 = 0 and
    mu = 0; every neighbourhood of one contains states with z2 > 0, from which z2 stays >= z2(0) > 0
    and z1 grows at least linearly. So no equilibrium is asymptotically stable, not even locally:
    the sentence "locally ... can still converge" would be false here.
    """
    record, certificate = _run("jordan-fed-by-h", tmp_path, capsys)
    assert (record["verdict"], certificate["method"]) == ("refuted", "eigenvector-refutation")
    assert np.allclose(np.abs(certificate["proof"]["left_eigenvector"]), [0, 1])
    assert "locally or globally" in record["reason"] and "never decreases" in record["reason"]
    for run in _under_inputs(lambda z, mu: [z[1], mu], [0.0, 0.01]):
        assert np.all(np.diff(run.y[1]) >= -1e-12)  # z2 never decreases
        assert run.y[0, -1] >= 0.01 * run.t[-1] - 1e-9  # z1 grows at least like z2(0) t


def test_jordan_block_with_vb_zero_is_refuted_as_an_invariant(tmp_path, capsys):
    """z1' = z2 + h/4, z2' = 0 (b = [1/4, 0]): the left eigenvector of 0 is v = [0, 1], v'b = 0.

    By hand: z2 is constant whatever mu does, so a state with another z2 than an equilibrium's never
    reaches it: no equilibrium is asymptotically stable (locally or globally). Boundedness is not
    refuted in general (for z2 < 0, mu = -4 z2 balances z1), which the reason must not claim either.
    """
    record, certificate = _run("jordan-vb-zero", tmp_path, capsys)
    assert record["verdict"] == "refuted"
    assert certificate["proof"]["v_b"] == 0.0 and certificate["proof"]["v_d"] == 0.0
    assert "boundedness is not refuted" in record["reason"] and "locally or globally" in record["reason"]
    for run in _under_inputs(lambda z, mu: [z[1] + mu / 4, 0.0], [0.0, -0.5]):
        assert np.allclose(run.y[1], -0.5)
    balanced = solve_ivp(lambda t, z: [z[1] + max(0.0, 2.0 - (z[0] - 1.0)) / 4, 0.0], (0, 200), [0.0, -0.5], rtol=1e-9)
    assert abs(balanced.y[0, -1] - 1.0) < 1e-3  # bounded (convergent in z1) for z2 < 0: only the invariant is proved


def test_zero_b_with_a_drift_is_refuted_as_unbounded(tmp_path, capsys):
    """z' = -1 (A = 0, b = 0, d = -1): z(t) = z(0) - t whatever mu does, unbounded from every state."""
    record, certificate = _run("zero-b-drift", tmp_path, capsys)
    assert record["verdict"] == "refuted"
    assert "grows without bound from every initial state" in record["reason"]
    assert "locally as well as globally" in record["reason"]
    for run in _under_inputs(lambda z, mu: [-1.0], [0.0]):
        assert run.y[0, -1] == pytest.approx(-run.t[-1])


def test_unstable_mode_with_vb_zero_is_refuted_locally(tmp_path, capsys):
    """z1' = z1, z2' = -z2 + h: v = [1, 0] for the eigenvalue 1 and v'b = 0.

    By hand: z1(t) = z1(0) e^t whatever mu does, so every equilibrium (z1 = 0) is unstable: the
    condition fails locally too, unlike the v'b > 0 case where local convergence is not excluded.
    """
    record, certificate = _run("unstable-vb-zero", tmp_path, capsys)
    assert record["verdict"] == "refuted" and certificate["proof"]["v_b"] == 0.0
    assert "locally as well as globally" in record["reason"] and "does not exclude" not in record["reason"]
    for run in _under_inputs(lambda z, mu: [z[0], -z[1] + mu], [1e-3, 0.0]):
        assert run.y[0, -1] == pytest.approx(1e-3 * np.exp(run.t[-1]), rel=1e-5)


def test_positive_eigenvalue_with_vb_positive_keeps_the_global_scope():
    """eta' = eta + mu (bundled linear-siso-nonminphase kind): refuted globally only.

    By hand: eta_e = -mu_e < 0 for mu_e > 0 and mu = max(0, mu_e - 3 (eta - eta_e)) makes
    e' = -2 e near eta_e, so local convergence is possible and the reason must not deny it.
    """
    from certify.synthesis import lmi

    refutation = lmi.refute(np.array([[1.0]]), np.array([1.0]), np.array([0.0]))
    assert "global" in refutation.scope and "does not exclude local convergence" in refutation.scope
    run = solve_ivp(lambda t, z: [z[0] + max(0.0, 1.0 - 3.0 * (z[0] + 1.0))], (0, 20), [-0.9], rtol=1e-9)
    assert abs(run.y[0, -1] + 1.0) < 1e-6


def test_two_dimensional_left_null_space_is_refuted():
    """z1' = mu - 1, z2' = mu - 2 (A = 0 in 2-D): v = [1, -1]/sqrt(2) has v'b = 0 and v'd = 1/sqrt(2).

    By hand: (z1 - z2)' = 1 whatever mu does: z1 - z2 grows like t, no equilibrium exists.
    """
    from certify.synthesis import lmi

    refutation = lmi.refute(np.zeros((2, 2)), np.array([1.0, 1.0]), np.array([-1.0, -2.0]))
    v = np.array(refutation.left_eigenvector)
    assert abs(v @ [1.0, 1.0]) < 1e-12 and v @ [-1.0, -2.0] == pytest.approx(refutation.v_d)
    assert abs(refutation.v_d) == pytest.approx(1 / np.sqrt(2)) and "locally as well as globally" in refutation.scope
    run = solve_ivp(lambda t, z: [3.0 - 1, 3.0 - 2], (0, 5), [0.0, 0.0])
    assert run.y[0, -1] - run.y[1, -1] == pytest.approx(5.0)
