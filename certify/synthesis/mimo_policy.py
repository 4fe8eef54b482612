"""Several inputs, nonlinear dynamics (paper Def. 6): certify's design of the free input directions.

With m >= 2 inputs the internal dynamics see u (Theorem 3), so minimum phase is a property of
the closed loop under a policy. The barrier constraint fixes one combination of the inputs
(mu(x, u) = mu); the others are free, and the tool designs them as the paper does for the linear
example (eq. linear-mimo-ex-internal), exactly and not by linearisation:

* the rows of eta' = L_f eta + L_g eta u that no input enters must already be linear in eta with
  constant coefficients (``A0``; e.g. s' = sdot for the cart-pole's eta = (s, sdot));
* each actuated row i gets the equality eta_i' = (A_des eta)_i, written in x and u as
  ``numer(eta_i' - (A_des eta)_i) = 0`` (its denominator D_i(x) > 0 is proved by its form);
  A_des = A0 - F K with F the selector of the actuated rows and K an LQR gain of (A0, F),
  rounded to rational numbers so that the Hurwitz proof is exact.

Whatever u the filter picks, if it satisfies these equalities the internal state obeys
eta' = A_des eta exactly: the closed-loop zero dynamics (Def. 6) are linear, do not depend on mu
or phi (so every mu_e >= 0 gives eta_e = 0), and a quadratic V proves them globally exponentially
stable. The filter that implements the policy is the CBF-QP with these equalities
(certify.validation.filters, controller ``designed``); it is feasible wherever the barrier row and
the equality rows are linearly independent (``joint`` states where they are not).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy

from certify.analysis.normal_form import NormalForm
from certify.analysis.zero_dynamics import ZeroDynamics
from certify.model.certificate import Certificate
from certify.synthesis import lmi
from certify.synthesis.kappa import gamma_scaling

GAIN_DIGITS = 3
"""Decimals kept of the LQR gain K: A_des is then rational and its Lyapunov LMI is checked exactly."""


@dataclass(frozen=True)
class DesignedPolicy:
    """The designed equalities (in x and u, each = 0) and the closed-loop zero dynamics eta' = A_des eta."""

    actuated_rows: tuple[int, ...]
    A: sympy.Matrix
    K: sympy.Matrix
    equalities: tuple[sympy.Expr, ...]
    denominators: tuple[sympy.Expr, ...]
    joint: sympy.Expr

    @property
    def label(self) -> str:
        texts = ", ".join(f'"{sympy.sstr(e)}"' for e in self.equalities)
        return (f"certify's design: the CBF-QP with [filter] equalities = [{texts}] (eta' = A_des eta exactly, "
                f"K = {sympy.sstr(self.K.tolist())})")

    def to_json(self) -> dict:
        return {"equalities": [sympy.sstr(e) for e in self.equalities], "actuated_rows": list(self.actuated_rows),
                "K": [[str(k) for k in row] for row in self.K.tolist()],
                "denominators": [sympy.sstr(d) for d in self.denominators], "joint": sympy.sstr(self.joint)}


