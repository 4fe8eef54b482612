"""The pipeline run end to end, for one problem or a grid of them (stage: pipeline).

Takes a ``Problem``; gives a ``RunOutcome`` (certificate with gamma and validation sections, normal form)
from ``run.run_problem``, or a ``SweepResult`` over a parameter grid (``sweep``).
"""
