"""Polynomials with long exact coefficients, shown readably (claims are rendered without sympy).

An exact kappa (rationalised at an exact equilibrium, certify.synthesis.kappa_alternation) has
coefficients like 3039506443728839165669810928718020531/347306898289331026367478759424000000; the
statement a user reads shows them to six significant digits, marked "~", and says where the exact
coefficients are. Only a plain polynomial in sympy's printed form (terms ``[c*]monomial[/d]`` joined
by `` + `` / `` - ``) is rewritten; anything else is returned unchanged.
"""
from __future__ import annotations

import re
from fractions import Fraction

LONG_DIGITS = 9
"""An integer with this many digits or more makes a coefficient "long"."""

_NAME = r"[A-Za-z_][A-Za-z_0-9]*(?:\*\*\d+)?"
_TERM = re.compile(rf"^(?P<num>\d+)?(?:\*?(?P<mono>{_NAME}(?:\*{_NAME})*))?(?:/(?P<den>\d+))?$")


def _terms(text: str) -> list[tuple[int, str]] | None:
    """(sign, term) pairs of a top-level sum, or None when the text is not a flat sum."""
    if "(" in text or ")" in text:
        return None
    pieces = re.split(r" ([+-]) ", text.strip())
    first = pieces[0]
    sign = -1 if first.startswith("-") else 1
    out = [(sign, first.lstrip("-"))]
    for op, term in zip(pieces[1::2], pieces[2::2]):
        out.append((1 if op == "+" else -1, term))
    return out


def readable_polynomial(text: str | None) -> tuple[str | None, bool]:
    """(the text to show, whether its coefficients were rounded)."""
    if not text or not re.search(rf"\d{{{LONG_DIGITS},}}", text):
        return text, False
    terms = _terms(text)
    if terms is None:
        return text, False
    shown = []
    for sign, term in terms:
        match = _TERM.match(term)
        if not match or not (match["num"] or match["mono"]):
            return text, False
        value = Fraction(int(match["num"] or 1), int(match["den"] or 1))
        coefficient = f"{float(value):.6g}"
        body = match["mono"] if value == 1 and match["mono"] else (
            f"{coefficient}*{match['mono']}" if match["mono"] else coefficient)
        shown.append((sign, body))
    head_sign, head = shown[0]
    out = ("-" if head_sign < 0 else "") + head
    for sign, body in shown[1:]:
        out += (" - " if sign < 0 else " + ") + body
    return out, True


ROUNDED_NOTE = "(coefficients rounded to 6 digits; exact in the certificate's kappa.expression)"


def kappa_text(expression: str | None) -> str:
    """What follows "kappa(eta)" in a statement: "= <exact>", or "~ <rounded> (where the exact one is)"."""
    shown, rounded = readable_polynomial(expression)
    return f"~ {shown} {ROUNDED_NOTE}" if rounded else f"= {expression}"
