"""Hints for TOML syntax errors in problem files (moved out of problem.py to keep it under 650 lines)."""

from __future__ import annotations


def toml_quote_hint(text: str, error: Exception) -> str:
    """A fix for the commonest TOML error in a problem file: an expression written without quotes.

    ``h = 1 - p1`` is not TOML (expressions are strings): the hint names the key and shows the quoted
    form. Returns "" when the failing line does not look like an unquoted expression.
    """
    import re

    found = re.search(r"at line (\d+)", str(error))
    lines = text.splitlines()
    if not found or not 0 < int(found.group(1)) <= len(lines):
        return ""
    line = lines[int(found.group(1)) - 1].split("#", 1)[0].strip()
    key, sep, value = line.partition("=")
    value = value.strip()
    if not sep or not value or value[0] in "\"'[{" or not re.search(r"[A-Za-z_]", value):
        return ""
    if value in ("true", "false") or not re.fullmatch(r"[\w\s.+\-*/()^,]+", value):
        return ""
    return (f"; expressions are TOML strings: quote them, e.g. {key.strip()} = \"{value}\"")
