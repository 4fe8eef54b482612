"""Human-readable reports: ``<out>/<problem>/report.md`` and ``report.html``.

A report states the problem (dynamics, h, gamma), the derived normal form and zero dynamics,
the verdict in a control engineer's words, the certificate's numbers (kappa, V, alphas,
region), gamma_min against Theorem 2's bound when the gamma stage ran, the closed-loop
validation, and the figures found next to the certificate. Both files come from one list of
blocks (``report_blocks``), so Markdown and HTML always say the same thing. The HTML is
self-contained (inline CSS, MathML for formulas, figures embedded as data URIs): no network, and a copied report keeps its figures.
"""

from __future__ import annotations

import html
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import sympy

from certify.model.certificate import Certificate
from certify.model.claims import derive_claims, full_state_claim
from certify.analysis.normal_form import NormalForm
from certify.certificate.io import write_atomic  # one writer for every output
from certify.model.problem import Problem
from certify.report.input_bounds import input_bounds_blocks
from certify.report.verdict_line import verdict_lines
from certify.model.readable import kappa_text

# ----------------------------------------------------------------------------------------
# blocks: the common form of both renderings


@dataclass(frozen=True)
class Math:
    """Display formula: LaTeX for Markdown and notebooks, presentation MathML for HTML."""

    latex: str
    mathml: str


@dataclass(frozen=True)
class Block:
    kind: str  # "h1" | "h2" | "p" | "math" | "table" | "list" | "pre" | "figure" | "verdict"
    text: str = ""
    math: Math | None = None
    rows: tuple[tuple[str, ...], ...] = ()
    items: tuple[str, ...] = ()
    extra: dict[str, Any] = field(default_factory=dict)


_INVISIBLE_TIMES = "<mo>&InvisibleTimes;</mo>"
_SPACED_TIMES = '<mo>&InvisibleTimes;</mo><mspace width="0.17em"/>'


def _mathml(expr: sympy.Basic, printer: str = "presentation") -> str:
    """Presentation MathML of ``expr`` with a thin space at each implied product.

    sympy writes products as invisible times, which browsers draw with no gap, so the names of a
    product run together ("20thetadotsin(theta)"); the thin space keeps "20 thetadot sin(theta)" legible.
    """
    return sympy.mathml(expr, printer=printer).replace(_INVISIBLE_TIMES, _SPACED_TIMES)


def _eq(lhs: sympy.Basic | str, rhs: sympy.Basic, *, dot: bool = False) -> Math:
    """``lhs = rhs`` (``lhs`` dotted for a time derivative)."""
    if isinstance(lhs, str):
        lhs = sympy.Symbol(lhs)
    lt, lm = sympy.latex(lhs), _mathml(lhs, printer="presentation")
    if dot:
        head, sep, sub = lt.partition("_")
        lt = rf"\dot{{{head}}}{sep}{sub}"
        lm = f"<mover>{lm}<mo>&#x02D9;</mo></mover>"
    return Math(f"{lt} = {sympy.latex(rhs)}",
                f"<mrow>{lm}<mo>=</mo>{_mathml(rhs, printer='presentation')}</mrow>")


def _expr(expr: sympy.Basic) -> Math:
    return Math(sympy.latex(expr), _mathml(expr, printer="presentation"))


def _system(lines: Sequence[Math]) -> Math:
    """Several equations stacked (aligned at '=' in LaTeX, one row each in MathML)."""
    latex = r"\begin{aligned}" + r" \\ ".join(m.latex.replace(" = ", " &= ", 1) for m in lines) + r"\end{aligned}"
    mathml = "<mtable>" + "".join(f"<mtr><mtd>{m.mathml}</mtd></mtr>" for m in lines) + "</mtable>"
    return Math(latex, mathml)


# ----------------------------------------------------------------------------------------
# the verdict in words


def _fmt(value: Any, digits: int = 4) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, (int, float)):
        return f"{value:.{digits}g}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_fmt(v, digits) for v in value) + "]"
    return str(value)


