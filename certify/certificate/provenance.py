"""The system a certificate is about, re-derived from the problem text it carries.

The proofs of a certificate are about the zero dynamics stored next to them. ``certify check``
re-derives the normal form and the zero dynamics from ``meta.problem_text`` (with the same safe
parser as ``certify run``) and compares: the text's sha256 and name, the normal form summary, the
zero dynamics (matrices or expressions), the equilibrium and the state x_e. A certificate
relabelled to another problem, or whose zero dynamics were edited, fails here.
"""

from __future__ import annotations

import functools
import hashlib
from dataclasses import dataclass
from typing import Any

import numpy as np
import sympy

from certify.analysis.normal_form import NormalForm, normal_form
from certify.analysis.zero_dynamics import MU, ZeroDynamics, zero_dynamics
from certify.certificate.check_report import CheckReport
from certify.errors import CertifyError
from certify.model.expressions import parse_expression
from certify.model.problem import Problem, problem_from_text

TOLERANCE = 1e-9


@dataclass(frozen=True)
class Derived:
    """The problem of a certificate's text, its normal form and zero dynamics."""

    problem: Problem
    nf: NormalForm
    zd: ZeroDynamics


@functools.lru_cache(maxsize=16)
def _derive(text: str, overrides: tuple[tuple[str, float], ...]) -> Derived:
    problem = problem_from_text(text, source="<certificate meta.problem_text>", overrides=dict(overrides))
    nf = normal_form(problem)
    return Derived(problem, nf, zero_dynamics(nf))


def derive(data: dict[str, Any], report: CheckReport) -> Derived | None:
    """Re-derive the certificate's system from its problem text; None (with a failed check) if impossible."""
    meta = data.get("meta") or {}
    text = meta.get("problem_text")
    if not isinstance(text, str) or not text:
        report.add("meta.problem_text: the problem the certificate is about", False, "no problem text stored")
        return None
    sha = hashlib.sha256(text.encode()).hexdigest()
    report.add("meta.problem_sha256 is the sha256 of meta.problem_text", sha == meta.get("problem_sha256"),
               f"sha256 {sha[:12]}.., stored {str(meta.get('problem_sha256'))[:12]}..")
    overrides = meta.get("parameter_overrides") or {}
    try:
        derived = _derive(text, tuple(sorted((str(k), float(v)) for k, v in overrides.items())))  # read: checked
    except (CertifyError, ValueError, TypeError, AttributeError) as error:
        report.add("meta.problem_text parses and has a normal form", False, f"{type(error).__name__}: {error}")
        return None
    report.add("problem name matches the problem text", derived.problem.name == data.get("problem"),
               f"text: {derived.problem.name}, certificate: {data.get('problem')}")
    return derived


def same_expression(stored: str, derived: sympy.Expr, names: dict[str, sympy.Symbol]) -> bool:
    """A stored expression string equals a derived expression (textually, else symbolically)."""
    if not isinstance(stored, str):
        return False
    if stored == sympy.sstr(derived):
        return True
    try:
        value = parse_expression(stored, names, key="certificate")
    except CertifyError:
        return False
    return sympy.simplify(sympy.expand(value - derived)) == 0


def _names(nf: NormalForm) -> dict[str, sympy.Symbol]:
    names = {str(s): s for s in (*nf.states, *nf.inputs, *nf.eta_symbols, *nf.xi_symbols, *nf.phi_symbols)}
    names["mu"] = MU
    return names | dict(nf.problem.parameters)


def check_normal_form(data: dict[str, Any], derived: Derived, report: CheckReport) -> None:
    """meta.normal_form and meta.eta against the re-derived normal form."""
    nf, zd = derived.nf, derived.zd
    summary = (data.get("meta") or {}).get("normal_form") or {}
    names = _names(nf)
    numbers_ok = (summary.get("relative_degree") == nf.relative_degree
                  and _close(summary.get("gamma"), [float(g) for g in nf.cascade.gamma])
                  and _close(summary.get("k"), [float(k) for k in nf.cascade.k])
                  and _close(summary.get("Gamma"), [float(g) for g in nf.cascade.Gamma]))
    report.add("meta.normal_form: relative degree, gamma, k, Gamma re-derived from the problem text", numbers_ok,
               f"r = {nf.relative_degree}, gamma = {[float(g) for g in nf.cascade.gamma]}")
    pairs = [*zip(summary.get("xi") or [], nf.xi), *zip(summary.get("phi") or [], nf.phi),
             (summary.get("mu"), nf.mu), *zip(summary.get("zero_dynamics") or [], zd.q),
             *zip((data.get("meta") or {}).get("eta") or [], nf.eta)]
    lengths = (len(summary.get("xi") or []) == len(nf.xi) and len(summary.get("phi") or []) == len(nf.phi)
               and len(summary.get("zero_dynamics") or []) == len(zd.q)
               and len((data.get("meta") or {}).get("eta") or []) == len(nf.eta))
    report.add("meta.normal_form: xi, phi, mu, eta and the zero dynamics re-derived from the problem text",
               lengths and all(same_expression(s, d, names) for s, d in pairs), "")
    report.add("meta.eta_style: the internal coordinates' style", (data.get("meta") or {}).get("eta_style") ==
               nf.eta_style, f"{nf.eta_style}")


