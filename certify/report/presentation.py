"""How the pipeline's result objects show themselves in Jupyter (attached here, not in the core).

The core types (``NormalForm``, ``Certificate``) know nothing of their presentation; the report
stage gives them ``_repr_latex_`` / ``_repr_markdown_`` and ``NormalForm.latex()`` when it is
imported (``import certify`` does that).
"""

from __future__ import annotations

from typing import Any

from certify.analysis.normal_form import NormalForm
from certify.model.certificate import Certificate
from certify.report.document import headline, normal_form_markdown, normal_form_math
from certify.model.readable import kappa_text


def normal_form_latex(nf: NormalForm) -> str:
    """phi, eta, mu, the internal and the zero dynamics as one LaTeX ``aligned`` block (no $ delimiters)."""
    return normal_form_math(nf).latex


def certificate_summary_markdown(certificate: Certificate) -> str:
    """The verdict in words and the main numbers (what Jupyter shows for a Certificate)."""

    def fmt(value: Any) -> str:
        if isinstance(value, float):
            return f"{value:.4g}"
        if isinstance(value, list):
            return "[" + ", ".join(fmt(v) for v in value) + "]"
        return str(value).replace("|", "\\|")

    c = certificate
    rows = [("verdict", f"**{c.verdict}**" + (f" ({c.condition})" if c.condition else "")), ("method", c.method)]
    if c.kappa:
        rows.append(("kappa(eta)", f"`{kappa_text(c.kappa.get('expression')).removeprefix('= ')}`"))
    if c.V and "P" in c.V:
        rows.append(("V", f"quadratic, P = {fmt(c.V['P'])}, center = {fmt(c.V.get('center'))}"))
    elif c.V and "expression" in c.V:
        rows.append(("V", f"`{c.V['expression']}`"))
    rows += [(k, fmt(c.constants[k])) for k in ("alpha1", "alpha2", "alpha3", "alpha4", "l_phi") if k in c.constants]
    rows.append(("region", f"{c.region.get('kind')}: {c.region.get('description', '')}"))
    gamma = c.gamma or {}
    rows.append(("gamma_min", "not computed" if not gamma else
                 f"{fmt(gamma.get('gamma_min'))} (Theorem 2's bound: {fmt(gamma.get('gamma_min_theorem'))})"))
    table = "\n".join(f"| {k} | {v} |" for k, v in rows)
    return f"**Certificate for {c.problem}**\n\n{headline(c)}\n\n| | |\n|---|---|\n{table}\n"


def attach() -> None:
    """Give the core result types their notebook presentation (idempotent)."""
    NormalForm.latex = normal_form_latex
    NormalForm._repr_latex_ = lambda self: f"$$\n{normal_form_latex(self)}\n$$"
    NormalForm._repr_markdown_ = normal_form_markdown
    Certificate.summary_markdown = certificate_summary_markdown
    Certificate._repr_markdown_ = certificate_summary_markdown
