"""Controllers for closed-loop validation: reference, CBF safety filters, min-phase feedback.

Every controller is a function of the state. Closed-form laws are built once as sympy
expressions of x, then lowered twice: to a casadi graph (``to_casadi``, a tree walk, for the
compiled simulation) and to numpy (``sympy.lambdify`` of the parsed expression, for the scipy
reference path), so the two paths check each other. Controllers that need a QP (equality
constraints of [filter], or a CLF) expose the QP data as a casadi Function of x; the QP is solved
once per control period, exactly by active sets (certify.validation.active_set, also compiled into
the closed loop by certify.validation.qp_loop), else by Clarabel.

Controllers (paper names):

- ``reference``: pi_ref from [reference] (expressions, or LQR u = -K (x - x_e)).
- ``filter``: the designed filter. The min-norm CBF filter (eq. single-input-ex-cbf-policy,
  closed form) when [filter] adds nothing; a QP with the [filter] equalities (eq.
  linear-mimo-ex-internal); the CLF-CBF-QP (eq. clf-cbf-qp) when [filter] has a CLF.
- ``plain``: the min-norm CBF filter ignoring [filter] (the paper's "plain" comparison).
- ``baseline``: mu(x, u) = 0 (the barrier constraint always saturated, Section V-B).
- ``minphase``: mu(x, u) = kappa(eta(x)) (eq. cart-pole-min-phase-design).
- ``clf-cbf-qp``: the CLF-CBF-QP with the [filter] CLF (error if there is none).
- ``designed``: several inputs, nonlinear: the CBF-QP with certify's designed equalities in place of
  [filter] (certify.synthesis.mimo_policy; Def. 6), the filter its closed-loop certificate is about.
- ``designed-minphase``: mu(x, u) = kappa(eta(x)) with certify's designed equalities (the law the
  Monte Carlo of a designed certificate runs).

The closed-form laws divide by |L_g L_f^(r-1) h|^2; below SINGULAR_CLAMP^2 (numerically on the
singular set, e.g. theta = 0 for the cart-pole) the denominator is clamped. The simulator
reports a singular-control event whenever |L_g L_f^(r-1) h| < singular_tol (default 1e-3).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Callable

import casadi
import numpy as np
import scipy.linalg
import scipy.sparse
import sympy

from certify.analysis.casadi_lowering import to_casadi
from certify.analysis.reference import lqr_gain, reference_expressions
from certify.sos.backends import captured_output
from certify.errors import ProblemError, SolverError
from certify.analysis.normal_form import NormalForm, cascade, cbf_virtual_input, normal_form
from certify.model.problem import GAMMA, Problem

CONTROLLERS = ("reference", "filter", "plain", "baseline", "minphase", "clf-cbf-qp", "designed", "designed-minphase")
SINGULAR_TOL = 1e-3
"""Default |L_g L_f^(r-1) h| below which the simulator reports singular control (an event)."""
SINGULAR_CLAMP = 1e-9
"""|L_g L_f^(r-1) h| below which the closed-form laws clamp the denominator |LgLf|^2.

Kept tiny on purpose: near the cart-pole's theta = 0 the min-phase law is 0/0 with a finite
limit, and clamping at a visible tolerance (1e-3 was tried) weakens the law until the pole falls."""
SLACK_WEIGHT = 1e3
"""Weight of the CLF slack delta^2 in the relaxed CLF-CBF-QP (cost |u - u_ref|^2 + w delta^2)."""

# ----------------------------------------------------------------------------------------
# the compiled system: dynamics, h, eta, mu for one gamma profile


_NF_CACHE: dict[int, tuple[Problem, NormalForm]] = {}


def cached_normal_form(problem: Problem) -> NormalForm:
    """normal_form(problem), computed once per Problem object (the cart-pole takes seconds).

    A problem that differs from a cached one only in its [inputs] bounds reuses that normal form
    (certify/analysis never reads the input box; tests/validation/test_qp_loop.py checks it), as the
    report's figure of the filter with and without the bounds needs (report/input_bounds.py)."""
    hit = _NF_CACHE.get(id(problem))
    if hit is not None and hit[0] is problem:
        return hit[1]
    unbounded = replace(problem, input_bounds={}, input_polytope=())
    for cached, nf in list(_NF_CACHE.values()):
        if replace(cached, input_bounds={}, input_polytope=()) == unbounded:
            return remember_normal_form(replace(nf, problem=problem))
    return remember_normal_form(normal_form(problem))


