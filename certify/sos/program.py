"""SOS programs: decision polynomials, Gram cones, S-procedure sets, objective, solve.

The maths lives here (which identities and cones make up the program); the conic standard form is
assembled in :mod:`certify.sos.conic` and handed to a solver in :mod:`certify.sos.lowering`, the outcome and a-posteriori verification in
:mod:`certify.sos.result` and :mod:`certify.sos.verify`.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from numbers import Number
from typing import Any

import numpy as np

from certify.errors import CertifyError

from .basis import gram_pairs, monomials, newton_basis, sign_symmetry_classes
from .polynomial import Polynomial, _as_variables

__all__ = ["SOSProgram", "GramBlock", "GramHandle", "PutinarCertificate", "CONES", "MAX_GRAM_ENTRIES",
           "ProgramTooLarge"]

CONES = ("sos", "sdsos", "dsos")

MAX_GRAM_ENTRIES = 100_000
"""Default size guard, whatever the solver: most upper-triangle entries, over all "sos"-cone Gram
blocks, that ``solve`` accepts. Below it the guard follows the chosen solver's measured cost
(:func:`certify.sos.portfolio.size_problem`: Clarabel's and CVXOPT's memory; SCS needs little).
Override per program with ``SOSProgram(..., max_gram_entries=...)`` (then only that entry count
is checked) or by setting this module attribute."""


class ProgramTooLarge(CertifyError):
    """An SOS program above the size guard: refused before anything is compiled."""

from .handles import KIND_FREE, KIND_GRAM_ABS, KIND_GRAM_MULT, KIND_NONNEG, KIND_SCALAR, GramBlock, GramHandle  # noqa: E402,F401
@dataclass(frozen=True, eq=False)
class PutinarCertificate:
    """Handles of p - sum_i s_i g_i - sum_j l_j e_j = sigma_0 (sigma_0, s_i SOS; l_j free)."""

    sigma0: GramHandle
    multipliers: tuple[tuple[Polynomial, GramHandle], ...]
    eq_multipliers: tuple[Polynomial, ...]


@dataclass(eq=False)
class _Identity:
    """A coefficient identity ``expr == 0`` (every coefficient of expr vanishes)."""

    name: str
    kind: str  # "sos" or "equal"
    expr: Polynomial
    p: Polynomial | None = None
    ineq_terms: list[tuple[Polynomial, GramHandle]] = field(default_factory=list)
    eq_terms: list[tuple[Polynomial, Polynomial]] = field(default_factory=list)
    absorbing: GramHandle | None = None
    lhs: Polynomial | None = None
    rhs: Polynomial | None = None


class SOSProgram:
    """A sum-of-squares program over the polynomial variables ``variables``.

    ``margin`` (>= 0) is the default strict-feasibility margin: every Gram matrix is
    constrained by Q - margin*I in its cone; it is recorded in the result and the certificate.
    ``verification`` ("sound" default, or "numerical": tolerance test, not a proof) decides
    when an optimal solve is reported "feasible"; see :func:`certify.sos.verify.verify`.
    """

    def __init__(self, variables: Sequence[str], *, margin: float = 0.0, name: str = "sos", verification: str = "sound",
                 max_gram_entries: int | None = None):
        self.variables = _as_variables(variables)
        self.max_gram_entries = max_gram_entries
        if verification not in ("sound", "numerical"):
            raise CertifyError(f"verification must be 'sound' or 'numerical', got {verification!r}")
        self.verification_level = verification
        if margin < 0:
            raise CertifyError(f"margin must be >= 0, got {margin}")
        self.margin = float(margin)
        self.name = name
        self._kinds: list[np.ndarray] = []
        self._nvar = 0
        self._names: dict[str, int] = {}
        self._scalar_names: dict[int, str] = {}
        self._blocks: list[GramBlock] = []
        self._identities: list[_Identity] = []
        self._ineqs: list[tuple[str, Polynomial]] = []
        self._objective: Polynomial | None = None
        self._sense = 1.0
        self._param_names: list[str] = []
        self._param_values: list[float | None] = []
        self._compiled = None
        self._version = 0
        self.last_result = None
        self.family = None  # a ProgramFamily every solve belongs to (ProgramFamily.attach)

    # ------------------------------------------------------------------ decision variables
    def _alloc(self, count: int, kind: int) -> int:
        off = self._nvar
        self._nvar += count
        self._kinds.append(np.full(count, kind, dtype=np.int8))
        self._version += 1
        return off

    def _unique_name(self, name: str | None, prefix: str) -> str:
        base = name or f"{prefix}{len(self._names)}"
        out, k = base, 1
        while out in self._names:
            out, k = f"{base}_{k}", k + 1
        self._names[out] = len(self._names)
        return out

    @property
    def num_decision_variables(self) -> int:
        return self._nvar

    def poly(self, value) -> Polynomial:
        """Coerce a number or Polynomial to a Polynomial over the program variables."""
        if isinstance(value, Polynomial):
            if value.variables != self.variables:
                raise CertifyError(f"polynomial is in {value.variables}, the program in {self.variables}")
            if value._owner is not None and value._owner is not self:
                raise CertifyError("polynomial has decision variables of another SOS program")
            return value
        if isinstance(value, (Number, np.number)):
            return Polynomial.constant(float(value), self.variables)
        raise CertifyError(f"expected a Polynomial or number, got {type(value).__name__}")

    def scalar(self, name: str | None = None, nonneg: bool = False) -> Polynomial:
        """A scalar decision variable (degree-0 Polynomial), usable as coefficient and in the objective."""
        name = self._unique_name(name, "t")
        off = self._alloc(1, KIND_NONNEG if nonneg else KIND_SCALAR)
        self._scalar_names[off] = name
        return Polynomial(self.variables, np.zeros((1, len(self.variables)), dtype=np.int64), [0], [0], [off + 1], [1.0], self, _canonical=True)

    def parameter(self, name: str, value: float | None = None) -> Polynomial:
        """A scalar parameter theta (degree-0 Polynomial) that may multiply data, not decisions x decisions.

        Change it with :meth:`set_parameters` and re-solve without rebuilding the cvxpy problem.
        """
        if name in self._param_names:
            raise CertifyError(f"parameter {name!r} already exists")
        self._param_names.append(name)
        self._param_values.append(None if value is None else float(value))
        k = len(self._param_names)
        self._version += 1
        return Polynomial(self.variables, np.zeros((1, len(self.variables)), dtype=np.int64), [0], [k], [0], [1.0], self, _canonical=True)

    def set_parameters(self, **values: float) -> None:
        """Set parameter values by name (no rebuild: the compiled problem is reused)."""
        for name, val in values.items():
            if name not in self._param_names:
                raise CertifyError(f"unknown parameter {name!r}; known: {self._param_names}")
            self._param_values[self._param_names.index(name)] = float(val)

    @property
    def parameter_values(self) -> dict[str, float | None]:
        return dict(zip(self._param_names, self._param_values))

    def _theta(self) -> np.ndarray:
        missing = [n for n, v in zip(self._param_names, self._param_values) if v is None]
        if missing:
            raise CertifyError(f"parameters {missing} have no value; call prog.set_parameters({missing[0]}=...)")
        return np.array(self._param_values, dtype=float)

    def free_poly(self, degree_or_basis, *, min_degree: int = 0, name: str | None = None) -> Polynomial:
        """Polynomial with free coefficients over a basis: all monomials of degree min_degree..degree,
        or the given exponents (shape (N, n))."""
        basis = self._basis_arg(degree_or_basis, min_degree)
        self._unique_name(name, "free")
        off = self._alloc(basis.shape[0], KIND_FREE)
        nb = basis.shape[0]
        return Polynomial._from_entries(self.variables, basis, np.zeros(nb, dtype=np.int64), off + 1 + np.arange(nb), np.ones(nb), self)

    def sos_poly(self, degree_or_basis, cone: str = "sos", *, min_degree: int = 0, name: str | None = None, margin: float | None = None) -> tuple[Polynomial, GramHandle]:
        """SOS decision polynomial s = m' Q m with Q in ``cone``.

        ``degree_or_basis``: an even degree d (basis: monomials of degree ceil(min_degree/2)..d/2),
        or a basis of exponents (shape (N, n)). Returns (s, handle).
        """
        if isinstance(degree_or_basis, (int, np.integer)):
            basis = monomials(len(self.variables), int(degree_or_basis) // 2, (int(min_degree) + 1) // 2)
        else:
            basis = self._basis_arg(degree_or_basis, 0)
        handle = self._gram_handle([basis], cone, "multiplier", self._unique_name(name, "sos"), margin)
        return handle.poly, handle

    def _basis_arg(self, degree_or_basis, min_degree: int) -> np.ndarray:
        if isinstance(degree_or_basis, (int, np.integer)):
            return monomials(len(self.variables), int(degree_or_basis), int(min_degree))
        basis = np.asarray(degree_or_basis, dtype=np.int64)
        if basis.ndim != 2 or basis.shape[1] != len(self.variables):
            raise CertifyError(f"basis must have shape (N, {len(self.variables)}), got {basis.shape}")
        return basis

    def _gram_handle(self, bases: list[np.ndarray], cone: str, role: str, name: str, margin: float | None) -> GramHandle:
        if cone not in CONES:
            raise CertifyError(f"unknown cone {cone!r}; use one of {CONES}")
        margin = self.margin if margin is None else float(margin)
        kind = KIND_GRAM_ABS if role == "absorbing" else KIND_GRAM_MULT
        blocks, pieces = [], []
        for k, basis in enumerate(b for b in bases if b.shape[0]):
            nb = basis.shape[0]
            off = self._alloc(nb * (nb + 1) // 2, kind)
            bname = name if len(bases) == 1 else f"{name}[{k}]"
            block = GramBlock(len(self._blocks), bname, basis, cone, off, margin, role)
            self._blocks.append(block)
            blocks.append(block)
            i, j, exps = gram_pairs(basis)
            pieces.append((exps, off + 1 + np.arange(i.size), np.where(i == j, 1.0, 2.0)))
        if not pieces:
            return GramHandle(name, (), Polynomial.zero(self.variables))
        # m'Qm of every block in one canonicalisation (the entries of distinct Gram variables never merge)
        exps, dvars, vals = (np.concatenate([piece[k] for piece in pieces]) for k in range(3))
        poly = Polynomial._from_entries(self.variables, exps, np.zeros(dvars.size, dtype=np.int64), dvars, vals, self)
        return GramHandle(name, tuple(blocks), poly)

    # ------------------------------------------------------------------ constraints
    def add_sos(self, p, cone: str = "sos", *, basis=None, margin: float | None = None, name: str | None = None,
                symmetry: bool = True, sparsity: str = "none") -> GramHandle:
        """Constrain p to be SOS (in ``cone``): p - m'Qm == 0 coefficientwise, Q - margin*I in the cone.

        The basis defaults to the Newton-polytope basis of p's structural support, split into
        sign-symmetry classes (one Gram block each) when ``symmetry``. ``sparsity="term"`` splits
        each class further into the cliques of a chordal extension of its term sparsity graph
        (:mod:`certify.sos.sparsity`; a restriction: may lose feasibility); ``"correlative"`` into
        the monomials of each clique of the variables graph's chordal extension; "none" stays dense.
        ``handle.dense_sizes`` / ``[b.size for b in handle.blocks]``: block sizes before / after.
        """
        p = self.poly(p)
        name = self._unique_name(name, "sos_constraint")
        handle = self._absorbing_gram(p, cone, basis, margin, name, symmetry, sparsity)
        self._identities.append(_Identity(name, "sos", p - handle.poly, p=p, absorbing=handle))
        self._version += 1
        return handle

    def _absorbing_gram(self, q: Polynomial, cone, basis, margin, name, symmetry, sparsity="none") -> GramHandle:
        support = q.exponents
        if basis is None:
            basis = newton_basis(support)
        else:
            basis = self._basis_arg(basis, 0)
        classes = sign_symmetry_classes(support, basis) if symmetry and basis.shape[0] > 1 else [np.arange(basis.shape[0])]
        if sparsity not in ("none", "term", "correlative"):
            raise CertifyError(f"sparsity must be 'none', 'term' or 'correlative', got {sparsity!r}")
        if sparsity == "none":
            return self._gram_handle([basis[c] for c in classes], cone, "absorbing", name, margin)
        from .sparsity import correlative_sparsity_cliques, term_sparsity_cliques

        cliques = term_sparsity_cliques if sparsity == "term" else correlative_sparsity_cliques
        pieces = [basis[c][k] for c in classes for k in cliques(support, basis[c])]
        handle = self._gram_handle(pieces, cone, "absorbing", name, margin)
        return GramHandle(handle.name, handle.blocks, handle.poly, tuple(int(c.size) for c in classes if c.size))

    def add_nonneg_on(self, p, ineqs: Sequence[Any] = (), eqs: Sequence[Any] = (), multiplier_degree=None, *,
                      eq_multiplier_degree=None, cone: str = "sos", multiplier_cone: str | None = None,
                      margin: float | None = None, name: str | None = None, symmetry: bool = True,
                      sparsity: str = "none") -> PutinarCertificate:
        """Certify p >= 0 on {g_i >= 0, e_j = 0} (Putinar / S-procedure).

        Adds p - sum_i s_i g_i - sum_j l_j e_j = sigma_0 with sigma_0, s_i SOS and l_j free.
        ``multiplier_degree`` (int or one per g_i) is the degree of s_i (rounded down to even);
        default: 2*floor((D - deg g_i)/2) with D the even ceiling of max(deg p, deg g_i, deg e_j).
        ``eq_multiplier_degree`` (int or one per e_j) defaults to D - deg e_j.
        """
        p = self.poly(p)
        gs = [self.poly(g) for g in ineqs]
        es = [self.poly(e) for e in eqs]
        name = self._unique_name(name, "nonneg_on")
        dmax = max([p.degree] + [g.degree for g in gs] + [e.degree for e in es])
        dmax += dmax % 2
        mdeg = _per_item(multiplier_degree, len(gs), [dmax - g.degree for g in gs], "multiplier_degree", even=True)
        edeg = _per_item(eq_multiplier_degree, len(es), [dmax - e.degree for e in es], "eq_multiplier_degree", even=False)
        q = p
        mults, terms = [], []
        for k, (g, d) in enumerate(zip(gs, mdeg)):
            basis = monomials(len(self.variables), max(int(d), 0) // 2)
            h = self._gram_handle([basis], multiplier_cone or cone, "multiplier", self._unique_name(f"{name}.s{k}", ""), margin)
            mults.append((h.poly, h))
            terms.append((g, h))
            q = q - h.poly * g
        lterms, lpolys = [], []
        for k, (e, d) in enumerate(zip(es, edeg)):
            lj = self.free_poly(max(int(d), 0), name=f"{name}.l{k}")
            lpolys.append(lj)
            lterms.append((e, lj))
            q = q - lj * e
        sigma0 = self._absorbing_gram(q, cone, None, margin, f"{name}.sigma0", symmetry, sparsity)
        self._identities.append(_Identity(name, "sos", q - sigma0.poly, p=p, ineq_terms=terms, eq_terms=lterms, absorbing=sigma0))
        self._version += 1
        return PutinarCertificate(sigma0, tuple(mults), tuple(lpolys))

    def add_equal(self, p, q, *, name: str | None = None) -> None:
        """Coefficient identity p == q (both polynomials over the program variables)."""
        p, q = self.poly(p), self.poly(q)
        name = self._unique_name(name, "equal")
        self._identities.append(_Identity(name, "equal", p - q, lhs=p, rhs=q))
        self._version += 1

    def add_nonneg(self, expr, *, name: str | None = None) -> None:
        """Scalar linear inequality expr >= 0 (expr of degree 0, affine in decision scalars)."""
        expr = self.poly(expr)
        if expr.degree > 0:
            raise CertifyError("add_nonneg takes a degree-0 (scalar) expression; use add_sos for polynomials")
        self._ineqs.append((self._unique_name(name, "ineq"), expr))
        self._version += 1

    def add_le(self, a, b, *, name: str | None = None) -> None:
        """Scalar linear inequality a <= b."""
        self.add_nonneg(self.poly(b) - self.poly(a), name=name)

    def add_ge(self, a, b, *, name: str | None = None) -> None:
        """Scalar linear inequality a >= b."""
        self.add_nonneg(self.poly(a) - self.poly(b), name=name)

    def minimize(self, expr) -> None:
        """Objective: minimise expr (degree 0, affine in decision variables; may use parameters)."""
        self._set_objective(expr, 1.0)

    def maximize(self, expr) -> None:
        """Objective: maximise expr (degree 0, affine in decision variables; may use parameters)."""
        self._set_objective(expr, -1.0)

    def _set_objective(self, expr, sense: float) -> None:
        expr = self.poly(expr)
        if expr.degree > 0:
            raise CertifyError("the objective must be a degree-0 expression (a scalar or a coefficient)")
        self._objective, self._sense = expr, sense
        self._version += 1

    # ------------------------------------------------------------------ solving
    @property
    def kinds(self) -> np.ndarray:
        return np.concatenate(self._kinds) if self._kinds else np.zeros(0, dtype=np.int8)

    @property
    def blocks(self) -> tuple[GramBlock, ...]:
        return tuple(self._blocks)

    @property
    def gram_entries(self) -> int:
        """Upper-triangle entries of all "sos"-cone Gram blocks (what the size guard counts)."""
        return sum(b.nentries for b in self._blocks if b.cone == "sos")

    def check_size(self, choice=None) -> None:
        """Raise ProgramTooLarge when the program exceeds the size guard (for ``choice``'s solver, if given)."""
        from .lowering import available_solvers
        from .portfolio import fitting_solvers, size_problem

        entries = self.gram_entries
        largest = max((b.size for b in self._blocks if b.cone == "sos"), default=0)
        explicit = self.max_gram_entries is not None
        limit = int(self.max_gram_entries) if explicit else MAX_GRAM_ENTRIES
        if entries > limit:
            why = f"{entries} Gram entries (largest block {largest} x {largest}), above the limit of {limit}"
        elif choice is not None and not explicit:
            why = size_problem(choice)
            if why is None:
                return
        else:
            return
        alternatives = fitting_solvers(choice, available_solvers())
        raise ProgramTooLarge(
            f"SOS program {self.name!r} is too large: {why}. Try {alternatives}; add_sos(..., sparsity='term' or "
            "'correlative') to split Gram blocks when the polynomial's support is sparse; use cone='dsos' or "
            "cone='sdsos' (linear / second-order cones, much cheaper), or a lower degree (or fewer variables); "
            "raise the limit with max_gram_entries= if you mean it")

    def solve(self, time_limit: float = 60.0, solver: str = "auto", verbose: bool = False, *,
              backend: str | None = None, **solver_options):
        """Solve (assembling once; later calls with the same structure only re-apply parameters).

        ``time_limit`` (seconds) bounds the solve; hitting it gives status "unknown".
        ``solver``: "auto" (default: chosen by the program's shape, see
        :mod:`certify.sos.portfolio`; the explanation is ``result.solver_choice``), or "clarabel",
        "cvxopt" (moment form) or "scs" (first-order, verified, interior-point fallback).
        ``backend``: "clarabel" / "cvxopt" / "scs" (the solver called directly, the default) or
        "cvxpy" (through a cvxpy problem; Clarabel and SCS). ``solver_options`` are the solver's
        own settings, checked by name for Clarabel (with "auto" they select Clarabel).
        Returns an :class:`~certify.sos.result.SOSResult`.
        """
        from .lowering import compile_program
        from .portfolio import choose_solver, solve_with_portfolio

        t0 = time.perf_counter()
        theta = self._theta()
        solver = solver.lower()
        self.check_size()  # the entry limit, before anything is assembled
        comp = self._compiled
        if comp is None or comp.version != self._version:
            comp = self._compiled = compile_program(self, "clarabel", "clarabel")
            comp.solver = comp.backend = ""
        choice = choose_solver(comp.form, solver, backend, solver_options)
        self.check_size(choice)
        warm = self.family.before_solve(comp) if self.family is not None else False
        result = solve_with_portfolio(self, comp, choice, theta, time_limit=time_limit, verbose=verbose,
                                      options=solver_options, t0=t0)
        if self.family is not None:
            self.family.record(result, t0, warm)
        self.last_result = result
        return result


def _per_item(value, count: int, default: list[int], what: str, even: bool) -> list[int]:
    if value is None:
        return [d - d % 2 for d in default] if even else list(default)
    if isinstance(value, (int, np.integer)):
        return [int(value)] * count
    value = list(value)
    if len(value) != count:
        raise CertifyError(f"{what} has {len(value)} entries for {count} polynomials")
    return [int(v) for v in value]