def _sentence(text: str) -> str:
    """Capitalised, ending with a full stop."""
    text = text.strip()
    if not text:
        return text
    text = text[0].upper() + text[1:]
    return text if text[-1] in ".!?" else text + "."


def _drifting_states(nf: NormalForm, weights: Sequence[float] | None = None) -> list[str]:
    """States that the internal coordinates (weighted by a left eigenvector) see and h does not."""
    h_states = nf.problem.h.free_symbols
    eta = list(nf.eta)
    if weights is not None and len(weights) == len(eta):
        combination = sum(sympy.nsimplify(w) * e for w, e in zip(weights, eta) if abs(w) > 1e-12)
        seen = combination.free_symbols if isinstance(combination, sympy.Basic) else set()
    else:
        seen = set().union(*(e.free_symbols for e in eta)) if eta else set()
    return [str(s) for s in nf.states if s in seen and s not in h_states]


def _combination(nf: NormalForm, weights: Sequence[float]) -> str:
    expr = sum(sympy.nsimplify(round(w, 9)) * e for w, e in zip(weights, nf.eta))
    return sympy.sstr(sympy.expand(expr))


def headline(certificate: Certificate | dict[str, Any], nf: NormalForm | None = None) -> str:
    """What the certificate claims, in a control engineer's words: rendered from its claims only.

    Every sentence about the system is a claim's statement (certify.model.claims), which some proof in
    the certificate supports and ``certify check`` re-proves; simulations are added as evidence.
    """
    c = certificate.to_json() if isinstance(certificate, Certificate) else certificate
    claims = c.get("claims")
    if claims is None:
        claims = derive_claims(c)
    if not claims:
        if c["verdict"] == "inconclusive":
            text = ("Inconclusive: certify found neither a certificate nor a refutation with the methods it tried. "
                    + _sentence(c["reason"]))
        else:
            text = (f"No claim: the certificate says {c['verdict']}, but its proofs support no claim "
                    "(certify check fails on it).")
    else:
        text = " ".join(claim["statement"] for claim in claims)
        if c["verdict"] == "refuted" and nf is not None and c.get("method") == "eigenvector-refutation":
            vector = (c.get("proof") or {}).get("left_eigenvector")
            drifting = _drifting_states(nf, vector) if vector is not None else []
            if drifting:
                text += f" The states that drift: {', '.join(drifting)}."
        if c["verdict"] == "certified" and full_state_claim(claims) is None:
            text += (" No full-state claim: no composite certificate of the whole closed loop was found, and a "
                     + ("" if (c.get("region") or {}).get("kind") == "global" else "regional ") +
                     "zero-dynamics certificate does not bound the full state by itself.")
    run = (c.get("validation") or {}).get("filter_from_x0")
    if run is not None:
        safe = "kept h >= 0" if run.get("safe", run.get("min_h", 0) >= -1e-6) else "VIOLATED h >= 0"
        bounded = "the whole state stayed bounded" if run.get("bounded") else \
            f"the state did NOT stay bounded ({run.get('bounded_reason', '')})"
        controller = {"designed": "designed CBF-QP"}.get(run.get("controller"), run.get("controller", "filter"))
        text += (f" Evidence (simulation, not proof): from x0 the {controller} {safe} "
                 f"(min h = {_fmt(run.get('min_h'))}) and {bounded}.")
    return text


# ----------------------------------------------------------------------------------------
# the blocks of one report