def remember_normal_form(nf: NormalForm) -> NormalForm:
    """Put ``nf`` in the cache of ``cached_normal_form`` (the pipeline's own, so validation does not derive it again)."""
    if len(_NF_CACHE) > 32:
        _NF_CACHE.clear()
    _NF_CACHE[id(nf.problem)] = (nf.problem, nf)
    return nf


def gamma_profile(nf: NormalForm, gamma: float | None) -> tuple[sympy.Expr, ...]:
    """The gamma_1..gamma_r used in simulation.

    ``gamma=None`` keeps the problem's [cbf] profile. A number G scales the profile so that
    gamma_min = G and the ratios gamma_i/gamma_min of [cbf] are kept (the convention of
    problem-format.md for the `gamma` of kappa): [10, 10] becomes [G, G], (2, 3) becomes (G, 1.5 G).
    """
    base = nf.cascade.gamma
    if gamma is None:
        return tuple(base)
    if not (isinstance(gamma, (int, float)) and np.isfinite(gamma) and gamma > 0):
        raise ProblemError(f"--gamma must be a positive number, got {gamma!r}", where=nf.problem.source)
    scale = sympy.nsimplify(gamma) / sympy.Min(*base)
    return tuple(sympy.nsimplify(g * scale) for g in base)


@dataclass(frozen=True)
class CompiledSystem:
    """Symbolic pieces of the closed loop for one gamma profile, with casadi Functions.

    Functions (x is n x 1, u is m x 1): ``dynamics(x, u) -> xdot``, ``h(x)``, ``eta(x)``
    ((n - r) x 1), ``mu(x, u)`` (eq. barrier-constraint), ``LgLf(x)`` (1 x m), ``phi(x)`` (r x 1).
    """

    problem: Problem
    nf: NormalForm
    gamma: tuple[sympy.Expr, ...]
    k: tuple[sympy.Expr, ...]
    Gamma: tuple[float, ...]
    mu_expr: sympy.Expr
    phi_expr: tuple[sympy.Expr, ...]
    x_sx: Any
    u_sx: Any
    dynamics: casadi.Function
    h: casadi.Function
    eta: casadi.Function
    mu: casadi.Function
    LgLf: casadi.Function
    phi: casadi.Function

    @property
    def gamma_min(self) -> float:
        return float(min(self.gamma))

    def state_map(self, x) -> dict[sympy.Symbol, Any]:
        return dict(zip(self.problem.states, [x[i] for i in range(self.problem.n)]))

    def lower(self, expr: sympy.Expr, x=None, u=None) -> Any:
        """to_casadi over this system's state (and input) symbols."""
        x = self.x_sx if x is None else x
        mapping = self.state_map(x)
        if u is not None:
            mapping.update(zip(self.problem.inputs, [u[j] for j in range(self.problem.m)]))
        return to_casadi(expr, mapping)


def compile_system(problem: Problem, gamma: float | None = None, nf: NormalForm | None = None) -> CompiledSystem:
    """Build the casadi Functions of the closed loop's plant and CBF pieces for a gamma."""
    nf = nf or cached_normal_form(problem)
    rates = gamma_profile(nf, gamma)
    c = cascade(rates)
    same = tuple(rates) == tuple(nf.cascade.gamma)  # the problem's own profile: the normal form's mu, not derived again
    mu_expr = nf.mu if same else cbf_virtual_input(nf.lie_derivatives, nf.LgLf, c.k, problem.inputs)
    phi_expr = tuple(c.T * sympy.Matrix(nf.xi))
    n, m = problem.n, problem.m
    x = casadi.SX.sym("x", n)
    u = casadi.SX.sym("u", m)
    mapping = dict(zip(problem.states, [x[i] for i in range(n)]))
    mapping_u = dict(mapping, **{}) | dict(zip(problem.inputs, [u[j] for j in range(m)]))

    def vector(exprs, names=mapping):
        return casadi.vertcat(*[to_casadi(e, names) for e in exprs]) if len(exprs) else casadi.SX(0, 1)

    xdot = vector(list(problem.xdot), mapping_u)
    return CompiledSystem(
        problem=problem, nf=nf, gamma=rates, k=c.k, Gamma=tuple(float(v) for v in c.Gamma),
        mu_expr=mu_expr, phi_expr=phi_expr, x_sx=x, u_sx=u,
        dynamics=casadi.Function("dynamics", [x, u], [xdot]),
        h=casadi.Function("h", [x], [to_casadi(problem.h, mapping)]),
        eta=casadi.Function("eta", [x], [vector(list(nf.eta))]),
        mu=casadi.Function("mu", [x, u], [to_casadi(mu_expr, mapping_u)]),
        LgLf=casadi.Function("LgLf", [x], [casadi.horzcat(*[to_casadi(e, mapping) for e in nf.LgLf])]),
        phi=casadi.Function("phi", [x], [vector(list(phi_expr))]),
    )


