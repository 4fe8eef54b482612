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
from pathlib import Path
from typing import Any

SCHEMA_VERSION = "1.0"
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
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.verdict not in VERDICTS:
            raise ValueError(f"verdict must be one of {VERDICTS}, got {self.verdict!r}")
        if self.condition is not None and self.condition not in CONDITIONS:
            raise ValueError(f"condition must be one of {CONDITIONS}, got {self.condition!r}")

    def with_(self, **changes: Any) -> Certificate:
        return replace(self, **changes)

    def to_json(self) -> dict[str, Any]:
        data = asdict(self)
        data["schema_version"] = SCHEMA_VERSION
        return json.loads(json.dumps(data, allow_nan=False, default=_plain))

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> Certificate:
        known = {f for f in cls.__dataclass_fields__}
        return cls(**{k: v for k, v in data.items() if k in known})

    def dumps(self) -> str:
        return json.dumps(self.to_json(), indent=2, allow_nan=False) + "\n"

    def summary_markdown(self) -> str:
        """The verdict in words and the main numbers (what Jupyter shows for a Certificate)."""
        from certify.report import headline

        def fmt(value: Any) -> str:
            if isinstance(value, float):
                return f"{value:.4g}"
            if isinstance(value, list):
                return "[" + ", ".join(fmt(v) for v in value) + "]"
            return str(value).replace("|", "\\|")

        rows = [("verdict", f"**{self.verdict}**" + (f" ({self.condition})" if self.condition else "")),
                ("method", self.method)]
        if self.kappa:
            rows.append(("kappa(eta)", f"`{self.kappa.get('expression')}`"))
        if self.V and "P" in self.V:
            rows.append(("V", f"quadratic, P = {fmt(self.V['P'])}, center = {fmt(self.V.get('center'))}"))
        elif self.V and "expression" in self.V:
            rows.append(("V", f"`{self.V['expression']}`"))
        rows += [(k, fmt(self.constants[k])) for k in ("alpha1", "alpha2", "alpha3", "alpha4", "l_phi")
                 if k in self.constants]
        rows.append(("region", f"{self.region.get('kind')}: {self.region.get('description', '')}"))
        gamma = self.gamma or {}
        rows.append(("gamma_min", "not computed" if not gamma else
                     f"{fmt(gamma.get('gamma_min'))} (Theorem 2's bound: {fmt(gamma.get('gamma_min_theorem'))})"))
        table = "\n".join(f"| {k} | {v} |" for k, v in rows)
        return (f"**Certificate for {self.problem}**\n\n{headline(self)}\n\n| | |\n|---|---|\n{table}\n")

    def _repr_markdown_(self) -> str:
        return self.summary_markdown()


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


def load_certificate(path: str | Path) -> dict[str, Any]:
    """Read a certificate file as plain data (``certify check`` works on this dict only)."""
    from certify.errors import ProblemError

    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise ProblemError("file not found", where=str(path)) from None
    except json.JSONDecodeError as error:
        raise ProblemError(f"not a JSON certificate: {error}", where=str(path)) from None
    if not isinstance(data, dict) or "verdict" not in data or "schema_version" not in data:
        raise ProblemError("not a certify certificate (no verdict / schema_version)", where=str(path))
    return data
