"""Synthesis of kappa(eta) >= 0 and V(eta) for the zero dynamics, and the verdict (stage: synthesis).

Takes a ``NormalForm`` and its ``ZeroDynamics``; gives a ``Certificate`` with verdict (certified / refuted /
inconclusive), condition (Defs. 3, 4, 6), kappa, V, the alpha constants and the region, re-verified.

Entry point ``verdict.certify_problem``. Linear path: ``linear`` (verdicts) over ``lmi`` (exact LMIs).
Nonlinear path: ``nonlinear`` (equilibria, structure, fixed input) over ``lyapunov`` (SOS search of V),
``feedback`` (user and designed kappa), ``recast`` (trig / rational -> polynomial), ``falsification``
(sampling + ipopt re-verification); shared: ``kappa`` (kappa's expression, its gamma scaling),
``lipschitz`` (l_phi).
"""