# ----------------------------------------------------------------------------------------
# controllers


@dataclass(frozen=True)
class QPData:
    """The QP of a filter at one state: min |u - u_ref|^2 (+ w delta^2) subject to

    mu0 + a u >= 0 (barrier constraint), E u + e0 = 0 (equalities),
    LfV + LgV u + rate V <= delta (CLF; delta = 0 when hard).
    """

    u_ref: np.ndarray
    mu0: float
    a: np.ndarray
    E: np.ndarray
    e0: np.ndarray
    V: float | None
    LfV: float | None
    LgV: np.ndarray | None


@dataclass(frozen=True)
class QPOutcome:
    u: np.ndarray
    status: str  # "solved", "infeasible" (a fallback was used), "failed"
    slack: float = 0.0


@dataclass(frozen=True)
class Controller:
    """A state-feedback law u = pi(x) for the closed loop, closed form or QP.

    ``law`` (casadi, x -> u) and ``law_numpy`` (numpy, x -> u) exist for closed-form laws;
    ``qp_data`` (casadi, x -> stacked QP data) and ``solve_qp`` for QP laws. ``correction``
    (casadi, x -> scalar) is the change of mu the law asks of the input (used to tell a harmless
    visit of the singular set from a loss of authority). ``equilibrium`` is the state the
    theory predicts (x_e of an LQR reference), if known; ``eta_equilibrium`` the zero-dynamics
    equilibrium eta_e for a kappa law (Theorem 2's eta_e = 0 convention).
    """

    name: str
    description: str
    system: CompiledSystem
    law: casadi.Function | None = None
    law_numpy: Callable[[np.ndarray], np.ndarray] | None = None
    law_expr: tuple[sympy.Expr, ...] | None = None
    correction: casadi.Function | None = None
    qp_data: casadi.Function | None = None
    qp_layout: Mapping[str, tuple[int, int]] = field(default_factory=dict)
    clf_rate: float = 1.0
    clf_relaxed: bool = True
    slack_weight: float = SLACK_WEIGHT
    singular_tol: float = SINGULAR_TOL
    equilibrium: tuple[float, ...] | None = None
    eta_equilibrium: tuple[float, ...] | None = None
    kappa: sympy.Expr | None = None

    @property
    def closed_form(self) -> bool:
        return self.law is not None

    @property
    def gamma(self) -> tuple[float, ...]:
        return tuple(float(g) for g in self.system.gamma)

    def unpack(self, stacked: np.ndarray) -> QPData:
        m = self.system.problem.m
        part = {key: stacked[lo:hi] for key, (lo, hi) in self.qp_layout.items()}
        p = len(part["e0"])
        has_clf = "V" in part
        return QPData(
            u_ref=part["u_ref"], mu0=float(part["mu0"][0]), a=part["a"], E=part["E"].reshape(p, m),
            e0=part["e0"], V=float(part["V"][0]) if has_clf else None,
            LfV=float(part["LfV"][0]) if has_clf else None, LgV=part["LgV"] if has_clf else None)

    def solve_qp(self, x: np.ndarray) -> QPOutcome:
        """Solve this state's filter QP (active sets, else Clarabel: ``_solve_filter_qp``), one call per period."""
        assert self.qp_data is not None
        data = self.unpack(np.asarray(self.qp_data(x)).ravel())
        outcome = _solve_filter_qp(data, self.clf_rate, self.clf_relaxed, self.slack_weight)
        if outcome.status == "infeasible" and data.V is not None:
            # A hard CLF that conflicts with the barrier constraint: keep safety, drop the CLF.
            relaxed = QPData(data.u_ref, data.mu0, data.a, data.E, data.e0, None, None, None)
            fallback = _solve_filter_qp(relaxed, self.clf_rate, True, self.slack_weight)
            return QPOutcome(fallback.u, "infeasible" if fallback.status == "solved" else "failed")
        return outcome

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """u = pi(x) as a numpy array (Python path: numpy law or the QP of ``solve_qp``)."""
        x = np.asarray(x, dtype=float)
        if self.law_numpy is not None:
            return np.asarray(self.law_numpy(x), dtype=float).ravel()
        return self.solve_qp(x).u


