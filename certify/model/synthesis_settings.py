"""The ``[synthesis]`` table: how hard the nonlinear (SOS) search tries, validated like every other table.

Keys (all optional; docs/problem-format.md):

* ``v_degree``: the degrees of the polynomial V tried, in order (an even integer >= 2 or a list of
  them; default [2, 4]): the search escalates through them and stops at the first certificate;
* ``multiplier_degree``: the degree of the S-procedure multipliers of the domain inequalities in
  the decrease condition (an even integer >= 2; default: chosen from the degrees of V and the flow);
* ``cone``: "sos" (default), "sdsos" or "dsos" for V and the decrease condition (the inner
  approximations are cheaper and may fail where SOS succeeds);
* ``time_budget``: seconds for the whole zero-dynamics search (default 120); each SOS solve gets at
  most what is left, and the escalation stops when it is spent (the reason says where it stopped);
* ``alternations``: the most V <-> multiplier alternation steps that grow a region-of-attraction
  certificate (certify.synthesis.alternation; default 0: the linearisation's V is kept, as before);
* ``kappa_alternations``: the most rounds of the V <-> kappa alternation, which searches a designed
  feedback kappa (proved >= 0 on the region) and a quadratic V in turn for zero dynamics affine in mu
  (certify.synthesis.kappa_alternation). Unset (None): automatic, up to ``AUTO_KAPPA_ALTERNATIONS`` rounds,
  run only when the designed square's certificate does not contain eta(x0) or none was found; an explicit
  0 keeps the designed square kappa (the behaviour before the escalation), N > 0 always runs N rounds;
* ``kappa_degree``: the degree of the kappa that alternation searches (an integer from 1 to 4; default 2);
* ``alternation_time``: seconds for the alternations of one problem (default 20).

The same keys are accepted on the command line (``certify run --synthesis KEY=VALUE``), checked by the
same validator, so a bad value gives one line naming the key and exit code 2.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

KEYS = {"v_degree", "multiplier_degree", "cone", "time_budget", "alternations", "kappa_alternations", "kappa_degree",
        "alternation_time"}
CONES = ("sos", "sdsos", "dsos")
AUTO_KAPPA_ALTERNATIONS = 8
"""The V <-> kappa rounds of the automatic escalation (``kappa_alternations`` unset)."""


@dataclass(frozen=True)
class SynthesisSettings:
    """Validated ``[synthesis]`` settings (module docstring)."""

    v_degrees: tuple[int, ...] = (2, 4)
    multiplier_degree: int | None = None
    cone: str = "sos"
    time_budget: float = 120.0
    alternations: int = 0
    kappa_alternations: int | None = None  # None: automatic (module docstring)
    kappa_degree: int = 2
    alternation_time: float = 20.0

    def describe(self) -> str:
        """The settings in words, for reasons that say what was tried."""
        multiplier = f", multiplier degree {self.multiplier_degree}" if self.multiplier_degree else ""
        alternations = f", up to {self.alternations} alternation steps" if self.alternations else ""
        if self.kappa_alternations is None:
            alternations += (f", up to {AUTO_KAPPA_ALTERNATIONS} V-kappa alternation rounds (kappa of degree "
                             f"{self.kappa_degree}) when the designed square's region misses eta(x0)")
        elif self.kappa_alternations:
            alternations += (f", up to {self.kappa_alternations} V-kappa alternation rounds (kappa of degree "
                             f"{self.kappa_degree})")
        if self.alternations or self.kappa_alternations != 0:
            alternations += f" within {self.alternation_time:g} s"
        return (f"V degree {' then '.join(map(str, self.v_degrees))}, cone {self.cone}{multiplier}{alternations}, "
                f"time budget {self.time_budget:g} s")


def parse_synthesis(table: Mapping[str, Any], fail: Callable[[str, str], Exception]) -> SynthesisSettings:
    """Validate a [synthesis] table; ``fail(key, message)`` builds the error that names the key path."""
    for key in table:
        if key not in KEYS:
            raise fail(f"synthesis.{key}", f"unknown key '{key}' in [synthesis] (known: {', '.join(sorted(KEYS))})")
    settings = SynthesisSettings()
    if "v_degree" in table:
        raw = table["v_degree"]
        degrees = raw if isinstance(raw, list) else [raw]
        if not degrees or not all(_even_degree(d) for d in degrees):
            raise fail("synthesis.v_degree", f"must be an even integer >= 2 or a non-empty list of them, got {raw!r}")
        settings = dataclasses.replace(settings, v_degrees=tuple(int(d) for d in degrees))
    if "multiplier_degree" in table:
        raw = table["multiplier_degree"]
        if not _even_degree(raw):
            raise fail("synthesis.multiplier_degree", f"must be an even integer >= 2, got {raw!r}")
        settings = dataclasses.replace(settings, multiplier_degree=int(raw))
    if "cone" in table:
        if table["cone"] not in CONES:
            raise fail("synthesis.cone", f"must be one of {', '.join(CONES)}, got {table['cone']!r}")
        settings = dataclasses.replace(settings, cone=table["cone"])
    if "time_budget" in table:
        raw = table["time_budget"]
        if isinstance(raw, bool) or not isinstance(raw, (int, float)) or not 0 < raw < float("inf"):
            raise fail("synthesis.time_budget", f"must be a positive finite number of seconds, got {raw!r}")
        settings = dataclasses.replace(settings, time_budget=float(raw))
    if "alternations" in table:
        raw = table["alternations"]
        if isinstance(raw, bool) or not isinstance(raw, int) or not 0 <= raw <= 100:
            raise fail("synthesis.alternations", f"must be an integer from 0 to 100, got {raw!r}")
        settings = dataclasses.replace(settings, alternations=raw)
    return _alternation_keys(table, settings, fail)


def _alternation_keys(table: Mapping[str, Any], settings: SynthesisSettings, fail) -> SynthesisSettings:
    """The V <-> kappa alternation's keys (module docstring), validated like the others."""
    for key, low, high in (("kappa_alternations", 0, 100), ("kappa_degree", 1, 4)):
        if key in table:
            raw = table[key]
            if isinstance(raw, bool) or not isinstance(raw, int) or not low <= raw <= high:
                raise fail(f"synthesis.{key}", f"must be an integer from {low} to {high}, got {raw!r}")
            settings = dataclasses.replace(settings, **{key: raw})
    if "alternation_time" in table:
        raw = table["alternation_time"]
        if isinstance(raw, bool) or not isinstance(raw, (int, float)) or not 0 < raw < float("inf"):
            raise fail("synthesis.alternation_time", f"must be a positive finite number of seconds, got {raw!r}")
        settings = dataclasses.replace(settings, alternation_time=float(raw))
    return settings


def parse_overrides(items: list[str], fail: Callable[[str, str], Exception]) -> dict[str, Any]:
    """``KEY=VALUE`` strings of the command line as a [synthesis] table (numbers and lists a,b parsed)."""
    table: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise fail("--synthesis", f"expected KEY=VALUE, got {item!r}")
        table[key.strip()] = _value(value.strip())
    return table


def _value(text: str) -> Any:
    if "," in text:
        return [_value(part) for part in text.split(",") if part.strip()]
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return text


def _even_degree(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 2 and value % 2 == 0


def with_overrides(problem, items: list[str]):
    """``problem`` with its [synthesis] table updated by command-line ``KEY=VALUE`` items (validated the same way)."""
    from certify.errors import ProblemError

    if not items:
        return problem

    def fail(key: str, message: str) -> Exception:
        return ProblemError(message, where=f"{problem.source} (--synthesis)", key=key)

    table = dict((problem.data or {}).get("synthesis") or {}) | parse_overrides(items, fail)
    return dataclasses.replace(problem, synthesis=parse_synthesis(table, fail))
