"""certify.sos: a fast, self-checking sum-of-squares engine (knows nothing about CBFs).

placeholder docstring, rewritten below.
"""

from .basis import monomials, newton_basis, sign_symmetry_classes
from .polynomial import Polynomial
from .program import CONES, GramBlock, GramHandle, PutinarCertificate, SOSProgram
from .result import SOSResult
from .verify import VerificationReport, verify

__all__ = [
    "CONES", "GramBlock", "GramHandle", "Polynomial", "PutinarCertificate", "SOSProgram", "SOSResult",
    "VerificationReport", "monomials", "newton_basis", "sign_symmetry_classes", "verify",
]
