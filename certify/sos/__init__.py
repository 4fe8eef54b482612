"""certify.sos: a fast, self-checking sum-of-squares engine (knows nothing about CBFs).

Takes polynomials and SOS / DSOS / SDSOS constraints (Putinar multipliers, parameters); gives solved,
soundly verified results and plain certificate data that ``verify`` re-checks without a solver.

Polynomials (:class:`Polynomial`, immutable): exponents (M, n) + a sparse COO coefficient
tensor whose entries are affine in decision variables z (D,) with data affine in parameters
theta (K,). ``+ - *``, ``**``, ``diff``, ``gradient``/``jacobian``, ``subs``, ``evaluate``
(points (N, n) -> (N,)), ``from_sympy``/``to_sympy``. decision x decision raises CertifyError.

Programs::

    prog = SOSProgram(("x", "y"), margin=0.0, verification="sound")
    x, y = Polynomial.variables_of(prog.variables)
    g = prog.scalar("gamma")                      # degree-0 decision Polynomial
    h = prog.add_sos(p - g, cone="sos")           # Newton + sign-symmetry basis, Gram handle
    prog.add_nonneg_on(q, ineqs=[1 - x**2], eqs=[], multiplier_degree=2)   # Putinar
    s, hs = prog.sos_poly(4, cone="sdsos"); c = prog.free_poly(3)
    th = prog.parameter("theta", 1.0)             # multiplies data, re-solve without rebuild
    prog.maximize(g); r = prog.solve(time_limit=60)  # solver="auto": chosen by shape, r.solver_choice says why
    r.status in {"feasible", "infeasible", "unknown"}; r.value(g); r.verification
    verify(r.certificate_data())                  # solver-free re-check
    prog.set_parameters(theta=2.0); prog.solve()  # re-uses the assembled conic form
    fam = ProgramFamily(prog); fam.solve(theta=3.0)  # a sequence: SCS warm-started, fam.timings()

Lowering: ONE sparse equality (A_0 + sum_k theta_k A_k) z + b(theta) == 0 for every
coefficient identity, one stacked inequality, one PSD constraint per Gram block of size >= 3,
one vectorised SOC for all 2x2 SOS blocks and SDSOS pairs. Solvers (:mod:`certify.sos.portfolio`):
Clarabel for small blocks, CVXOPT on the moment form, SCS (first-order, verified, interior-point
fallback) for large ones; ``solver=`` overrides ("sdpa": optional sdpa-python, in a child process).
Gram rows the identities force to zero are removed first (:mod:`certify.sos.facial`).

Verification (see :mod:`certify.sos.verify`): residual r of each identity is absorbed into its
Gram matrix as E with ||E||_F <= N max|r|; accepted iff lambda_min(Q) - 10 N u ||Q||_F > ||E||_F
(Löfberg 2009). "feasible" means solver optimal AND this check passed on the exported numbers.
Exact certificates (see :mod:`certify.sos.exact`): ``r.exact_certificate()`` rounds the solution to
rationals, projects it exactly onto the identities and proves every Gram PSD by an exact LDL';
``verify_exact(data)`` re-checks that ``"exact"`` section, ``check_certificate`` is the one check
(exact when the data carry the section). A float-test failure that the exact rounding proves
(a singular Gram, a solver's 1e-24 noise) is reported feasible at level "exact".
Full documentation: docs/sos.md.
"""

from .exact import check_certificate, rational_of, verify_exact
from .rational import RationalPolynomial
from .basis import monomials, newton_basis, sign_symmetry_classes
from .family import FamilySolve, ProgramFamily
from .polynomial import Polynomial
from .portfolio import SolverChoice
from .program import CONES, GramBlock, GramHandle, PutinarCertificate, SOSProgram
from .result import SOSResult
from .verify import VerificationReport, verify

__all__ = [
    "CONES", "FamilySolve", "GramBlock", "GramHandle", "Polynomial", "ProgramFamily", "PutinarCertificate", "SOSProgram", "SOSResult", "SolverChoice",
    "VerificationReport", "monomials", "newton_basis", "sign_symmetry_classes", "verify",
    "RationalPolynomial", "check_certificate", "rational_of", "verify_exact",
]