def _solve_filter_qp(data: QPData, rate: float, relaxed: bool, weight: float, box=None) -> QPOutcome:
    """The filter QP; ``box`` = (low, high) adds the input bounds lo_i <= u_i <= hi_i (finite sides) as rows.

    Solved exactly by active sets (certify.validation.active_set) when a candidate passes its KKT check;
    otherwise (infeasible, degenerate, non-finite data) by Clarabel, which decides as it always did."""
    from certify.validation.active_set import active_set_filter_qp

    z, ok = active_set_filter_qp(data, rate, relaxed, weight, box)
    if ok:
        m = len(data.u_ref)
        return QPOutcome(z[:m], "solved", float(z[m]) if z.size > m else 0.0)
    return _clarabel_filter_qp(data, rate, relaxed, weight, box)


def _clarabel_filter_qp(data: QPData, rate: float, relaxed: bool, weight: float, box=None) -> QPOutcome:
    """The filter QP solved by Clarabel (the fallback of ``_solve_filter_qp``, and the reference its tests use)."""
    import clarabel

    m = len(data.u_ref)
    use_clf = data.V is not None
    slack = use_clf and relaxed
    size = m + (1 if slack else 0)
    P = np.zeros((size, size))
    P[:m, :m] = 2.0 * np.eye(m)
    q = np.zeros(size)
    q[:m] = -2.0 * data.u_ref
    if slack:
        P[m, m] = 2.0 * weight
    rows_eq, rhs_eq, rows_in, rhs_in = [], [], [], []
    for row, offset in zip(data.E, data.e0):
        rows_eq.append(np.concatenate([row, np.zeros(size - m)]))
        rhs_eq.append(-offset)
    rows_in.append(np.concatenate([-data.a, np.zeros(size - m)]))  # -a u <= mu0
    rhs_in.append(data.mu0)
    if use_clf:
        row = np.concatenate([data.LgV, [-1.0] if slack else []])
        rows_in.append(row)  # LgV u - delta <= -LfV - rate V
        rhs_in.append(-data.LfV - rate * data.V)
    for i, (low, high) in enumerate(zip(*box) if box is not None else ()):
        for sign, side in ((1.0, high), (-1.0, low)):
            if np.isfinite(side):  # sign u_i <= sign side
                rows_in.append(np.concatenate([sign * np.eye(m)[i], np.zeros(size - m)]))
                rhs_in.append(sign * side)
    A = np.array(rows_eq + rows_in, dtype=float)
    b = np.array(rhs_eq + rhs_in, dtype=float)
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(b)) and np.all(np.isfinite(q))):
        return QPOutcome(np.full(m, np.nan), "failed")
    cones = []
    if rows_eq:
        cones.append(clarabel.ZeroConeT(len(rows_eq)))
    cones.append(clarabel.NonnegativeConeT(len(rows_in)))
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = 1e-10
    settings.tol_feas = 1e-10
    log: list[str] = []  # Clarabel's prints and Rust panics never reach the terminal (certify.sos.backends)
    try:
        with captured_output(log):
            solution = clarabel.DefaultSolver(scipy.sparse.csc_matrix(np.triu(P)), q, scipy.sparse.csc_matrix(A), b,
                                              cones, settings).solve()
    except BaseException as error:  # a Rust panic is a BaseException subclass: the step's QP failed
        if isinstance(error, (KeyboardInterrupt, SystemExit)):
            raise
        return QPOutcome(np.full(m, np.nan), "failed")
    status = str(solution.status)
    z = np.array(solution.x, dtype=float)
    if status in ("Solved", "AlmostSolved"):
        return QPOutcome(z[:m], "solved", float(z[m]) if slack else 0.0)
    if "Infeasible" in status:
        return QPOutcome(np.full(m, np.nan), "infeasible")
    return QPOutcome(z[:m] if z.size else np.full(m, np.nan), "failed")


