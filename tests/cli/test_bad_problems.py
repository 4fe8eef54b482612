"""The bad-input catalogue: every malformed file gets one exact, one-line error and exit 2."""

import subprocess
import sys
from pathlib import Path

import pytest
from helpers import BAD_PROBLEMS, ROOT

from certify.cli import main

BAD = sorted(BAD_PROBLEMS.glob("*.toml"))


def expected_message(path: Path) -> str:
    for line in path.read_text().splitlines():
        if line.startswith("# expect: "):
            return line[len("# expect: "):].replace("{file}", str(path))
    raise AssertionError(f"{path} has no '# expect:' line")


def test_catalogue_is_large():
    assert len(BAD) >= 30


@pytest.mark.parametrize("path", BAD, ids=[p.stem for p in BAD])
def test_bad_problem_gives_exact_one_line_error(path, capsys):
    code = main(["analyze", str(path)])
    captured = capsys.readouterr()
    assert code == 2
    assert captured.out == ""
    assert captured.err.strip() == expected_message(path)
    assert captured.err.count("\n") == 1
    assert "Traceback" not in captured.err


@pytest.mark.parametrize("name", ["import", "huge-exponent", "no-relative-degree", "toml-syntax"])
def test_cli_process_exits_2_without_traceback(name, tmp_path):
    path = BAD_PROBLEMS / f"{name}.toml"
    done = subprocess.run([sys.executable, "-m", "certify", "analyze", str(path)], capture_output=True,
                          text=True, cwd=tmp_path, timeout=120)
    assert done.returncode == 2
    assert "Traceback" not in done.stderr
    assert done.stderr.strip() == expected_message(path)
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_docs_table_lists_every_case():
    table = (ROOT / "docs" / "bad-input.md").read_text()
    missing = [p.name for p in BAD if f"`{p.name}`" not in table]
    assert missing == []
