"""Reports and figures (stage: report).

Takes a ``Problem``, ``NormalForm`` and ``Certificate`` (and simulations); gives report.md / report.html
(``document``), PNG figures (``figures``), and the notebook presentation of the core types
(``presentation``, attached on import).
"""

from certify.report.presentation import attach

attach()