def as_kappa_expression(kappa, problem: Problem) -> sympy.Expr:
    """A kappa given through the API: a sympy expression, a number, or a string parsed safely (never sympify)."""
    from certify.model.expressions import parse_expression

    if isinstance(kappa, sympy.Basic):
        return kappa
    names = {str(s): s for s in problem.eta_symbols} | {"gamma": GAMMA} | dict(problem.parameters)
    return parse_expression(kappa, names, where="<python>", key="kappa")


def substituted_kappa(problem: Problem, system: CompiledSystem, kappa: sympy.Expr | None) -> sympy.Expr:
    """kappa(eta(x)) with gamma = gamma_min substituted (problem-format.md [feedback])."""
    kappa = problem.kappa if kappa is None else as_kappa_expression(kappa, problem)
    if kappa is None:
        raise ProblemError("the minphase controller needs a feedback kappa(eta): add [feedback] kappa = \"...\" "
                           "(over eta1.. and gamma) or pass kappa=", where=problem.source, key="feedback.kappa")
    nf = system.nf
    named = {s.name: s for s in kappa.free_symbols}
    to_x = {named[s.name]: e for s, e in zip(nf.eta_symbols, nf.eta) if s.name in named}
    if "gamma" in named:
        to_x[named["gamma"]] = sympy.nsimplify(system.gamma_min)
    to_x[GAMMA] = sympy.nsimplify(system.gamma_min)
    result = kappa.subs(to_x)
    stray = result.free_symbols - set(problem.states)
    if stray:
        raise ProblemError(f"kappa uses {', '.join(sorted(map(str, stray)))}, which are not eta1..eta{len(nf.eta)} "
                           "or gamma", where=problem.source, key="feedback.kappa")
    return result


