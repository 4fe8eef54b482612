"""The one exception hierarchy of certify.

Every error a user can cause is a ``ProblemError`` whose message names the file, the key path
and what to do; the command-line interface prints it on one line and exits with status 2.
"""

from __future__ import annotations


class CertifyError(Exception):
    """Base class of every error raised on purpose by certify."""


class ProblemError(CertifyError):
    """The problem (file, Python arguments or command line) is malformed.

    ``where`` is the file (or ``<python>``), ``key`` the key path such as ``dynamics.xdot[3]``.
    """

    def __init__(self, message: str, *, where: str | None = None, key: str | None = None):
        self.where = where
        self.key = key
        self.detail = message
        prefix = ""
        if where:
            prefix += f"{where}: "
        if key:
            prefix += f"{key}: "
        super().__init__(prefix + message)


class AnalysisError(CertifyError):
    """The problem is well formed but its normal form cannot be derived (e.g. no relative degree)."""


class SolverError(CertifyError):
    """A numerical solver failed in a way that prevents the job from completing."""
