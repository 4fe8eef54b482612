"""Reports: Markdown + self-contained HTML per problem, verdicts in words, `certify report` CLI."""

from __future__ import annotations

import base64
import json
import re
from dataclasses import replace
from html.parser import HTMLParser

import pytest

import certify as cf
from certify.cli import main
from certify.pipeline.run import run_problem
from certify.report.document import build_report, headline, write_report


@pytest.fixture(scope="module")
def nonminphase():
    return run_problem(cf.load_problem("problems/linear-siso-nonminphase.toml"), validation=False)


@pytest.fixture(scope="module")
def minphase():
    return run_problem(cf.load_problem("problems/linear-siso-minphase.toml"), validation=False)


def test_refuted_headline_names_the_drifting_state(nonminphase):
    text = headline(nonminphase.certificate, nonminphase.normal_form)
    assert text.startswith("Not minimum phase (global sense)")
    assert "The states that drift: x3" in text
    assert "whatever the filter does" in text


def test_certified_headline_says_bounded_for_every_gamma(minphase):
    text = headline(minphase.certificate, minphase.normal_form)
    assert text.startswith("The CBF zero dynamics converge") and "Def. 3, fixed virtual input" in text
    assert "mu = mu_e = 7.5" in text
    assert "The whole state of the CBF-constrained system stays bounded" in text and "for every gamma > 0" in text


def test_validation_sentence_when_the_state_blows_up(nonminphase):
    run = {"controller": "filter", "min_h": 1e-9, "safe": True, "bounded": False, "bounded_reason": "blow-up"}
    text = headline(nonminphase.certificate.with_(validation={"filter_from_x0": run}), nonminphase.normal_form)
    assert "kept h >= 0" in text and "did NOT stay bounded (blow-up)" in text


def test_report_files_markdown_and_html(tmp_path, minphase):
    folder = tmp_path / minphase.problem.name
    folder.mkdir()
    (folder / "some-figure.png").write_bytes(b"\x89PNG\r\n\x1a\n")
    md_path, html_path = write_report(replace(minphase, certificate=minphase.certificate.with_(gamma=None)), tmp_path)
    md, page = md_path.read_text(), html_path.read_text()
    for needle in ("## The problem", "## Normal form and zero dynamics", "## The certificate", "## CBF rate gamma_min",
                   "## Closed-loop validation", "![some-figure.png](some-figure.png)", "alpha4", "Not computed"):
        assert needle in md, needle
    assert "$$\n\\dot{x} =" in md and r"\dot{\eta}_{1} &= - \eta_{1} + \frac{\mu}{3}" in md
    # self-contained HTML: no scripts or remote assets; the figure embedded as a data URI; formulas as MathML
    assert "<script" not in page and "http://" not in page and "https://" not in page
    embedded = base64.b64encode(b"\x89PNG\r\n\x1a\n").decode()
    assert f'<img src="data:image/png;base64,{embedded}" alt="some-figure.png"' in page
    assert '<img src="some-figure.png"' not in page and '<math display="block"' in page
    assert 'class="verdict certified"' in page
    parser = HTMLParser()
    parser.feed(page)  # well-formed enough to parse
    assert not list(tmp_path.glob(f"{minphase.problem.name}/.*.tmp")), "temporary files left behind"


def test_gamma_section_when_the_gamma_stage_ran(minphase):
    certificate = minphase.certificate.with_(gamma={"gamma_min": 2.0, "gamma_min_theorem": 50.0, "bracket": [1.9, 2.0],
                                                    "gamma_matters": True, "reason": "bisection"})
    report = build_report(minphase.problem, minphase.normal_form, certificate)
    # the claims of this certificate cover every gamma > 0 (global linear cascade): no smallest gamma is needed,
    # whatever the gamma search stored, and no "times smaller" comparison is drawn
    assert "| full-state claim | every gamma > 0 (global linear cascade, Theorem 1) |" in report.markdown
    assert "| smallest certified gamma | none needed: every gamma > 0 is covered |" in report.markdown
    assert "| bound from Theorem 2's constants (sampled constants: an estimate) | 50 |" in report.markdown
    assert "times smaller" not in report.markdown


def test_gamma_section_gives_a_reason_for_every_blank(minphase):
    certificate = minphase.certificate.with_(gamma={"gamma_min": None, "gamma_min_theorem": None, "gamma_matters": False,
                                                    "theorem": {"reason": "no alpha constants"},
                                                    "steps": [{"gamma": 1.0, "outcome": "not certified"}],
                                                    "reason": "fixed input; not at 1"})
    markdown = build_report(minphase.problem, minphase.normal_form, certificate).markdown
    assert "| bound from Theorem 2's constants (sampled constants: an estimate) | not available: no alpha constants |" \
        in markdown
    assert "| gammas checked (fixed input, no bisection) | 1: composite W certified at 0 of them |" in markdown
    assert "bisection bracket" not in markdown


def test_certify_report_cli_runs_then_reuses(tmp_path, capsys):
    assert main(["report", "problems/linear-siso-minphase.toml", "--out", str(tmp_path), "--no-validation"]) == 0
    out = capsys.readouterr().out
    folder = tmp_path / "linear-siso-minphase"
    assert str(folder / "report.md") in out and str(folder / "report.html") in out
    assert (folder / "certificate.json").exists()
    stamp = (folder / "certificate.json").stat().st_mtime_ns
    assert main(["report", "problems/linear-siso-minphase.toml", "--out", str(tmp_path), "--json"]) == 0
    record = json.loads(capsys.readouterr().out)
    assert record["verdict"] == "certified"
    assert (folder / "certificate.json").stat().st_mtime_ns == stamp, "an up-to-date certificate was recomputed"


def test_stale_certificate_is_recomputed(tmp_path, capsys):
    folder = tmp_path / "linear-siso-minphase"
    folder.mkdir()
    (folder / "certificate.json").write_text(json.dumps({"verdict": "refuted", "meta": {"problem_sha256": "0" * 64}}))
    assert main(["report", "problems/linear-siso-minphase.toml", "--out", str(tmp_path), "--no-validation"]) == 0
    assert "re-running" in capsys.readouterr().err
    assert json.loads((folder / "certificate.json").read_text())["verdict"] == "certified"


def test_report_cli_bad_input(tmp_path, capsys):
    assert main(["report", str(tmp_path / "missing.toml")]) == 2
    assert "file not found" in capsys.readouterr().err


def test_jupyter_displays(minphase):
    assert "**Certificate for linear-siso-minphase**" in minphase.certificate._repr_markdown_()
    latex = minphase.normal_form._repr_latex_()
    assert latex.startswith("$$") and r"\begin{aligned}" in latex
    assert "Normal form of linear-siso-minphase" in minphase.normal_form._repr_markdown_()
    assert re.search(r"\| region \| global", cf.render_report(minphase).markdown)


def test_mathml_products_keep_a_space_between_names():
    import sympy

    from certify.report.document import _mathml

    thetadot, theta = sympy.symbols("thetadot theta")
    markup = _mathml(-20 * thetadot * sympy.sin(theta))
    assert markup.count('<mspace width="0.17em"/>') == 2  # 20 . thetadot . sin(theta)
    assert "<mi>thetadot</mi><mo>&InvisibleTimes;</mo><mrow>" not in markup