def build_controller(problem: Problem, name: str = "filter", *, gamma: float | None = None,
                     kappa: sympy.Expr | None = None, singular_tol: float = SINGULAR_TOL,
                     slack_weight: float = SLACK_WEIGHT, system: CompiledSystem | None = None) -> Controller:
    """The controller ``name`` (one of CONTROLLERS) for ``problem`` at CBF rate ``gamma``."""
    if name not in CONTROLLERS:
        raise ProblemError(f"unknown controller '{name}' (choose one of {', '.join(CONTROLLERS)})")
    system = system or compile_system(problem, gamma)
    spec = problem.filter
    if name == "clf-cbf-qp" and spec.clf is None:
        raise ProblemError("the clf-cbf-qp controller needs a CLF: add [filter] clf = \"...\" (over the states or "
                           "eta1..)", where=problem.source, key="filter.clf")
    if name == "filter" and (spec.equalities or spec.clf is not None):
        return _qp_controller(problem, system, "filter", use_equalities=True, use_clf=spec.clf is not None,
                              singular_tol=singular_tol, slack_weight=slack_weight)
    if name == "designed":
        return _qp_controller(problem, system, "designed", use_equalities=True, use_clf=False,
                              singular_tol=singular_tol, slack_weight=slack_weight,
                              equalities=_designed_equalities(problem, system))
    if name == "clf-cbf-qp":
        return _qp_controller(problem, system, "clf-cbf-qp", use_equalities=True, use_clf=True,
                              singular_tol=singular_tol, slack_weight=slack_weight)

    u_ref, x_e = reference_expressions(problem)
    inputs = problem.inputs
    at_ref = dict(zip(inputs, u_ref))
    a = list(system.nf.LgLf)
    norm2 = sum(e**2 for e in a)
    denominator = sympy.Max(norm2, sympy.Float(SINGULAR_CLAMP) ** 2)
    mu_ref = system.mu_expr.subs(at_ref)
    eta_e = None
    used_kappa = None
    if name == "reference":
        law = tuple(u_ref)
        correction = sympy.Integer(0)
        description = "reference controller pi_ref (no filter)"
    elif name in ("filter", "plain"):
        # eq. single-input-ex-cbf-policy: u = u_ref + max(0, -mu(x, u_ref)) LgLf' / |LgLf|^2
        correction = sympy.Max(0, -mu_ref)
        law = tuple(r + correction * aj / denominator for r, aj in zip(u_ref, a))
        description = "min-norm CBF filter (closed form)" + (", [filter] terms ignored" if name == "plain"
                                                            and (spec.equalities or spec.clf) else "")
        x_e = x_e  # the filter is inactive near a strictly safe x_e
    else:
        if name == "baseline":
            target = sympy.Integer(0)
            description = "baseline: barrier constraint saturated, mu(x, u) = 0 (least-norm change of pi_ref)"
        else:
            target = substituted_kappa(problem, system, kappa)
            used_kappa = kappa if kappa is not None else problem.kappa
            description = "min-phase feedback: mu(x, u) = kappa(eta(x)) (least-norm change of pi_ref)"
            eta_e = tuple(0.0 for _ in system.nf.eta)
        correction = target - mu_ref
        equalities = _designed_equalities(problem, system) if name == "designed-minphase" else spec.equalities
        if equalities:
            # The declared policy (Def. 6): mu(x, u) = target AND the [filter] equalities E u + e0 = 0,
            # with the least change of pi_ref: u = u_ref + M'(M M')^-1 (c - M u_ref).
            zero_u = {u: 0 for u in inputs}
            M = sympy.Matrix([a] + [[sympy.diff(e, u) for u in inputs] for e in equalities])
            c = sympy.Matrix([target - system.mu_expr.subs(zero_u)] + [-e.subs(zero_u) for e in equalities])
            u_vec = sympy.Matrix(u_ref)
            law = tuple(u_vec + M.T * (M * M.T).inv() * (c - M * u_vec))
            description += (" with certify's designed equalities" if name == "designed-minphase"
                            else " with the [filter] equalities")
        else:
            law = tuple(r + correction * aj / denominator for r, aj in zip(u_ref, a))
        x_e = None
    mapping = system.state_map(system.x_sx)
    law_sx = casadi.vertcat(*[to_casadi(e, mapping) for e in law])
    numpy_law = _numpy_vector(law, problem.states)
    return Controller(
        name=name, description=description, system=system,
        law=casadi.Function(f"pi_{name.replace('-', '_')}", [system.x_sx], [law_sx]),
        law_numpy=numpy_law, law_expr=tuple(law),
        correction=casadi.Function("correction", [system.x_sx], [to_casadi(correction, mapping)]),
        singular_tol=singular_tol, equilibrium=x_e, eta_equilibrium=eta_e, kappa=used_kappa,
    )


def _numpy_vector(exprs: Sequence[sympy.Expr], states: Sequence[sympy.Symbol]) -> Callable[[np.ndarray], np.ndarray]:
    function = sympy.lambdify([list(states)], list(exprs), modules="numpy")

    def evaluate(x: np.ndarray) -> np.ndarray:
        return np.array(function(list(x)), dtype=float)

    return evaluate


_DESIGN_CACHE: dict[int, tuple[NormalForm, Any]] = {}


def _designed_equalities(problem: Problem, system: CompiledSystem) -> list[sympy.Expr]:
    """certify's designed equalities for the free input directions (error when the design does not apply).

    The design is computed once per normal form (the designed filter and its min-phase law both ask)."""
    from certify.synthesis.mimo_policy import design_policy

    nf = system.nf
    hit = _DESIGN_CACHE.get(id(nf))
    if hit is None or hit[0] is not nf:
        if len(_DESIGN_CACHE) > 32:
            _DESIGN_CACHE.clear()
        hit = _DESIGN_CACHE[id(nf)] = (nf, design_policy(nf) if nf.multi_input else "the problem has one input")
    design = hit[1]
    if isinstance(design, str):
        raise ProblemError(f"the designed filter does not apply: {design}", where=problem.source, key="system.inputs")
    return list(design.equalities)


