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