def design_policy(nf: NormalForm) -> DesignedPolicy | str:
    """The designed policy of the module docstring, or the reason why it does not apply."""
    on_eta = {s: e for s, e in nf.inversion.solved.items() if not e.free_symbols - set(nf.eta_symbols)}
    eta = sympy.Matrix(list(nf.eta_symbols))
    N, inputs = len(nf.eta), list(nf.inputs)
    A0, actuated, B_rows = sympy.zeros(N, N), [], []
    for i, row in enumerate(nf.internal_x):
        B = [sympy.simplify(sympy.diff(row, u)) for u in inputs]
        if any(sympy.simplify(sympy.diff(b, u)) != 0 for b in B for u in inputs):
            return f"eta{i + 1}' is not affine in the inputs"
        if any(b != 0 for b in B):
            actuated.append(i)
            B_rows.append(B)
            continue
        linear = _linear_row(sympy.expand(row.subs(on_eta)), nf)
        if linear is None:
            return (f"eta{i + 1}' = {sympy.sstr(row)} is not actuated and not linear in eta with constant "
                    "coefficients, so no choice of the free inputs makes the zero dynamics linear")
        A0[i, :] = sympy.Matrix([linear])
    if not actuated:
        return "no input enters the internal dynamics"
    if len(actuated) > len(inputs) - 1:
        return (f"{len(actuated)} actuated internal rows but only {len(inputs) - 1} input direction(s) left free by "
                "the barrier constraint")
    K = _gain(A0, actuated)
    if K is None:
        return "(A0, F) is not stabilisable: the free inputs cannot make the internal dynamics Hurwitz"
    F = sympy.zeros(N, len(actuated))
    for j, i in enumerate(actuated):
        F[i, j] = 1
    A = A0 - F * K
    target = A * sympy.Matrix(list(nf.eta))
    equalities, denominators = [], []
    for i in actuated:
        numerator, denominator = sympy.fraction(sympy.together(nf.internal_x[i] - target[i]))
        content = _scale(sympy.expand(numerator), inputs)
        equalities.append(sympy.expand(numerator / content))
        denominators.append(sympy.expand(denominator / content))
    joint = sympy.Matrix([list(nf.LgLf), *B_rows])
    joint_det = sympy.factor(sympy.simplify((joint * joint.T).det()))
    return DesignedPolicy(tuple(actuated), A, K, tuple(equalities), tuple(denominators), joint_det)


def _scale(numerator: sympy.Expr, inputs: list) -> sympy.Expr:
    """|coefficient| of the first input whose coefficient is a number (so it reads 1 * u), else 1."""
    for u in inputs:
        coefficient = sympy.diff(numerator, u)
        if coefficient.is_number and coefficient != 0:
            return abs(coefficient)
    return sympy.Integer(1)


def _linear_row(expr: sympy.Expr, nf: NormalForm) -> list | None:
    """The constant coefficients of expr = sum_j c_j eta_j, or None."""
    eta = list(nf.eta_symbols)
    if expr.free_symbols - set(eta):
        return None
    try:
        poly = sympy.Poly(expr, *eta)
    except sympy.PolynomialError:
        return None
    if poly.total_degree() > 1 or poly.coeff_monomial(1) != 0:
        return None
    return [poly.coeff_monomial(s) for s in eta]


def _gain(A0: sympy.Matrix, actuated: list[int]) -> sympy.Matrix | None:
    """An LQR gain (Q = I, R = I) of (A0, F), rounded to GAIN_DIGITS decimals, if A0 - F K is Hurwitz."""
    import scipy.linalg

    N = A0.shape[0]
    A = np.array(A0, dtype=float)
    F = np.zeros((N, len(actuated)))
    for j, i in enumerate(actuated):
        F[i, j] = 1.0
    try:
        X = scipy.linalg.solve_continuous_are(A, F, np.eye(N), np.eye(len(actuated)))
    except (np.linalg.LinAlgError, ValueError):
        return None
    K = sympy.Matrix([[sympy.Rational(str(round(float(k), GAIN_DIGITS))) for k in row] for row in F.T @ X])
    closed = np.array(A0 - sympy.Matrix(F.astype(int)) * K, dtype=float)
    return K if np.max(np.linalg.eigvals(closed).real) < 0 else None