def check_zero_dynamics(data: dict[str, Any], derived: Derived, report: CheckReport) -> None:
    """The zero dynamics the proofs use are the problem's (matrices, or q and the manifold)."""
    nf, zd = derived.nf, derived.zd
    stored = data.get("zero_dynamics") or {}
    if stored.get("kind") == "linear":
        A, b, d = _linear_of(data, derived)
        ok = (A is not None and _close(stored.get("A"), A) and _close(stored.get("b"), b)
              and _close(stored.get("d"), d) and list(stored.get("eta") or []) == [str(s) for s in zd.eta])
        report.add("zero_dynamics: A, b, d re-derived from the problem text"
                   + (f" under the policy '{stored.get('policy')}'" if nf.multi_input else ""), ok,
                   "" if A is not None else "the problem's zero dynamics are not linear")
        return
    if stored.get("kind") == "nonlinear":
        names = _names(nf)
        q = stored.get("q") or []
        manifold = stored.get("manifold") or []
        ok = (len(q) == len(zd.q) and len(manifold) == len(zd.manifold)
              and list(stored.get("eta") or []) == [str(s) for s in zd.eta]
              and list(stored.get("leftover_states") or []) == [str(s) for s in zd.leftover]
              and all(same_expression(s, e, names) for s, e in [*zip(q, zd.q), *zip(manifold, zd.manifold)]))
        report.add("zero_dynamics: q and the manifold re-derived from the problem text", ok, "")
        return
    report.add("zero_dynamics: a known kind", False, f"kind {stored.get('kind')!r}")


def _linear_of(data: dict[str, Any], derived: Derived):
    """(A, b, d) of the problem's linear zero dynamics, under the certificate's policy for several inputs."""
    nf, zd = derived.nf, derived.zd
    if "design" in (data.get("zero_dynamics") or {}):  # nonlinear, several inputs: certify's designed policy
        from certify.certificate.designed_policy import designed_linear

        return designed_linear(data, derived)
    if zd.A_eta is None:
        return None, None, None
    if not nf.multi_input:
        return (np.array(zd.A_eta, dtype=float), np.array(zd.b_mu, dtype=float).ravel(),
                np.array(zd.d_eta, dtype=float).ravel())
    from certify.synthesis.linear import closed_loop_policies

    policy = (data.get("zero_dynamics") or {}).get("policy")
    for candidate in closed_loop_policies(nf, zd):
        if candidate.policy == policy:
            return candidate.A, candidate.b, candidate.d
    return None, None, None


def check_equilibrium(data: dict[str, Any], derived: Derived, report: CheckReport) -> None:
    """eta_e is an equilibrium of the re-derived zero dynamics under mu_e, and x_e the state there."""
    eta_e, mu_e, x_e = data.get("eta_e"), data.get("mu_e"), data.get("x_e")
    if eta_e is None or mu_e is None:
        report.add("no equilibrium stated, so no x_e", x_e is None, "")
        return
    nf, zd = derived.nf, derived.zd
    report.add("mu_e >= 0", float(mu_e) >= 0, f"mu_e = {mu_e}")
    if zd.leftover:
        report.add("x_e: not stated where the zero dynamics keep manifold states", x_e is None, "")
        return
    if (data.get("zero_dynamics") or {}).get("kind") == "linear":
        A, b, d = _linear_of(data, derived)
        if A is None:
            report.add("eta_e is an equilibrium of the re-derived zero dynamics under mu_e", False, "not linear")
            return
        residual = float(np.abs(A @ np.array(eta_e, dtype=float) + b * float(mu_e) + d).max(initial=0.0))
    elif zd.free_inputs:
        report.add("eta_e is an equilibrium of the re-derived zero dynamics under mu_e", False,
                   "the zero dynamics keep free inputs (no policy in closed form)")
        return
    else:
        values = {s: sympy.Float(v) for s, v in zip(zd.eta, eta_e)} | {MU: sympy.Float(mu_e)}
        residual = max((abs(float(q.subs(values))) for q in zd.q), default=0.0)
    report.add("eta_e is an equilibrium of the re-derived zero dynamics under mu_e", residual <= 1e-7 *
               max(1.0, float(np.abs(eta_e).max(initial=0.0))), f"max |q(eta_e, Gamma mu_e)| = {residual:.3g}")
    if x_e is not None:
        xi_values = nf.cascade.T.inv() * nf.cascade.Gamma * sympy.Float(mu_e)
        at = dict(zip(nf.xi_symbols, xi_values)) | {s: sympy.Float(v) for s, v in zip(nf.eta_symbols, eta_e)}
        try:
            expected = [float(nf.inversion.solved[s].subs(at)) for s in nf.states]
        except (KeyError, TypeError):
            expected = None
        report.add("x_e is the state at eta_e on the manifold phi = Gamma mu_e", expected is not None and
                   _close(x_e, expected), f"x_e = {x_e}")


def _close(stored, derived) -> bool:
    try:
        a, b = np.array(stored, dtype=float), np.array(derived, dtype=float)
    except (TypeError, ValueError):
        return False
    return a.shape == b.shape and bool(np.all(np.abs(a - b) <= TOLERANCE * np.maximum(1.0, np.abs(b))))