def _problem_blocks(problem: Problem) -> list[Block]:
    blocks = [Block("h2", "The problem")]
    params = ", ".join(f"{k} = {sympy.sstr(v)}" for k, v in problem.parameters.items())
    blocks.append(Block("p", f"States {', '.join(map(str, problem.states))}; inputs "
                             f"{', '.join(map(str, problem.inputs))}" + (f"; parameters {params}" if params else "")
                        + f". Source: `{problem.source}`."))
    x = sympy.Matrix(problem.states)
    blocks.append(Block("math", math=Math(
        rf"\dot{{x}} = {sympy.latex(sympy.Matrix(problem.f))} + {sympy.latex(sympy.Matrix(problem.g))}\,"
        rf"{sympy.latex(sympy.Matrix(problem.inputs))}, \quad x = {sympy.latex(x)}",
        f"<mrow><mover><mi>x</mi><mo>&#x02D9;</mo></mover><mo>=</mo>"
        f"{_mathml(sympy.Matrix(problem.f), printer='presentation')}<mo>+</mo>"
        f"{_mathml(sympy.Matrix(problem.g), printer='presentation')}"
        f"{_mathml(sympy.Matrix(problem.inputs), printer='presentation')}</mrow>")))
    blocks.append(Block("p", "Control barrier function (safe set C = {h >= 0}):"))
    blocks.append(Block("math", math=_eq("h", problem.h)))
    return blocks


def _normal_form_blocks(nf: NormalForm) -> list[Block]:
    from certify.analysis.zero_dynamics import zero_dynamics

    zd = zero_dynamics(nf)
    c = nf.cascade
    blocks = [Block("h2", "Normal form and zero dynamics"),
              Block("p", f"Relative degree r = {nf.relative_degree}; gamma = {_fmt([float(g) for g in c.gamma])}, "
                         f"k = {_fmt([float(v) for v in c.k])}, Gamma = {_fmt([float(v) for v in c.Gamma])}. "
                         "The barrier constraint is mu(x, u) >= 0 with")]
    blocks.append(Block("math", math=_eq("mu", nf.mu)))
    blocks.append(Block("p", "Cascade coordinates phi = T xi and internal coordinates eta "
                             f"({nf.eta_style} choice):"))
    lines = [_eq(s, e) for s, e in zip(nf.phi_symbols, nf.phi)] + [_eq(s, e) for s, e in zip(nf.eta_symbols, nf.eta)]
    blocks.append(Block("math", math=_system(lines)))
    blocks.append(Block("p", "Internal dynamics q(eta, phi):"))
    blocks.append(Block("math", math=_system([_eq(s, q, dot=True) for s, q in zip(nf.eta_symbols, nf.internal)])))
    blocks.append(Block("p", "CBF zero dynamics (phi = Gamma mu, mu >= 0 the virtual input):"))
    zlines = [_eq(s, q, dot=True) for s, q in zip(nf.eta_symbols, zd.q)]
    zlines += [Math(f"0 = {sympy.latex(e)}", f"<mrow><mn>0</mn><mo>=</mo>{_mathml(e, printer='presentation')}"
                                             "</mrow>") for e in zd.manifold]
    blocks.append(Block("math", math=_system(zlines)))
    notes = []
    if nf.singular_set.equations:
        notes.append("Singular set (L_g L_f^(r-1) h = 0): " + "; ".join(nf.singular_set.equations)
                     + (" -- inside the safe set" if nf.singular_set.intersects_safe_set else ""))
    notes += list(nf.warnings)
    if notes:
        blocks.append(Block("list", items=tuple(notes)))
    return blocks


def normal_form_math(nf: NormalForm) -> Math:
    """One aligned block: mu, phi, eta, the internal dynamics and the zero dynamics."""
    from certify.analysis.zero_dynamics import zero_dynamics

    zd = zero_dynamics(nf)
    lines = [_eq("h", nf.problem.h), _eq("mu", nf.mu)]
    lines += [_eq(s, e) for s, e in zip(nf.phi_symbols, nf.phi)] + [_eq(s, e) for s, e in zip(nf.eta_symbols, nf.eta)]
    lines += [_eq(s, q, dot=True) for s, q in zip(nf.eta_symbols, nf.internal)]
    lines += [Math(rf"\text{{zero dynamics: }}{m.latex}", m.mathml)
              for m in (_eq(s, q, dot=True) for s, q in zip(nf.eta_symbols, zd.q))]
    return _system(lines)


def normal_form_markdown(nf: NormalForm) -> str:
    """The normal-form section of a report as Markdown (what Jupyter shows for a NormalForm)."""
    blocks = [Block("p", f"**Normal form of {nf.problem.name}**: {nf.problem.title}")] + _normal_form_blocks(nf)[1:]
    return render_markdown(blocks)