def positive_by_form(expr: sympy.Expr) -> bool:
    """expr > 0 everywhere, shown by its form: a positive constant plus positive multiples of even powers.

    Read as a polynomial in its generators (states, sin(theta), ...), every non-constant monomial has
    even exponents and a positive coefficient and the constant term is positive. Sound and simple
    (e.g. 1 + sin(theta)**2); a denominator of another form is not accepted.
    """
    expr = sympy.expand(expr)
    if expr.is_number:
        return bool(expr > 0)
    try:
        poly = sympy.Poly(expr, *sorted(expr.atoms(sympy.Symbol, sympy.Function), key=sympy.default_sort_key))
    except sympy.PolynomialError:
        return False
    terms = poly.terms()
    constant = dict(terms).get((0,) * len(poly.gens), 0)
    return bool(constant > 0) and all(
        c > 0 and all(p % 2 == 0 for p in monomial) for monomial, c in terms if any(monomial))


def certify_designed_policy(nf: NormalForm, zd: ZeroDynamics, say, base: dict) -> Certificate:
    """The closed-loop certificate (Def. 6) under the designed policy, or ``inconclusive`` saying why not."""
    problem = nf.problem
    design = design_policy(nf)
    declared = _declared_filter_text(nf)
    if isinstance(design, str):
        return Certificate(verdict="inconclusive", condition="closed-loop", method="none",
                           reason="several inputs with nonlinear dynamics: " + declared + "; certify's own design of "
                                  f"the free input directions does not apply: {design}", **base)
    if not all(positive_by_form(d) for d in design.denominators):
        return Certificate(verdict="inconclusive", condition="closed-loop", method="none",
                           reason="several inputs with nonlinear dynamics: " + declared + "; the designed equalities "
                                  "divide by " + ", ".join(map(sympy.sstr, design.denominators)) + ", which could not "
                                  "be shown positive", **base)
    if _declares(nf, design):
        declared = "the declared filter's [filter] equalities are these (up to constant factors), so it is this design"
    names = tuple(str(s) for s in nf.eta_symbols)
    A = np.array(design.A, dtype=float)
    say(f"{problem.name}: designed policy: {design.label}")
    V = lmi.lyapunov_lmi(A, names)
    zero_dynamics = {"kind": "linear", "eta": list(names), "A": A.tolist(), "b": [0.0] * len(names),
                     "d": [0.0] * len(names), "policy": design.label, "design": design.to_json()}
    base = {k: v for k, v in base.items() if k != "zero_dynamics"}
    if V is None:
        return Certificate(verdict="inconclusive", condition="closed-loop", method="lmi-designed-policy",
                           reason="the designed A_des is Hurwitz but its Lyapunov LMI did not pass the exact check",
                           zero_dynamics=zero_dynamics, **base)
    spectrum = ", ".join(f"{v.real:.4g}{v.imag:+.4g}i" if abs(v.imag) > 1e-12 else f"{v.real:.4g}"
                         for v in np.linalg.eigvals(A))
    reason = (f"several inputs (Def. 6): the barrier constraint fixes one input direction; certify designs the free "
              f"one(s) with the equalities {', '.join(sympy.sstr(e) + ' = 0' for e in design.equalities)}, under which "
              f"the internal state obeys eta' = A_des eta exactly, A_des = {sympy.sstr(design.A.tolist())} "
              f"(eigenvalues {spectrum}), whatever mu and phi are: the closed-loop zero dynamics have the globally "
              f"exponentially stable equilibrium eta_e = 0 for every mu_e >= 0. Deploy the CBF-QP with these equalities "
              f"(certify simulate --controller designed); it is feasible where {sympy.sstr(design.joint)} != 0 "
              f"(the barrier row and the equality rows independent). {declared[0].upper()}{declared[1:]}")
    constants = {"alpha1": V.alpha1, "alpha2": V.alpha2, "alpha3": V.alpha3, "alpha4": V.alpha4, "l_phi": 0.0,
                 "l_phi_method": "exact: under the designed equalities eta' = A_des eta does not depend on phi",
                 "l_eta": float(np.linalg.norm(A, 2)), "l_eta_method": "exact: spectral norm of A_des",
                 "theorem2_test": {"holds": True, "a4": V.alpha4, "rhs": 0.0,
                                   "note": "l_phi = 0: the closed-loop zero dynamics do not see phi"}}
    return Certificate(verdict="certified", condition="closed-loop", method="lmi-designed-policy", reason=reason,
                       mu_e=0.0, eta_e=[0.0] * len(names), x_e=None,
                       kappa={"kind": "constant", "expression": "0", "mu_e": 0.0, "holds_for_every_mu_e": True,
                              "gamma_scaling": gamma_scaling(nf)},
                       V=V.to_json(), constants=constants, zero_dynamics=zero_dynamics,
                       region={"kind": "global", "description": "all of R^N in eta (the designed closed-loop zero "
                                                                "dynamics are linear and mu-independent)"},
                       proof={"lyapunov": "A_des'P + P A_des + alpha4 I < 0 and P > 0, checked in exact rational "
                                          "arithmetic",
                              "design": "eta_i' - (A_des eta)_i = equality_i / D_i(x) for each actuated row, "
                                        "D_i > 0 by its form; the other rows equal (A_des eta)_i identically"},
                       verification={"exact_rational_check": True, "design_identity": "sympy, exact"}, **base)


