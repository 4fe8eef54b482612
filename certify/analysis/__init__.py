"""The CBF normal form and the zero dynamics (stage: analysis; paper Sections III-IV).

Takes a ``Problem``; gives its ``NormalForm`` (relative degree, xi, T, phi, A_gamma, Gamma, mu(x, u),
internal coordinates eta and dynamics q) and ``ZeroDynamics`` eta' = q(eta, Gamma mu), mu >= 0.

Modules: ``symbolic`` (Lie derivatives, boxes, timeouts), ``internal_coordinates`` (eta and the inverse
map), ``normal_form``, ``zero_dynamics``, ``reference`` (the reference policy pi_ref), ``casadi_lowering``
(sympy -> casadi graphs for every numeric stage after this one).
"""