def _numbers_blocks(c: Certificate) -> list[Block]:
    rows: list[tuple[str, ...]] = [("verdict", f"{c.verdict} ({c.condition or 'no condition'})"), ("method", c.method)]
    if c.kappa:
        rows.append(("kappa(eta)", f"{kappa_text(c.kappa.get('expression')).removeprefix('= ')} ({c.kappa.get('kind')})"))
    if c.mu_e is not None:
        rows.append(("mu_e", _fmt(c.mu_e, 6)))
    if c.eta_e is not None:
        rows.append(("eta_e", _fmt(c.eta_e, 6)))
    if c.x_e is not None:
        rows.append(("x_e", _fmt(c.x_e, 6)))
    if c.V:
        if "P" in c.V:
            rows.append(("V", "(eta - center)' P (eta - center), P = " + _fmt(c.V["P"], 5)
                         + f", center = {_fmt(c.V.get('center'), 5)}"))
        elif "expression" in c.V:
            rows.append(("V", f"{c.V['expression']} (degree {c.V.get('degree', '?')} polynomial)"))
    for key in ("alpha1", "alpha2", "alpha3", "alpha4", "l_phi"):
        if key in c.constants:
            rows.append((key, _fmt(c.constants[key], 5)))
    test = c.constants.get("theorem2_test")
    if isinstance(test, dict):
        rows.append(("Theorem 2 test a4 > (a3 l_phi/2)^2",
                     f"{'holds' if test.get('holds') else 'fails'}: {_fmt(test.get('a4'))} vs {_fmt(test.get('rhs'))}"
                     + (f" ({test['note']})" if test.get("note") else "")))
    rows.append(("region", f"{c.region.get('kind')}: {c.region.get('description', '')}"))
    ver = c.verification or {}
    checks = [f"{k} = {_fmt(v)}" for k, v in ver.items() if not isinstance(v, (dict, list))]
    if checks:
        rows.append(("re-verification", "; ".join(checks)))
    claims = [claim["statement"] for claim in c.claims]
    blocks = [Block("h2", "The certificate"),
              Block("p", "What the proofs in this certificate support (each re-proved by `certify check`):"),
              Block("list", items=tuple(claims) if claims else ("no claim",)),
              Block("p", "How synthesis reached the verdict: " + c.reason),
              Block("table", rows=(("quantity", "value"),) + tuple(rows))]
    if c.notes:
        blocks.append(Block("list", items=tuple(c.notes)))
    if c.alternatives:
        blocks.append(Block("p", "Other policies for the free inputs (search log, not re-checked by certify check):"))
        blocks.append(Block("list", items=tuple(f"{a['policy']}: {a['verdict']} -- {a['reason']}" for a in c.alternatives)))
    return blocks


