"""CBF zero dynamics eta' = q(eta, Gamma mu), mu >= 0 (paper Def. 7, eq. cbf-zero-dynamics)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import sympy

from certify.analysis.symbolic import tidy

if TYPE_CHECKING:  # the type only: normal_form builds on this module at run time
    from certify.analysis.normal_form import NormalForm

MU = sympy.Symbol("mu", real=True)
"""The CBF virtual input, a nonnegative scalar in the zero dynamics."""


@dataclass(frozen=True)
class ZeroDynamics:
    """eta' = q(eta, Gamma mu [, leftover states][, free inputs]) with mu >= 0.

    ``manifold`` lists equations (expr = 0) that the leftover states satisfy on the zero
    dynamics manifold phi = Gamma mu. For several inputs, ``eliminated_input`` is the input
    solved from mu(x, u) = mu and ``free_inputs`` the ones left in q (Def. 6's policy acts on them).
    For linear systems ``A_eta``, ``b_mu`` = B_eta Gamma, ``E_free`` and ``d_eta`` give
    eta' = A_eta eta + b_mu mu + E_free u_free + d_eta (eq. linear-case-zero).
    """

    eta: tuple[sympy.Symbol, ...]
    mu: sympy.Symbol
    q: tuple[sympy.Expr, ...]
    leftover: tuple[sympy.Symbol, ...]
    manifold: tuple[sympy.Expr, ...]
    eliminated_input: sympy.Symbol | None
    free_inputs: tuple[sympy.Symbol, ...]
    A_eta: sympy.ImmutableMatrix | None = None
    b_mu: sympy.ImmutableMatrix | None = None
    E_free: sympy.ImmutableMatrix | None = None
    d_eta: sympy.ImmutableMatrix | None = None


_CACHE: dict[int, tuple[NormalForm, ZeroDynamics]] = {}


def zero_dynamics(nf: NormalForm) -> ZeroDynamics:
    """Substitute phi = Gamma mu into the internal dynamics, and solve what the manifold fixes.

    Computed once per NormalForm object: synthesis, the gamma stage, the report and the normal form's
    JSON all ask for it, and on the cart-pole with two inputs each derivation takes seconds."""
    hit = _CACHE.get(id(nf))
    if hit is not None and hit[0] is nf:
        return hit[1]
    if len(_CACHE) > 32:
        _CACHE.clear()
    result = _derive(nf)
    _CACHE[id(nf)] = (nf, result)
    return result


def _derive(nf: NormalForm) -> ZeroDynamics:
    """The derivation behind ``zero_dynamics``: the manifold, the eliminated input (several inputs), the
    leftover states a manifold equation fixes, and for linear systems the matrices."""
    on_manifold = dict(zip(nf.phi_symbols, [g * MU for g in nf.cascade.Gamma]))
    q = [q.subs(on_manifold) for q in nf.internal]
    manifold = [tidy(e.subs(on_manifold)) for e in nf.inversion.manifold]
    leftover = list(nf.inversion.leftover)

    eliminated, free_inputs = None, tuple(nf.inputs)
    if nf.multi_input:
        to_phi = dict(zip(nf.xi_symbols, nf.cascade.T.inv() * sympy.Matrix(nf.phi_symbols)))
        mu_rhs = nf.mu.subs(nf.inversion.solved).subs(to_phi).subs(on_manifold)
        for u in nf.inputs:
            coefficient = tidy(sympy.diff(mu_rhs, u))
            if coefficient.is_number and coefficient != 0:
                value = (MU - mu_rhs.subs(u, 0)) / coefficient
                q = [expr.subs(u, value) for expr in q]
                eliminated = u
                break
        if eliminated is None:  # no input enters mu with a constant coefficient: keep mu(x, u) = mu
            manifold.append(tidy(MU - mu_rhs))
        free_inputs = tuple(u for u in nf.inputs if u != eliminated)
    else:
        free_inputs = ()

    # Leftover states that a manifold equation fixes uniquely (e.g. thetadot*sin(theta) = 0 gives
    # thetadot = 0 away from the singular set) are substituted.
    changed = True
    while changed:
        changed = False
        for index, equation in enumerate(manifold):
            for state in sorted(equation.free_symbols & set(leftover), key=str):
                try:
                    solutions = sympy.solve(equation, state)
                except (NotImplementedError, ValueError, TypeError):
                    continue
                if len(solutions) == 1 and state not in solutions[0].free_symbols:
                    value = solutions[0]
                    q = [expr.subs(state, value) for expr in q]
                    manifold = [tidy(e.subs(state, value)) for i, e in enumerate(manifold) if i != index]
                    leftover.remove(state)
                    changed = True
                    break
            if changed:
                break
    manifold = [e for e in manifold if e != 0]

    q = tuple(tidy(expr) for expr in q)
    result = dict(eta=nf.eta_symbols, mu=MU, q=q, leftover=tuple(leftover), manifold=tuple(manifold),
                  eliminated_input=eliminated, free_inputs=free_inputs)
    if nf.linear is not None and not any(set(nf.states) & e.free_symbols for e in q):
        Q = sympy.Matrix(q)
        zero = {v: 0 for v in list(nf.eta_symbols) + [MU] + list(free_inputs)}
        result.update(
            A_eta=sympy.ImmutableMatrix(Q.jacobian(nf.eta_symbols)),
            b_mu=sympy.ImmutableMatrix(Q.jacobian([MU])),
            E_free=sympy.ImmutableMatrix(Q.jacobian(free_inputs) if free_inputs else sympy.zeros(len(q), 0)),
            d_eta=sympy.ImmutableMatrix(Q.subs(zero)),
        )
    return ZeroDynamics(**result)
