"""The certificate: a versioned, self-contained JSON document that ``certify check`` re-verifies
without re-solving anything.

A ``Certificate`` is plain data (numbers, strings, lists): the verdict and condition, the
zero-dynamics data the claims are about, kappa, V, the constants, the region, the proof objects
(Gram matrices, multipliers, eigenvectors) and the verification figures. Later stages (gamma_min,
validation) add their own sections.
"""

from __future__ import annotations

import json
import platform
from dataclasses import asdict, dataclass, field, replace
from typing import Any

from certify.model.claims import derive_claims

SCHEMA_VERSION = "2.0"
VERDICTS = ("certified", "refuted", "inconclusive")
CONDITIONS = ("fixed-input", "positive-feedback", "closed-loop")


@dataclass(frozen=True)
class Certificate:
    """The outcome of certification for one problem (see module docstring).

    ``zero_dynamics``: what the claims are about; for linear systems
    {"kind": "linear", "eta": names, "A": N x N, "b": N, "d": N}.
    ``kappa``: {"kind": "constant" | "saturated-linear" | "polynomial" | "user", "expression": str, ...}.
    ``V``: {"kind": "quadratic", "P", "P_exact", "center", ...} or a polynomial form.
    ``region``: {"kind": "global" | "sublevel" | "none", "rho", "description"}.
    ``proof``: objects that make the verdict checkable (Gram matrices, multipliers, eigenvectors).
    """

    problem: str
    verdict: str
    condition: str | None
    reason: str
    method: str
    zero_dynamics: dict[str, Any] = field(default_factory=dict)
    mu_e: float | None = None
    eta_e: list[float] | None = None
    x_e: list[float] | None = None
    kappa: dict[str, Any] | None = None
    V: dict[str, Any] | None = None
    constants: dict[str, Any] = field(default_factory=dict)
    region: dict[str, Any] = field(default_factory=lambda: {"kind": "none", "description": "no certified region"})
    proof: dict[str, Any] = field(default_factory=dict)
    verification: dict[str, Any] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    alternatives: list[dict[str, Any]] = field(default_factory=list)
    gamma: dict[str, Any] | None = None
    validation: dict[str, Any] | None = None
    input_bounds: dict[str, Any] | None = None  # filter feasibility under [inputs] bounds (omitted when None)
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.verdict not in VERDICTS:
            raise ValueError(f"verdict must be one of {VERDICTS}, got {self.verdict!r}")
        if self.condition is not None and self.condition not in CONDITIONS:
            raise ValueError(f"condition must be one of {CONDITIONS}, got {self.condition!r}")

    def with_(self, **changes: Any) -> Certificate:
        return replace(self, **changes)

    def to_json(self) -> dict[str, Any]:
        """The certificate file's content: the fields, the schema version and the claims the proofs support."""
        data = json.loads(json.dumps(asdict(self), allow_nan=False, default=_plain))
        if data.get("input_bounds") is None:
            data.pop("input_bounds", None)  # problems without input bounds keep the format they had
        data["schema_version"] = SCHEMA_VERSION
        data["claims"] = derive_claims(data)
        return data

    @property
    def claims(self) -> list[dict[str, Any]]:
        """What this certificate claims, derived from its proofs (certify.model.claims)."""
        return self.to_json()["claims"]

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> Certificate:
        known = {f for f in cls.__dataclass_fields__}
        return cls(**{k: v for k, v in data.items() if k in known})

    def dumps(self) -> str:
        return json.dumps(self.to_json(), indent=2, allow_nan=False) + "\n"


def _plain(value: Any) -> Any:
    import numpy as np

    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, complex):
        return [value.real, value.imag]
    return str(value)


def software_versions() -> dict[str, str]:
    from importlib import metadata

    versions = {"python": platform.python_version()}
    for package in ("certify-cbf", "sympy", "numpy", "scipy", "cvxpy", "clarabel", "casadi"):
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            versions[package] = "not installed"
    return versions
