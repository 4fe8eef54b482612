"""Which fields of a certificate ``certify check`` actually used: an unchecked claim fails the check.

The checks read the certificate through ``Tracked`` dicts that record every key they read. A
leaf that no check read, and that the schema does not declare informational
(``x-informational`` in certificate.schema.json: prose, search logs, timings, evidence), is a
number or word the file states without a proof behind it: ``check`` reports "unchecked claim:
<key path>" and fails. A new field added to certificates without a check therefore fails
``certify check`` until it gets one, or is declared informational with a reason.
"""

from __future__ import annotations

import fnmatch
import functools
import json
from importlib import resources
from typing import Any


class Tracked(dict):
    """A dict that records the key paths read from it (and from the dicts nested in it)."""

    def __init__(self, data: dict, path: str, seen: set[str]) -> None:
        super().__init__({k: _wrap(v, f"{path}.{k}" if path else str(k), seen) for k, v in data.items()})
        self._path, self._seen = path, seen

    def _mark(self, key) -> None:
        """Record a read of ``key``: it covers the key's subtree unless that is itself tracked further."""
        value = super().__getitem__(key)
        if isinstance(value, Tracked) and value:
            return
        if isinstance(value, list) and any(isinstance(v, Tracked) for v in value):
            return
        self._seen.add(f"{self._path}.{key}" if self._path else str(key))

    def consume(self, key) -> Any:
        """Read ``key`` as a whole (its subtree counts as checked), e.g. a list compared as one value."""
        self._seen.add(f"{self._path}.{key}" if self._path else str(key))
        return super().get(key)

    def __getitem__(self, key):
        if key in self:
            self._mark(key)
        return super().__getitem__(key)

    def get(self, key, default=None):
        if key in self:
            self._mark(key)
        return super().get(key, default)

    def items(self):
        for key in self:
            self._mark(key)
        return super().items()

    def values(self):
        for key in self:
            self._mark(key)
        return super().values()


def _wrap(value: Any, path: str, seen: set[str]) -> Any:
    if isinstance(value, dict):
        return Tracked(value, path, seen)
    if isinstance(value, list) and any(isinstance(v, dict) for v in value):
        return [_wrap(v, f"{path}[{i}]", seen) for i, v in enumerate(value)]
    return value


def track(data: dict) -> tuple[Tracked, set[str]]:
    """A tracked deep copy of the certificate data and the set its reads go into."""
    seen: set[str] = set()
    return Tracked(json.loads(json.dumps(data)), "", seen), seen


def leaves(data: Any, path: str = "") -> list[str]:
    """Key paths of every leaf (scalars, lists of non-dicts, empty containers) of plain data."""
    if isinstance(data, dict) and data:
        return [leaf for k, v in data.items() for leaf in leaves(v, f"{path}.{k}" if path else str(k))]
    if isinstance(data, list) and any(isinstance(v, dict) for v in data):
        return [leaf for i, v in enumerate(data) for leaf in leaves(v, f"{path}[{i}]")]
    return [path]


@functools.lru_cache(maxsize=1)
def informational_patterns() -> tuple[str, ...]:
    """The schema's ``x-informational`` key-path patterns (fnmatch syntax, ``[*]`` for list indices)."""
    schema = json.loads(resources.files("certify.certificate").joinpath("schema/certificate.schema.json").read_text())
    return tuple(entry["path"] for entry in schema.get("x-informational", []))


def is_informational(path: str) -> bool:
    plain = path.replace("[", "<").replace("]", ">")
    return any(fnmatch.fnmatchcase(plain, pattern.replace("[*]", "<*>")) or
               fnmatch.fnmatchcase(plain, pattern.replace("[*]", "<*>") + ".*") or
               fnmatch.fnmatchcase(plain, pattern.replace("[*]", "<*>") + "<*")
               for pattern in informational_patterns())


def unchecked(data: dict, seen: set[str]) -> list[str]:
    """Leaves of ``data`` that no check read (nor an ancestor of them) and that are not informational."""
    found = []
    for leaf in leaves(data):
        if is_informational(leaf):
            continue
        prefixes = _prefixes(leaf)
        if not any(p in seen for p in prefixes):
            found.append(leaf)
    return found


def _prefixes(path: str) -> list[str]:
    """a.b[2].c -> [a, a.b, a.b[2], a.b[2].c]; reading a key covers its whole subtree of plain values."""
    out, current = [], ""
    for token in path.replace("[", ".[").split("."):
        if not token:
            continue
        current = (current + token) if token.startswith("[") else (f"{current}.{token}" if current else token)
        out.append(current)
    return out
