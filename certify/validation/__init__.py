"""Closed-loop validation by simulation of the actual safety filters (stage: validation; paper V-VI).

Takes a ``Problem``, its ``NormalForm`` and a ``Certificate``; gives the certificate's ``validation``
section: the declared filter from x0, Monte Carlo runs of the min-phase law inside the region.

Modules: ``filters`` (controllers: reference, CBF filters, min-phase law), ``simulate`` (compiled RK4
closed loop, scipy reference path), ``montecarlo`` (batches from sampled states), ``validate``.
"""
