"""Reading a certificate file: the plain dict that ``certify check`` re-verifies, and its JSON schema."""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path
from typing import Any


def certificate_schema() -> dict[str, Any]:
    """The JSON schema of certificate files (certify/certificate/schema/certificate.schema.json)."""
    return json.loads(resources.files("certify.certificate").joinpath("schema/certificate.schema.json").read_text())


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


RUN_INFO_NAME = "run-info.json"
"""The uncommitted file next to a certificate: how long each step took and on what machine (not a claim)."""

RUN_INFO_KEYS = frozenset({"wall_time", "solver_time", "solve_time", "build_time", "timing", "timings",
                           "total_wall", "seconds"})
"""Keys whose values are timings: they change on every run, so they live in run-info.json, not the certificate."""


def split_run_info(data: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """The certificate without its timings, and the timings by JSON path (``gamma.steps[3].wall_time``).

    A certificate must be the same file on every rerun with the same software, so that a committed
    results/ folder stays clean; timings move to run-info.json. ``certify check`` never reads them.
    """
    moved: dict[str, Any] = {}

    def strip(value: Any, path: str) -> Any:
        if isinstance(value, dict):
            kept = {}
            for key, item in value.items():
                where = f"{path}.{key}" if path else key
                if key in RUN_INFO_KEYS:
                    moved[where] = item
                else:
                    kept[key] = strip(item, where)
            return kept
        if isinstance(value, list):
            return [strip(item, f"{path}[{i}]") for i, item in enumerate(value)]
        return value

    return strip(data, ""), moved


def machine_facts() -> dict[str, Any]:
    """Where and when a run happened (run-info.json only: never part of a certificate)."""
    import datetime
    import os
    import platform

    return {"date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "platform": platform.platform(), "machine": platform.machine(), "cpus": os.cpu_count(),
            "python": platform.python_version()}


def write_certificate(path: str | Path, data: dict[str, Any], *, seconds: float | None = None) -> Path:
    """Write a certificate (without timings) to ``path`` and its timings to run-info.json beside it."""
    path = Path(path)
    certificate, timings = split_run_info(data)
    write_atomic(path, json.dumps(certificate, indent=2, allow_nan=False) + "\n")
    info = {"certificate": path.name, "machine": machine_facts(), "timings": timings}
    if seconds is not None:
        info["seconds"] = round(seconds, 3)
    write_atomic(path.with_name(RUN_INFO_NAME), json.dumps(info, indent=2, allow_nan=False) + "\n")
    return path


def _umask() -> int:
    import os

    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_atomic(path: str | Path, text: str | bytes) -> Path:
    """Write ``text`` via a temporary file in the same folder and a rename: never half-written.

    The file gets the mode a plain ``open`` would give (0666 less the umask, 0644 typically), not
    mkstemp's 0600, so every output of certify has the same permissions.
    """
    import os
    import tempfile

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb" if isinstance(text, bytes) else "w") as handle:
            handle.write(text)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
