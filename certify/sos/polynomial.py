"""Sparse multivariate polynomials whose coefficients are affine in decision variables.

A :class:`Polynomial` over the variables ``(x_1, ..., x_n)`` is stored as

* ``exponents``: int64 array of shape (M, n), one row per monomial (rows unique), and
* a sparse coefficient tensor in COO form, one entry ``(row, param, var, value)`` meaning
  ``value * theta_param * z_var * x**exponents[row]``, where ``theta_0 = 1`` and ``theta_k``
  (k >= 1) is a program parameter, ``z_0 = 1`` and ``z_j`` (j >= 1) is decision variable j-1
  of the owning :class:`~certify.sos.program.SOSProgram`.

So a coefficient is ``c0 + sum_k theta_k c_k + sum_j z_j (d_j + sum_k theta_k d_jk)``: affine in
the decision variables ``z`` with data that is affine in the parameters ``theta``. Products of
two decision-dependent (or two parameter-dependent) polynomials are rejected with a clear
message, so every identity stays linear in ``z`` and DPP-compliant in ``theta``.

Polynomials are immutable; all operations are vectorised numpy on the COO arrays.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from numbers import Number
from typing import Any

import numpy as np

from certify.errors import CertifyError

from .canonical import _canonicalize_by_key, monomial_keys, unique_rows  # noqa: F401 (re-exported)
from .canonical import canonicalize as _canonicalize
from .sympy_terms import _expanded_terms, number_to_float, product_terms  # noqa: F401 (_expanded_terms re-exported)

__all__ = ["Polynomial", "unique_rows", "monomial_keys"]


def _as_variables(variables: Iterable[Any]) -> tuple[str, ...]:
    """The variable names as a tuple of distinct strings (CertifyError otherwise)."""
    hit = _CHECKED.get(variables) if type(variables) is tuple else None  # only tuples of str are stored
    if hit is not None:
        return hit
    names = tuple(str(v) for v in variables)
    if len(set(names)) != len(names):
        raise CertifyError(f"polynomial variables must be distinct, got {names}")
    if names == variables and len(_CHECKED) < 1024:
        _CHECKED[names] = names
    return names


_CHECKED: dict[tuple[str, ...], tuple[str, ...]] = {}
"""Variable tuples already checked (every polynomial operation of a program passes the same one)."""


class Polynomial:
    """Immutable sparse polynomial with coefficients affine in decision variables.

    Build with :meth:`variable`, :meth:`constant`, :meth:`from_terms`, :meth:`from_sympy`, or
    from an :class:`~certify.sos.program.SOSProgram` (``free_poly``, ``sos_poly``, ``scalar``,
    ``parameter``). Supports ``+ - *`` with numbers and polynomials, ``**`` (int >= 0),
    division by numbers, :meth:`diff`, :meth:`gradient`, :meth:`subs`, :meth:`evaluate`.
    """

    __slots__ = ("variables", "exponents", "_r", "_p", "_v", "_c", "_owner", "_decision", "_parameters")

    def __init__(self, variables, exponents, rows, params, dvars, values, owner=None, *, _canonical=False):
        variables = tuple(variables)
        n = len(variables)
        exponents = np.asarray(exponents, dtype=np.int64).reshape(-1, n)
        rows = np.asarray(rows, dtype=np.int64).reshape(-1)
        params = np.asarray(params, dtype=np.int64).reshape(-1)
        dvars = np.asarray(dvars, dtype=np.int64).reshape(-1)
        values = np.asarray(values, dtype=float).reshape(-1)
        if not _canonical:
            exponents, rows, params, dvars, values = _canonicalize(exponents[rows], params, dvars, values)
        self._set(variables, exponents, rows, params, dvars, values, owner)

    def _set(self, variables, exponents, rows, params, dvars, values, owner) -> None:
        self.variables: tuple[str, ...] = variables
        self.exponents = exponents
        self._r, self._p, self._v, self._c = rows, params, dvars, values
        self._decision = np.count_nonzero(dvars) > 0
        self._parameters = np.count_nonzero(params) > 0
        self._owner = owner if (self._decision or self._parameters) else None
        for a in (exponents, rows, params, dvars, values):
            a.setflags(write=False)

    # ------------------------------------------------------------------ construction
    @classmethod
    def _make(cls, variables: tuple[str, ...], exponents, rows, params, dvars, values, owner=None) -> Polynomial:
        """From canonical arrays that already have their dtypes and shapes (int64 (M, n), (E,) x 3, float (E,)):
        no conversion, no sort. Why: a small program builds dozens of polynomials and __init__'s ten array
        conversions were a third of each one's cost."""
        self = object.__new__(cls)
        self._set(variables, exponents, rows, params, dvars, values, owner)
        return self

    @classmethod
    def _from_entries(cls, variables, entry_exps, params, dvars, values, owner=None) -> Polynomial:
        """Build from per-entry exponents (shape (E, n)) and entry arrays (shape (E,))."""
        e, r, p, v, c = _canonicalize(entry_exps, params, dvars, values)
        return cls._make(tuple(variables), e, r, p, v, c, owner)

    @classmethod
    def zero(cls, variables: Sequence[str]) -> Polynomial:
        variables = _as_variables(variables)
        z = np.zeros(0, dtype=np.int64)
        return cls._make(variables, np.zeros((0, len(variables)), dtype=np.int64), z, z, z, np.zeros(0))

    @classmethod
    def constant(cls, c: float, variables: Sequence[str]) -> Polynomial:
        """The constant polynomial ``c`` in ``variables``."""
        variables = _as_variables(variables)
        c = float(c)
        if c == 0.0:
            return cls.zero(variables)
        z = np.zeros(1, dtype=np.int64)  # one monomial, one entry: canonical as it stands
        return cls._make(variables, np.zeros((1, len(variables)), dtype=np.int64), z, z, z, np.array([c]))

    @classmethod
    def variable(cls, name: str, variables: Sequence[str]) -> Polynomial:
        """The polynomial ``x_name`` in ``variables`` (``name`` must be one of them)."""
        variables = _as_variables(variables)
        if name not in variables:
            raise CertifyError(f"variable {name!r} is not one of {variables}")
        e = np.zeros((1, len(variables)), dtype=np.int64)
        e[0, variables.index(name)] = 1
        z = np.zeros(1, dtype=np.int64)
        return cls._make(variables, e, z, z, z, np.ones(1))

    @classmethod
    def variables_of(cls, variables: Sequence[str]) -> tuple[Polynomial, ...]:
        """All coordinate polynomials ``(x_1, ..., x_n)``."""
        variables = _as_variables(variables)
        return tuple(cls.variable(v, variables) for v in variables)

    @classmethod
    def from_terms(cls, exponents, coefficients, variables: Sequence[str]) -> Polynomial:
        """Numeric polynomial sum_i coefficients[i] * x**exponents[i]; exponents shape (M, n)."""
        variables = _as_variables(variables)
        exps = np.asarray(exponents, dtype=np.int64).reshape(-1, len(variables))
        coefs = np.asarray(coefficients, dtype=float).reshape(-1)
        if exps.shape[0] != coefs.shape[0]:
            raise CertifyError(f"{exps.shape[0]} exponent rows but {coefs.shape[0]} coefficients")
        if (exps < 0).any():
            raise CertifyError("exponents must be nonnegative integers")
        z = np.zeros(len(coefs), dtype=np.int64)
        return cls._from_entries(variables, exps, z, z, coefs)

    @classmethod
    def from_sympy(cls, expr, variables: Sequence[Any]) -> Polynomial:
        """Numeric polynomial from a sympy expression polynomial in ``variables`` (Symbols or names)."""
        import sympy

        from sympy.polys.polyutils import dict_from_expr

        syms = [v if isinstance(v, sympy.Symbol) else sympy.Symbol(str(v)) for v in variables]
        try:
            if not isinstance(expr, sympy.Basic):  # numbers only: strings are never parsed here
                expr = sympy.Float(float(expr))
            terms = _expanded_terms(expr, syms)
            if terms is None:
                terms = product_terms(expr, syms)
            if terms is None:
                # dict_from_expr: the monomial -> coefficient map without constructing a coefficient domain
                # (sympy.Poly would build a RealField, i.e. a fresh mpmath context, for every float input).
                terms, _ = dict_from_expr(expr, gens=tuple(syms))
        except sympy.PolynomialError as exc:
            raise CertifyError(f"expression {expr} is not a polynomial in {syms}: {exc}") from exc
        exps = [list(m) for m in terms]
        try:
            coefs = [number_to_float(c) for c in terms.values()]
        except TypeError as exc:
            free = sorted({str(s) for c in terms.values() for s in getattr(c, "free_symbols", ())})
            raise CertifyError(
                f"expression {expr} has non-numeric coefficients (symbols {free or 'other than the variables'}); "
                "substitute numbers or use program parameters"
            ) from exc
        names = [s.name if type(s) is sympy.Symbol else str(s) for s in syms]  # str() runs sympy's printer: 13 us each
        return cls.from_terms(np.array(exps, dtype=np.int64).reshape(-1, len(syms)), coefs, names)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], variables: Sequence[str] | None = None) -> Polynomial:
        """Inverse of :meth:`to_dict` (numeric polynomials only)."""
        variables = data.get("variables", variables)
        if variables is None:
            raise CertifyError("polynomial dict has no 'variables'")
        return cls.from_terms(np.array(data["exponents"], dtype=np.int64).reshape(-1, len(variables)), data["coefficients"], variables)

    # ------------------------------------------------------------------ properties
    @property
    def nvars(self) -> int:
        return len(self.variables)

    @property
    def degree(self) -> int:
        """Total degree (0 for constant and zero polynomials)."""
        return int(self.exponents.sum(axis=1).max(initial=0))

    @property
    def nterms(self) -> int:
        return int(self.exponents.shape[0])

    @property
    def has_decision(self) -> bool:
        """True when some coefficient depends on a decision variable."""
        return self._decision

    @property
    def has_parameters(self) -> bool:
        return self._parameters

    @property
    def is_numeric(self) -> bool:
        return not (self.has_decision or self.has_parameters)

    @property
    def coefficients(self) -> np.ndarray:
        """Numeric coefficients, shape (M,), aligned with ``exponents``."""
        self._require_numeric("coefficients")
        out = np.zeros(self.nterms)
        np.add.at(out, self._r, self._c)
        return out

    def _require_numeric(self, what: str) -> None:
        if self.has_decision:
            raise CertifyError(f"{what}: polynomial has decision-variable coefficients; use result.value(p) first")
        if self.has_parameters:
            raise CertifyError(f"{what}: polynomial has parameter coefficients; use prog.parameter_value(p) or result.value(p) first")

    def entries(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """COO coefficient tensor (row, param, var, value), each shape (E,)."""
        return self._r, self._p, self._v, self._c

    # ------------------------------------------------------------------ arithmetic
    def _coerce(self, other) -> Polynomial:
        if isinstance(other, Polynomial):
            if other.variables != self.variables:
                raise CertifyError(
                    f"polynomials in different variables {self.variables} and {other.variables}; "
                    "build both over the same variable tuple"
                )
            if self._owner is not None and other._owner is not None and self._owner is not other._owner:
                raise CertifyError("polynomials with decision variables of two different SOS programs cannot be combined")
            return other
        if isinstance(other, (Number, np.number)) and not isinstance(other, complex):
            return Polynomial.constant(float(other), self.variables)
        raise TypeError(f"cannot combine Polynomial with {type(other).__name__}")

    def __add__(self, other) -> Polynomial:
        other = self._coerce(other)
        if other._c.size == 0:  # adding the zero polynomial (add_equal(p, 0), sums that start at 0)
            return self
        if self._c.size == 0:
            return other
        owner = self._owner or other._owner
        exps = np.concatenate([self.exponents[self._r], other.exponents[other._r]])
        return Polynomial._from_entries(
            self.variables, exps, np.concatenate([self._p, other._p]), np.concatenate([self._v, other._v]),
            np.concatenate([self._c, other._c]), owner,
        )

    __radd__ = __add__

    def __neg__(self) -> Polynomial:
        return Polynomial._make(self.variables, self.exponents, self._r, self._p, self._v, -self._c, self._owner)

    def __pos__(self) -> Polynomial:
        return self

    def __sub__(self, other) -> Polynomial:
        other = self._coerce(other)
        return self if other._c.size == 0 else self + (-other)

    def __rsub__(self, other) -> Polynomial:
        return self._coerce(other) + (-self)

    def __mul__(self, other) -> Polynomial:
        if isinstance(other, (Number, np.number)) and not isinstance(other, (Polynomial, complex)):
            s = float(other)
            if s == 0.0:
                return Polynomial.zero(self.variables)
            return Polynomial._make(self.variables, self.exponents, self._r, self._p, self._v, self._c * s, self._owner)
        other = self._coerce(other)
        if self.has_decision and other.has_decision:
            raise CertifyError(
                "product of two polynomials that both have decision-variable coefficients is not affine "
                "(decision x decision); fix one factor (e.g. bisect on it with prog.parameter) or use an S-procedure multiplier"
            )
        if self.has_parameters and other.has_parameters:
            raise CertifyError(
                "product of two parameter-dependent polynomials is not affine in the parameters; declare the "
                "product as its own parameter (e.g. theta2 = gamma**2)"
            )
        na, nb = self._c.size, other._c.size
        if na == 0 or nb == 0:
            return Polynomial.zero(self.variables)
        # Every entry of self times every entry of other (self's entry outer, other's inner), by broadcasting.
        ea, eb = self.exponents[self._r], other.exponents[other._r]
        exps = (ea[:, None, :] + eb[None, :, :]).reshape(na * nb, -1)
        return Polynomial._from_entries(
            self.variables, exps, np.add.outer(self._p, other._p).ravel(), np.add.outer(self._v, other._v).ravel(),
            np.multiply.outer(self._c, other._c).ravel(), self._owner or other._owner,
        )

    __rmul__ = __mul__

    def __truediv__(self, other) -> Polynomial:
        if isinstance(other, (Number, np.number)) and not isinstance(other, complex):
            return self * (1.0 / float(other))
        raise TypeError("polynomials can only be divided by numbers")

    def __pow__(self, k: int) -> Polynomial:
        if not isinstance(k, (int, np.integer)) or k < 0:
            raise CertifyError(f"polynomial powers must be integers >= 0, got {k!r}")
        if k >= 2 and self.has_decision:
            raise CertifyError("power >= 2 of a polynomial with decision-variable coefficients is not affine")
        if k >= 2 and self.has_parameters:
            raise CertifyError("power >= 2 of a parameter-dependent polynomial is not affine in the parameters")
        if k == 0:
            return Polynomial.constant(1.0, self.variables)
        result, base = None, self
        while k:
            if k & 1:
                result = base if result is None else result * base
            k >>= 1
            if k:
                base = base * base
        return result

    # ------------------------------------------------------------------ calculus & substitution
    def _var_index(self, var) -> int:
        if isinstance(var, Polynomial):
            nz = np.flatnonzero(var.exponents.sum(axis=0))
            if var.nterms != 1 or nz.size != 1 or var.exponents[0, nz[0]] != 1:
                raise CertifyError("expected a coordinate polynomial such as Polynomial.variable('x', vars)")
            return int(nz[0])
        if isinstance(var, (int, np.integer)):
            return int(var)
        name = str(var)
        if name not in self.variables:
            raise CertifyError(f"variable {name!r} is not one of {self.variables}")
        return self.variables.index(name)

    def diff(self, var) -> Polynomial:
        """Partial derivative d/d``var`` (name, index, or coordinate Polynomial)."""
        i = self._var_index(var)
        # Canonical without re-sorting: lowering e_i by one on every monomial with e_i > 0 is injective and
        # keeps their lexicographic order, the entries of a monomial stay as they were, and a * c != 0.
        a = self.exponents[:, i]
        kept = a > 0
        keep = kept[self._r]
        exps = self.exponents[kept]
        exps[:, i] -= 1
        r = self._r[keep]
        return Polynomial._make(self.variables, exps, (np.cumsum(kept) - 1)[r], self._p[keep], self._v[keep],
                                self._c[keep] * a[r], self._owner)

    def gradient(self) -> tuple[Polynomial, ...]:
        """(dp/dx_1, ..., dp/dx_n)."""
        return tuple(self.diff(i) for i in range(self.nvars))

    def jacobian(self) -> tuple[Polynomial, ...]:
        """Jacobian of the scalar polynomial: the 1 x n row, returned as the gradient tuple."""
        return self.gradient()

    def subs(self, mapping: Mapping[Any, Any]) -> Polynomial:
        """Substitute polynomials (or numbers) for variables: ``p.subs({'x': q, 'y': 2.0})``.

        Keys are names or coordinate polynomials. The result lives in the variables of the
        substituted polynomials (all must share one tuple), followed by any remaining variables
        of ``self`` not in that tuple; if only numbers are substituted it keeps ``self.variables``.
        """
        idx_map: dict[int, Any] = {self._var_index(k): v for k, v in mapping.items()}
        if not any(isinstance(v, Polynomial) for v in idx_map.values()):
            return self._subs_numbers(idx_map)
        targets = {v.variables for v in idx_map.values() if isinstance(v, Polynomial)}
        if len(targets) > 1:
            raise CertifyError(f"substituted polynomials use different variable tuples {sorted(targets)}")
        new_vars = targets.pop() if targets else self.variables
        remaining = [self.variables[i] for i in range(self.nvars) if i not in idx_map]
        new_vars = tuple(new_vars) + tuple(v for v in remaining if v not in new_vars)
        images: list[Polynomial] = []
        for i, name in enumerate(self.variables):
            img = idx_map.get(i)
            if img is None:
                images.append(Polynomial.variable(name, new_vars))
            elif isinstance(img, Polynomial):
                images.append(img if img.variables == new_vars else img._extend(new_vars))
            else:
                images.append(Polynomial.constant(float(img), new_vars))
        if self.nterms == 0:
            return Polynomial.zero(new_vars)
        maxdeg = self.exponents.max(axis=0)
        powers = []
        for i in range(self.nvars):
            pw = [Polynomial.constant(1.0, new_vars)]
            for _ in range(int(maxdeg[i])):
                pw.append(pw[-1] * images[i])
            powers.append(pw)
        # Coefficient of each monomial as a degree-0 polynomial, then multiply by the image monomial.
        pieces = []
        zero_row = np.zeros((1, len(new_vars)), dtype=np.int64)
        for m in range(self.nterms):
            sel = self._r == m
            coef = Polynomial._from_entries(new_vars, np.repeat(zero_row, int(sel.sum()), axis=0), self._p[sel], self._v[sel], self._c[sel], self._owner)
            term = coef
            for i in np.flatnonzero(self.exponents[m]):
                term = term * powers[i][int(self.exponents[m, i])]
            pieces.append(term)
        return Polynomial.sum(pieces, new_vars)

    def _subs_numbers(self, idx_map: dict[int, Any]) -> Polynomial:
        """:meth:`subs` with numbers only: every entry scaled by prod_i value_i ** e_i, those exponents set to 0
        (one canonicalisation, where the general path multiplies polynomials monomial by monomial)."""
        if not self.exponents[:, list(idx_map)].any():  # no monomial has those variables: p itself (x**0 = 1)
            return self
        exps = self.exponents[self._r].copy()
        scale = np.ones(exps.shape[0])
        for i, value in idx_map.items():
            scale *= float(value) ** exps[:, i]
            exps[:, i] = 0
        return Polynomial._from_entries(self.variables, exps, self._p, self._v, self._c * scale, self._owner)

    def _extend(self, new_vars: tuple[str, ...]) -> Polynomial:
        """Same polynomial expressed in a superset of variables ``new_vars``."""
        missing = [v for v in self.variables if v not in new_vars]
        if missing:
            raise CertifyError(f"variables {missing} are not in {new_vars}")
        exps = np.zeros((self.nterms, len(new_vars)), dtype=np.int64)
        for i, v in enumerate(self.variables):
            exps[:, new_vars.index(v)] = self.exponents[:, i]
        return Polynomial._from_entries(new_vars, exps[self._r], self._p, self._v, self._c, self._owner)

    def in_variables(self, new_vars: Sequence[str]) -> Polynomial:
        """Re-express in a superset (or reordering) of the variables."""
        return self._extend(_as_variables(new_vars))

    @staticmethod
    def sum(polys: Iterable[Polynomial], variables: Sequence[str]) -> Polynomial:
        """Sum of many polynomials in one canonicalisation (faster than repeated +)."""
        polys = list(polys)
        variables = _as_variables(variables)
        if not polys:
            return Polynomial.zero(variables)
        owners = {id(p._owner): p._owner for p in polys if p._owner is not None}
        if len(owners) > 1:
            raise CertifyError("polynomials with decision variables of two different SOS programs cannot be combined")
        for p in polys:
            if p.variables != variables:
                raise CertifyError(f"polynomials in different variables {p.variables} and {variables}")
        return Polynomial._from_entries(
            variables,
            np.concatenate([p.exponents[p._r] for p in polys]),
            np.concatenate([p._p for p in polys]),
            np.concatenate([p._v for p in polys]),
            np.concatenate([p._c for p in polys]),
            next(iter(owners.values()), None),
        )

    # ------------------------------------------------------------------ numeric use
    def evaluate(self, points) -> np.ndarray | float:
        """Values at ``points`` of shape (N, nvars) -> shape (N,); a single point (nvars,) -> float."""
        self._require_numeric("evaluate")
        pts = np.asarray(points, dtype=float)
        single = pts.ndim == 1
        pts = np.atleast_2d(pts)
        if pts.shape[1] != self.nvars:
            raise CertifyError(f"points have {pts.shape[1]} columns, polynomial has {self.nvars} variables {self.variables}")
        mons = np.ones((pts.shape[0], self.nterms))
        for i in range(self.nvars):
            col = self.exponents[:, i]
            if col.any():  # a table of powers by repeated multiplication: float ** int64 arrays cost ~25x more
                powers = np.cumprod(np.repeat(pts[:, i : i + 1], int(col.max()), axis=1), axis=1)
                mons *= np.hstack([np.ones((pts.shape[0], 1)), powers])[:, col]
        out = mons @ self.coefficients
        return float(out[0]) if single else out

    __call__ = evaluate

    def numeric(self, decision_values: np.ndarray | None = None, parameter_values: np.ndarray | None = None) -> Polynomial:
        """Numeric polynomial after fixing decision values z (shape (D,)) and parameters theta (shape (K,))."""
        if self.is_numeric:  # no decision, no parameter entry: canonical as it stands, and immutable
            return self
        exps, coefficients = self.numeric_terms(decision_values, parameter_values)
        z0 = np.zeros(coefficients.size, dtype=np.int64)
        return Polynomial._make(self.variables, exps, np.arange(coefficients.size), z0, z0, coefficients)

    def numeric_terms(self, decision_values: np.ndarray | None = None,
                      parameter_values: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(exponents (M, n), coefficients (M,)) of :meth:`numeric`'s polynomial, without building it (a
        certificate stores only these two arrays: certify.sos.result.certificate)."""
        if self.is_numeric:
            return self.exponents, self.coefficients
        v = self._c.copy()
        if np.count_nonzero(self._v):
            if decision_values is None:
                raise CertifyError("polynomial has decision-variable coefficients; pass decision values")
            z = np.concatenate([[1.0], np.asarray(decision_values, dtype=float)])
            v = v * z[self._v]
        if np.count_nonzero(self._p):
            if parameter_values is None:
                raise CertifyError("polynomial has parameter coefficients; pass parameter values")
            th = np.concatenate([[1.0], np.asarray(parameter_values, dtype=float)])
            v = v * th[self._p]
        # The entries are sorted by monomial already: sum each monomial's run (np.add.reduceat, after dropping
        # zeros, as the canonicalisation does), with no re-sort of what is canonical.
        keep = v != 0.0
        rows, v = (self._r, v) if keep.all() else (self._r[keep], v[keep])
        if v.size == 0:
            return np.zeros((0, self.nvars), dtype=np.int64), np.zeros(0)
        new = np.empty(rows.size, dtype=bool)
        new[0] = True
        np.not_equal(rows[1:], rows[:-1], out=new[1:])
        starts = np.flatnonzero(new)
        sums = np.add.reduceat(v, starts)
        nz = sums != 0.0
        return self.exponents[rows[starts][nz]], sums[nz]

    def value(self, result) -> Polynomial | float:
        """Numeric value in a solved program: ``result.value(self)``."""
        return result.value(self)

    def to_sympy(self, symbols: Sequence[Any] | None = None):
        """sympy expression (numeric polynomials only); ``symbols`` default to Symbols named like the variables."""
        import sympy

        self._require_numeric("to_sympy")
        syms = [sympy.Symbol(v) for v in self.variables] if symbols is None else list(symbols)
        if len(syms) != self.nvars:
            raise CertifyError(f"need {self.nvars} symbols, got {len(syms)}")
        terms = []
        for e, c in zip(self.exponents, self.coefficients):
            terms.append(sympy.Float(c) * sympy.Mul(*[s**int(k) for s, k in zip(syms, e) if k]))
        return sympy.Add(*terms)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready dict {'variables', 'exponents', 'coefficients'} (numeric only)."""
        return {
            "variables": list(self.variables),
            "exponents": self.exponents.tolist(),
            "coefficients": [float(c) for c in self.coefficients],
        }

    def max_abs_coefficient(self) -> float:
        return float(np.abs(self.coefficients).max(initial=0.0))

    def support(self) -> np.ndarray:
        """Exponents (shape (M, n)) of monomials with any structurally nonzero coefficient."""
        return self.exponents

    def __repr__(self) -> str:
        if self.is_numeric:
            if self.nterms == 0:
                return "Polynomial(0)"
            return f"Polynomial({self.to_sympy()})"
        return f"Polynomial(<{self.nterms} monomials in {self.variables}, decision={self.has_decision}, parameters={self.has_parameters}>)"
