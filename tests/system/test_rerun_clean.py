"""`certify run problems/` on an unchanged checkout rewrites results/ byte for byte (a rerun leaves git clean).

The committed certificates, reports and figures are deterministic: timings and machine facts go to
the uncommitted run-info.json (see .gitignore), the gamma_min refinement is a fixed number of
bisection steps, not a time budget, and every random draw has a fixed seed. The run is done in a
temporary copy of the problems folder, exactly as a user would type it, and compared with results/.
"""

from __future__ import annotations

import filecmp
import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "results"
NOT_WRITTEN_BY_RUN = {"verdicts.json", "benchmarks.md"}  # written by tests/system/test_results.py and benchmarks/


def _committed_files() -> set[str]:
    return {str(p.relative_to(RESULTS)) for p in RESULTS.rglob("*") if p.is_file()
            and p.name != "run-info.json" and p.name not in NOT_WRITTEN_BY_RUN
            and not p.name.startswith("sweep-")}  # phase diagrams: written by `certify sweep`, not by run


def test_a_rerun_reproduces_the_committed_results(tmp_path):
    shutil.copytree(ROOT / "problems", tmp_path / "problems")
    env = {**os.environ, "PYTHONHASHSEED": "random"}  # set order must not leak into the output either
    done = subprocess.run([sys.executable, "-m", "certify", "run", "problems", "--out", "results", "--quiet"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=400, env=env)
    assert done.returncode == 0, done.stderr[-2000:]
    fresh = tmp_path / "results"
    written = {str(p.relative_to(fresh)) for p in fresh.rglob("*") if p.is_file() and p.name != "run-info.json"}
    assert written == _committed_files(), ("files written and files committed differ: regenerate results/ with "
                                           "`certify run problems/ --out results` and commit")
    differing = [name for name in sorted(written) if not filecmp.cmp(fresh / name, RESULTS / name, shallow=False)]
    assert not differing, (f"a rerun changed {differing}: either an output is not deterministic (a timing, a time "
                           "budget, an unseeded draw, a path) or results/ is stale (regenerate and commit)")


def test_every_committed_report_has_a_figure_embedded():
    for folder in sorted(p for p in RESULTS.iterdir() if p.is_dir()):
        assert (folder / "filter-from-x0.png").is_file(), folder.name
        page = (folder / "report.html").read_text()
        assert "data:image/png;base64," in page and "http://" not in page and "https://" not in page, folder.name
        assert "![filter-from-x0.png](filter-from-x0.png)" in (folder / "report.md").read_text(), folder.name