def _qp_controller(problem: Problem, system: CompiledSystem, name: str, *, use_equalities: bool, use_clf: bool,
                   singular_tol: float, slack_weight: float, equalities: list | None = None) -> Controller:
    """A filter QP (eq. linear-mimo-ex-internal equalities, eq. clf-cbf-qp CLF) with data from casadi.

    ``equalities`` replaces the [filter] equalities (the designed filter's)."""
    spec = problem.filter
    nf = system.nf
    u_ref, x_e = reference_expressions(problem)
    zero_u = {u: 0 for u in problem.inputs}
    mu0 = system.mu_expr.subs(zero_u)
    a = list(nf.LgLf)
    designed = equalities is not None
    equalities = list(equalities) if designed else list(spec.equalities) if use_equalities else []
    E = [[sympy.diff(eq, u) for u in problem.inputs] for eq in equalities]
    e0 = [eq.subs(zero_u) for eq in equalities]
    parts: list[tuple[str, list[sympy.Expr]]] = [
        ("u_ref", list(u_ref)), ("mu0", [mu0]), ("a", a), ("E", [c for row in E for c in row]), ("e0", e0)]
    if use_clf:
        named = {s.name: s for s in spec.clf.free_symbols}
        V = spec.clf.subs({named[s.name]: e for s, e in zip(nf.eta_symbols, nf.eta) if s.name in named})
        gradient = [sympy.diff(V, s) for s in problem.states]
        LfV = sum(gi * fi for gi, fi in zip(gradient, problem.f))
        LgV = [sum(gradient[i] * problem.g[i, j] for i in range(problem.n)) for j in range(problem.m)]
        parts += [("V", [V]), ("LfV", [LfV]), ("LgV", LgV)]
    layout, stacked, offset = {}, [], 0
    mapping = system.state_map(system.x_sx)
    for key, exprs in parts:
        layout[key] = (offset, offset + len(exprs))
        offset += len(exprs)
        stacked += [to_casadi(e, mapping) for e in exprs]
    data = casadi.Function(f"qp_{name.replace('-', '_')}", [system.x_sx], [casadi.vertcat(*stacked)])
    what = []
    if equalities:
        what.append(f"{len(equalities)} equality constraint(s) " + ("designed by certify (Def. 6): " + "; ".join(
            f"{sympy.sstr(e)} = 0" for e in equalities) if designed else "of [filter]"))
    if use_clf:
        what.append(f"CLF {sympy.sstr(spec.clf)} ({'soft, slack weight %g' % slack_weight if spec.clf_relaxed else 'hard'})")
    solver = " (exact active set, Clarabel fallback) with "
    description = ("CLF-CBF-QP" if use_clf else "CBF-QP") + solver + " and ".join(what)
    return Controller(
        name=name, description=description, system=system, qp_data=data, qp_layout=layout,
        clf_rate=spec.clf_rate, clf_relaxed=spec.clf_relaxed, slack_weight=slack_weight,
        singular_tol=singular_tol, equilibrium=x_e if not use_clf and not equalities else None,
    )


def validate_x0(problem: Problem, x0: Sequence[float] | None) -> np.ndarray:
    """The initial state as floats: ``x0`` if given, else [simulation] x0, else an error."""
    if x0 is None:
        if problem.x0 is None:
            raise ProblemError("no initial state: give --x0 (one number per state) or [simulation] x0",
                               where=problem.source, key="simulation.x0")
        x0 = [float(v) for v in problem.x0]
    values = np.asarray([float(v) for v in x0], dtype=float)
    if values.shape != (problem.n,):
        raise ProblemError(f"x0 has {values.size} entries but there are {problem.n} states "
                           f"({', '.join(map(str, problem.states))})", where=problem.source, key="simulation.x0")
    if not np.all(np.isfinite(values)):
        raise ProblemError("x0 must be finite numbers", where=problem.source, key="simulation.x0")
    return values


__all__ = [
    "CONTROLLERS", "CompiledSystem", "Controller", "QPData", "QPOutcome", "build_controller", "compile_system",
    "gamma_profile", "lqr_gain", "reference_expressions", "to_casadi", "validate_x0", "SolverError",
]
