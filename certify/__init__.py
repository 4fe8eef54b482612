"""certify: is a CBF safety filter safe for the whole state?

The public Python API; see README.md for a tour.
"""

from certify.errors import AnalysisError, CertifyError, ProblemError, SolverError

__version__ = "0.1.0"

__all__ = ["AnalysisError", "CertifyError", "ProblemError", "SolverError", "__version__"]