def _gamma_blocks(c: Certificate) -> list[Block]:
    """The gamma section, rendered from the full-state claim first, then the search that produced it.

    A fixed-input search checks a list of gammas (no bisection); a positive-feedback search bisects.
    A blank gamma_min always comes with its reason, and a claim for every gamma > 0 is never shown
    beside a "smallest gamma" as if one were needed.
    """
    blocks = [Block("h2", "CBF rate gamma_min")]
    g = c.gamma
    if not g:
        blocks.append(Block("p", "Not computed: the gamma_min stage did not run for this certificate (Theorem 2 only "
                                 "says 'gamma large enough'; certify's gamma stage finds the smallest gamma it can "
                                 "certify). Without it there is no full-state claim beyond what the claims above state."))
        return blocks
    claim = full_state_claim(c.claims)
    steps = g.get("steps") or []
    certified = [s for s in steps if s.get("outcome") == "certified"]
    rows = [("quantity", "value")]
    if claim is None:
        rows.append(("full-state claim", "none (no composite certificate of the closed loop)"))
        rows.append(("smallest certified gamma", "none: " + _first_clause(g.get("reason") or "no certified gamma")))
    elif claim["gamma"]["kind"] == "every" and claim["region"].get("kind") == "cascade-box":
        rows.append(("full-state claim", "every gamma > 0, from the cascade box (designed cascade: phi' = A_gamma phi "
                                         "keeps the angle in an arc away from the singular set; eta' = A_des eta)"))
        rows.append(("smallest certified gamma", "none needed: every gamma > 0 is covered"))
    elif claim["gamma"]["kind"] == "every":
        rows.append(("full-state claim", "every gamma > 0 (global linear cascade, Theorem 1)"))
        rows.append(("smallest certified gamma", "none needed: every gamma > 0 is covered"))
    else:
        rows.append(("full-state claim", "at gamma = " + ", ".join(f"{v:.5g}" for v in claim["gamma"]["values"])
                     + " only (the stored composite certificate)"))
        rows.append(("smallest certified gamma", _fmt(g.get("gamma_min"))))
    theorem = g.get("gamma_min_theorem")
    rows.append(("bound from Theorem 2's constants (sampled constants: an estimate)", _fmt(theorem) if theorem is not None
                 else "not available: " + str((g.get("theorem") or {}).get("reason") or "not estimated")))
    if g.get("gamma_matters") and steps:
        rows.append(("bisection", f"{len(steps)} steps, bracket {_fmt(g.get('bracket'))} (relative tolerance "
                                  f"{_fmt(g.get('tol'))})"))
    elif steps:
        rows.append(("gammas checked (fixed input, no bisection)",
                     f"{len(steps)}: composite W certified at {len(certified)} of them"))
    if claim is not None and isinstance(g.get("region"), dict):
        rows.append(("full-state region", f"{g['region'].get('kind')}: {g['region'].get('description', '')}"))
    if claim is not None and g.get("x0_in_region") is not None:
        rows.append(("x0 in the full-state region", _fmt(g["x0_in_region"])))
    blocks.append(Block("table", rows=tuple(rows)))
    if claim is not None and claim["gamma"]["kind"] == "at" and g.get("gamma_min") and theorem and \
            theorem > 1.001 * g["gamma_min"]:
        blocks.append(Block("p", f"The certified gamma_min is {theorem / g['gamma_min']:.3g} times "
                                 "smaller than the proof's bound."))
    if g.get("reason"):
        blocks.append(Block("p", _sentence(str(g["reason"]))))
    return blocks


def _first_clause(text: str) -> str:
    """The first clause of a reason (up to the first '; '), for a table cell."""
    return text.split("; ")[0]


