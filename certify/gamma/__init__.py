"""The smallest certified gamma_min of the full closed loop (stage: gamma).

Takes a ``NormalForm`` and a certified ``Certificate``; gives a ``GammaResult`` (``search.find_gamma_min``):
the composite certificate per gamma step, gamma_min, its region in x and Theorem 2's bound.

Modules: ``settings``, ``loop`` (data), ``closed_loop`` / ``recast_loop`` (the closed loop), ``composite`` /
``recast_program`` (the programs), ``checks`` (re-checks), ``theorem`` (Theorem 2's bound), ``search``.

The smallest certified gamma_min: a composite Lyapunov certificate of the full closed loop
(paper Theorem 2, proof in Appendix B: W = U + V, eq. lyapunov-total), found by bisection.

For a gamma profile gamma_i = c_i gamma (gamma = gamma_min) and the feedback kappa >= 0 of the
zero-dynamics certificate, with dphi = phi - Gamma kappa(eta) the closed loop under
mu = kappa(eta) is (eq. error-dynamics)

    dphi' = A_gamma dphi - Gamma (dkappa/deta) q(eta, Gamma kappa(eta) + dphi),
    eta'  = q(eta, Gamma kappa(eta) + dphi).

**Scaled coordinates.** With s = gamma / gamma_ref (gamma_ref the problem's gamma_min) and
D(s) = diag(1, s, ..., s^(r-1)), A_gamma = diag(-gamma_i) + superdiag(1) satisfies
D^-1 A_gamma D = s A_ref, and phi_1 = h is unchanged. With w = D^-1 dphi and e = eta - eta_e,
a kappa that follows gamma (kappa_gamma = s^r kappa, ``kappa["gamma_scaling"]``; it keeps
h_d = Gamma_1 kappa fixed) gives D^-1 Gamma kappa_gamma = Gamma_ref kappa: when q sees phi only
through h, the whole closed loop depends on gamma through the single term s A_ref w. Otherwise
(q sees phi_2.., or kappa does not follow gamma) the data are Laurent polynomials in s; every
power s^k is its own program parameter, so the compiled SOS program is re-used for every
bisection step (only ``set_parameters`` changes).

**Certificate.** W(z) = z'Pz, z = (w, e), P free (cross terms included: dphi'P dphi + V(eta) is
the special case the proof uses), with W' <= -lambda W:

* one piece for a constant kappa (fixed input, Def. 3): global LMI for linear systems, SOS with
  Putinar multipliers for the domain's bounds (expressed in z) for polynomial ones;
* one piece for a constant kappa on a RECAST closed loop (sin/cos of an eta coordinate, rational terms;
  ``recast_loop.recast_closed_loop``, ``recast_program.build_recast_program``): W = y'Py in the exact recast variables y (an angle
  e_j as (sin e_j, cos e_j - 1)), W' + lambda W <= 0 multiplied through by the common denominator D, which
  the same program proves positive, with S-procedure multipliers for the domain (arc constraints, bounds)
  and free multipliers for the circle equalities;
* two pieces for the saturated kappa = max(0, mu_e - K(eta - eta_e)): the unsaturated piece is
  linear through the origin (an LMI, global on that piece); the saturated half-space
  {K e >= mu_e} is certified on the region {W <= 1} by an S-procedure
  -W' - lambda W - tau1 (K e - mu_e) - tau2 (1 - W) - g L SOS in the basis (1, z), tau1 >= 0 a decision,
  tau2 > 0 a parameter swept on a grid (tau2 * W would be bilinear), g L the half-space's product with an
  affine L proved >= 0 on {W <= 1} (``composite._halfspace_product``). A quadratic W cannot work on
  a half-space through the equilibrium for unstable A (certify/lmi.py's docstring), hence the
  offset mu_e > 0 and the regional claim. W is continuous in x (dphi is a Lipschitz function of
  x) and the flow is continuous, so decrease on each closed piece gives decrease of W's Dini
  derivative along solutions. The region must contain the problem's x0 (W(z0) <= 1).

mu = kappa(eta) >= 0 holds by construction (max(0, .) or a constant mu_e >= 0), so the barrier
constraint holds along the certified closed loop; with W as CLF and the lambda found, the
CLF-CBF-QP (eq. clf-cbf-qp) is feasible on the region (its corollary): u with mu(x, u) = kappa
satisfies both constraints.

**Fixed input.** For a constant kappa, dkappa/deta = 0 and dphi' = A_gamma dphi decouples.
With a global V of linear zero dynamics, Theorem 1's proof gives boundedness for every gamma > 0;
with a regional V it does not (the phi transient can push eta out of the region), so the tool
checks the composite certificate at several gammas and stores the smallest certified one, which
is the full-state claim (``gamma_matters = False``: kappa does not depend on gamma).

A gamma is ``certified`` only if the SOS engine's sound verification passed AND an independent
check (dense sampling of W' + lambda W <= 0 on the region under the true kappa, and an ipopt
search per piece, certify.verification.falsify) found no violation. Solver trouble is
``unknown`` (re-solved once with tighter settings), never success.
"""