def _declares(nf: NormalForm, design: DesignedPolicy) -> bool:
    """Whether the problem's [filter] equalities are the designed ones, each up to a nonzero constant (no CLF)."""
    declared = list(nf.problem.filter.equalities)
    if nf.problem.filter.clf is not None or len(declared) != len(design.equalities):
        return False
    ratios = [sympy.simplify(e / d) for e, d in zip(declared, design.equalities)]
    return all(r.is_number and r != 0 for r in ratios)


def _declared_filter_text(nf: NormalForm) -> str:
    """Why the declared filter's closed loop is not certified (with the CLF's blind spot when it has one)."""
    spec = nf.problem.filter
    if spec.clf is None:
        return "the declared filter (" + ("with [filter] equalities" if spec.equalities else "plain min-norm") + \
            ") has no certificate (checked by simulation only)"
    kind = "relaxed" if spec.clf_relaxed else "hard"
    blind = _clf_blind_spot(nf)
    return (f"the declared {kind} CLF-CBF-QP has no certificate: its policy switches between active sets of a QP "
            "whose CLF row is L_f V + L_g V u + c V <= " + ("delta" if spec.clf_relaxed else "0")
            + (f"; {blind}" if blind else "") + " (docs/limitations.md)")


def _clf_blind_spot(nf: NormalForm) -> str | None:
    """Where L_g V = 0 with L_f V + c V > 0 possible: there no u meets the CLF row (only the slack can)."""
    problem, spec = nf.problem, nf.problem.filter
    named = {s.name: s for s in spec.clf.free_symbols}
    V = spec.clf.subs({named[s.name]: e for s, e in zip(nf.eta_symbols, nf.eta) if s.name in named})
    gradient = [sympy.diff(V, x) for x in problem.states]
    LfV = sum((gi * fi for gi, fi in zip(gradient, problem.f)), sympy.Integer(0))
    LgV = [sympy.factor(sympy.simplify(sum(gradient[i] * problem.g[i, j] for i in range(problem.n))))
           for j in range(problem.m)]
    common = sympy.gcd_list([sympy.fraction(sympy.together(e))[0] for e in LgV])
    factors = [f for f in sympy.Mul.make_args(sympy.factor(common)) if f.is_Symbol and f in problem.states]
    if not factors:
        return None
    x = factors[0]
    rest = sympy.simplify((LfV + sympy.nsimplify(spec.clf_rate) * V).subs(x, 0))
    if rest == 0:
        return None
    return (f"L_g V = {sympy.sstr(LgV)} vanishes at {x} = 0, where L_f V + c V = {sympy.sstr(rest)}: there no input "
            "decreases V, so the CLF row " + ("is met only through the slack delta and V need not decrease"
                                              if spec.clf_relaxed else "is infeasible") +
            "; V is not a control Lyapunov function of the internal state")