def _validation_blocks(c: Certificate) -> list[Block]:
    """The validation section: the filter run from x0, the Monte Carlo batch (safety failures included), alarms."""
    blocks = [Block("h2", "Closed-loop validation")]
    v = c.validation
    if not v:
        blocks.append(Block("p", "Not run (validation off). `certify run FILE` simulates the declared filter from "
                                 "[simulation] x0 and runs Monte Carlo inside the certified region."))
        return blocks
    blocks.append(Block("p", "Simulations are evidence, not proofs: no verdict is ever turned to refuted by them."))
    run = v.get("filter_from_x0")
    if run:
        blocks.append(Block("table", rows=(
            ("filter from x0", "value"), ("controller", f"{run.get('controller')} ({run.get('description', '')})"),
            ("x0", _fmt(run.get("x0"))), ("horizon", f"{_fmt(run.get('t_final'))} s, dt = {_fmt(run.get('dt'))} s"
                                                 + (f" ({run['horizon_rule']})" if run.get("horizon_rule") else "")),
            ("step", run.get("dt_rule") or "-"),
            ("min h", _fmt(run.get("min_h"))), ("max |eta|", _fmt(run.get("max_abs_eta"))),
            ("final state", _fmt(run.get("final_state"))), ("bounded", f"{_fmt(run.get('bounded'))} "
                                                                      f"({run.get('bounded_reason', '')})"),
            ("converged", _fmt(run.get("converged"))), ("events", "; ".join(run.get("events") or []) or "none"))))
    mc = v.get("monte_carlo")
    if mc:
        blocks.append(Block("p", "Monte Carlo of mu = kappa(eta): " + str(mc.get("message") or mc.get("skipped", ""))))
    if mc and mc.get("inside"):
        rows = [("Monte Carlo", "inside the region", "just outside")]
        sides = (mc["inside"], mc.get("outside") or {})
        for label, key, pct in (("runs", "runs", False), ("bounded", "fraction_bounded", True),
                                ("converged", "fraction_converged", True), ("safe (h >= -1e-6)", "fraction_safe", True),
                                ("min h", "min_h", False), ("blow-ups", "blow_ups", False)):
            rows.append((label, *(f"{100 * side[key]:.0f} %" if pct and side.get(key) is not None
                                  else _fmt(side.get(key)) for side in sides)))
        rows.append(("gamma simulated", _fmt(mc.get("gamma")), ""))
        rows.append(("step", f"dt = {_fmt(mc.get('dt'))} s over {_fmt(mc.get('t_final'))} s: {mc.get('dt_rule', '-')}", ""))
        bound = f"rho = {_fmt(mc['rho'])}" if mc.get("rho") is not None else "a global region"
        rows.append(("initial states", f"{mc.get('initial_states', '-')}; max V inside = {_fmt(mc.get('inside_V_max'))}"
                     f", {bound}", f"V in {_fmt(mc.get('outside_V_range'))}" if mc.get("outside_V_range") else "-"))
        blocks.append(Block("table", rows=tuple(rows)))
        unsafe = [name for name, side in zip(("inside", "outside"), sides) if side.get("fraction_safe") not in (None, 1.0)]
        if unsafe:
            blocks.append(Block("p", "Safety failures: h < -1e-6 was reached in Monte Carlo runs "
                                + " and ".join(f"{name} (min h = {_fmt(side.get('min_h'))})" for name, side in
                                               zip(("inside", "outside"), sides) if name in unsafe) + "."
                                + (f" {mc['inside_starting_on_h_0']} of the inside runs start on the boundary h = 0 "
                                   "(phi = Gamma kappa(eta) is 0 where kappa = 0); from there the held input of a "
                                   "sampled control can take h below 0, by an amount that shrinks with dt."
                                   if mc.get("inside_starting_on_h_0") else "")))
    for key in ("alarm", "note"):
        if v.get(key):
            blocks.append(Block("p", f"{key.capitalize()}: {v[key]}"))
    return blocks


def report_blocks(problem: Problem, nf: NormalForm, certificate: Certificate,
                  figures: Sequence[str] = (), folder: str | Path | None = None) -> list[Block]:
    """Everything a report says, in order (renderers only format it).

    ``figures``: PNG names; with ``folder`` (where they are) the HTML embeds them as data URIs, so a
    copied report.html keeps its figures and loads nothing from anywhere.
    """
    c = certificate
    blocks = [Block("h1", f"{problem.title or problem.name} ({problem.name})"),
              Block("verdict", headline(c, nf), extra={"verdict": c.verdict, "lines": verdict_lines(c.to_json())})]
    blocks += _problem_blocks(problem)
    blocks += _normal_form_blocks(nf)
    blocks += _numbers_blocks(c)
    blocks += _gamma_blocks(c)
    blocks += _validation_blocks(c)
    blocks += [Block(**fields) for fields in input_bounds_blocks(c)]
    if figures:
        blocks.append(Block("h2", "Figures"))
        blocks += [_figure_block(name, folder) for name in figures]
    sha = (c.meta or {}).get("problem_sha256", "")
    software = (c.meta or {}).get("software", {})
    blocks.append(Block("h2", "Reproduce"))
    blocks.append(Block("pre", f"certify run {problem.source}\ncertify check certificate.json"))
    blocks.append(Block("p", f"Problem text sha256 {sha or '-'}; certificate format {c.to_json()['schema_version']}; "
                             + ", ".join(f"{k} {v}" for k, v in software.items())))
    return blocks


STANDARD_FIGURE = "filter-from-x0.png"
"""The standard figure of the declared filter's run from x0 (certify/report/standard_figure.py)."""

