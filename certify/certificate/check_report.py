"""The outcome of ``certify check``: every check with its result and detail."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


@dataclass
class CheckReport:
    """The outcome of re-checking a certificate: every check with its result and detail."""

    checks: list[tuple[str, bool, str]] = field(default_factory=list)

    def add(self, name: str, passed: bool, detail: str = "") -> None:
        self.checks.append((name, bool(passed), detail))

    @property
    def passed(self) -> bool:
        return bool(self.checks) and all(ok for _, ok, _ in self.checks)

    def failures(self) -> list[str]:
        return [f"{name}: {detail}" for name, ok, detail in self.checks if not ok]

    def to_json(self) -> dict[str, Any]:
        return {"passed": self.passed, "checks": [{"check": n, "passed": ok, "detail": d} for n, ok, d in self.checks]}