FIGURE_CAPTIONS = {STANDARD_FIGURE: "The declared filter from x0 (simulation evidence, not proof): h(t) and the "
                                    "boundary h = 0, the internal states, and each input with the reference "
                                    "pi_ref(x(t)) overlaid; shaded: the filter changes the reference."}


def _figure_block(name: str, folder: str | Path | None) -> Block:
    import base64

    extra: dict[str, Any] = {"caption": FIGURE_CAPTIONS.get(name, name)}
    if folder is not None and (Path(folder) / name).is_file():
        extra["png"] = base64.b64encode((Path(folder) / name).read_bytes()).decode("ascii")
    return Block("figure", name, extra=extra)


# ----------------------------------------------------------------------------------------
# renderers

def _md_cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def render_markdown(blocks: Sequence[Block]) -> str:
    out: list[str] = []
    for b in blocks:
        if b.kind == "h1":
            out.append(f"# {b.text}")
        elif b.kind == "h2":
            out.append(f"## {b.text}")
        elif b.kind == "verdict":
            cbf, yours = b.extra["lines"]
            out.append(f"> **{cbf}.**  \n> {yours}.\n>\n> {b.text}")
        elif b.kind == "p":
            out.append(b.text)
        elif b.kind == "math":
            out.append(f"$$\n{b.math.latex}\n$$")
        elif b.kind == "table":
            header, *rows = b.rows
            out.append("\n".join(["| " + " | ".join(map(_md_cell, header)) + " |",
                                  "|" + "---|" * len(header)]
                                 + ["| " + " | ".join(map(_md_cell, r)) + " |" for r in rows]))
        elif b.kind == "list":
            out.append("\n".join(f"- {item}" for item in b.items))
        elif b.kind == "pre":
            out.append(f"```\n{b.text}\n```")
        elif b.kind == "figure":
            out.append(f"![{b.text}]({b.text})")
    return "\n\n".join(out) + "\n"


_CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;max-width:60rem;margin:2rem auto;padding:0 1rem;
color:#1d2433;line-height:1.5}
h1{font-size:1.6rem;border-bottom:2px solid #d0d7e2;padding-bottom:.3rem}
h2{font-size:1.2rem;margin-top:2rem;color:#1f4e9c}
.verdict{padding:.8rem 1rem;border-left:6px solid;border-radius:4px;font-size:1.05rem}
.certified{background:#e8f6ec;border-color:#1e8449}.refuted{background:#fbeaea;border-color:#c0392b}
.inconclusive{background:#fff6e0;border-color:#d68910}
.label{font-weight:700;letter-spacing:.05em}
table{border-collapse:collapse;margin:.5rem 0;font-size:.92rem}
td,th{border:1px solid #d0d7e2;padding:.25rem .6rem;text-align:left;vertical-align:top}
th{background:#f0f3f8}
math[display=block]{margin:.6rem 0;overflow-x:auto;font-size:1.05rem}
pre{background:#f4f6f9;padding:.6rem;border-radius:4px;overflow-x:auto}
figure{margin:1rem 0}figure img{max-width:100%;border:1px solid #e1e6ee}
figcaption{font-size:.85rem;color:#5a6475}
code{background:#f0f3f8;padding:0 .2rem;border-radius:3px}
"""


def _inline(text: str) -> str:
    escaped = html.escape(text)
    return re.sub(r"`([^`]+)`", r"<code>\1</code>", escaped)


def render_html(blocks: Sequence[Block], title: str = "certify report") -> str:
    body: list[str] = []
    for b in blocks:
        if b.kind == "h1":
            body.append(f"<h1>{html.escape(b.text)}</h1>")
        elif b.kind == "h2":
            body.append(f"<h2>{html.escape(b.text)}</h2>")
        elif b.kind == "verdict":
            v = b.extra["verdict"]
            cbf, yours = b.extra["lines"]
            body.append(f'<p class="verdict {v}"><span class="label">{html.escape(cbf)}.</span><br>{_inline(yours)}.</p>'
                        f'<p>{_inline(b.text)}</p>')
        elif b.kind == "p":
            body.append(f"<p>{_inline(b.text)}</p>")
        elif b.kind == "math":
            body.append(f'<math display="block" alttext="{html.escape(b.math.latex)}">{b.math.mathml}</math>')
        elif b.kind == "table":
            header, *rows = b.rows
            body.append("<table><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in header) + "</tr>"
                        + "".join("<tr>" + "".join(f"<td>{_inline(cell)}</td>" for cell in r) + "</tr>" for r in rows)
                        + "</table>")
        elif b.kind == "list":
            body.append("<ul>" + "".join(f"<li>{_inline(i)}</li>" for i in b.items) + "</ul>")
        elif b.kind == "pre":
            body.append(f"<pre>{html.escape(b.text)}</pre>")
        elif b.kind == "figure":
            name = html.escape(b.text, quote=True)
            source = f"data:image/png;base64,{b.extra['png']}" if b.extra.get("png") else name
            caption = html.escape(b.extra.get("caption") or b.text)
            body.append(f'<figure><img src="{source}" alt="{name}"><figcaption>{caption}</figcaption></figure>')
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>\n"
            + "\n".join(body) + "\n</body></html>\n")


# ----------------------------------------------------------------------------------------
# files

def figures_in(folder: str | Path) -> list[str]:
    """PNG files next to the report, as relative names (sorted); not the phase diagrams ``sweep-*.png`` that
    ``certify sweep`` writes there (a rerun of ``certify run`` must not depend on whether a sweep ran)."""
    folder = Path(folder)
    return sorted(p.name for p in folder.glob("*.png") if not p.name.startswith("sweep-")) if folder.is_dir() else []


@dataclass(frozen=True)
class Report:
    """A rendered report (Markdown and HTML); shows itself in Jupyter."""

    problem: str
    markdown: str
    html: str

    def _repr_markdown_(self) -> str:
        return self.markdown

    def _repr_html_(self) -> str:
        return self.html

    def write(self, folder: str | Path) -> tuple[Path, Path]:
        """Write report.md and report.html into ``folder`` atomically; returns their paths."""
        folder = Path(folder)
        md, page = folder / "report.md", folder / "report.html"
        write_atomic(md, self.markdown)
        write_atomic(page, self.html)
        return md, page


def build_report(problem: Problem, nf: NormalForm, certificate: Certificate, figures: Sequence[str] = (),
                 folder: str | Path | None = None) -> Report:
    """The report; ``folder`` holds the ``figures`` (their PNG bytes are embedded in the HTML)."""
    blocks = report_blocks(problem, nf, certificate, figures, folder)
    return Report(problem.name, render_markdown(blocks),
                  render_html(blocks, title=f"certify: {problem.name} -- {certificate.verdict}"))


def write_report(outcome, out_dir: str | Path = "results") -> tuple[Path, Path]:
    """Write ``<out_dir>/<problem>/report.md`` and ``report.html`` for a ``RunOutcome``.

    The standard figure of the filter's run from x0 is drawn first when the outcome carries that run;
    figures in the folder (``*.png``) are linked from report.md and embedded in report.html.
    Returns the two paths.
    """
    folder = Path(out_dir) / outcome.problem.name
    run = (getattr(outcome, "runs", None) or {}).get("filter_from_x0")
    if run is not None:
        from certify.report.standard_figure import standard_figure

        standard_figure(outcome.problem, run, folder / STANDARD_FIGURE,
                        f"{outcome.problem.name}: {run.description}, gamma = {min(run.gamma):.4g}")
    if outcome.problem.has_input_bounds:
        from certify.report.input_bounds import FIGURE, bounded_figure

        bounded_figure(outcome.problem, folder / FIGURE)  # before build_report, which embeds the folder's figures
    report = build_report(outcome.problem, outcome.normal_form, outcome.certificate, figures_in(folder), folder)
    return report.write(folder)


__all__ = ["Report", "build_report", "headline", "render_html", "render_markdown", "report_blocks", "write_report"]
