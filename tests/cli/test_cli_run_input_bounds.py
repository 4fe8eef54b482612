"""`certify run` on a problem with input bounds prints the filter-feasibility claim and writes a checkable file."""

import json

from certify.certificate.check import check_certificate
from certify.cli import main
from helpers import PROBLEMS


def test_run_prints_the_feasibility_claim(tmp_path, capsys):
    code = main(["run", str(PROBLEMS / "linear-siso-bounded.toml"), "--out", str(tmp_path), "--no-validation"])
    out = capsys.readouterr().out
    assert code == 0
    assert "input bounds (the verdict above ignores them): Under the input bounds u in [-3/2, 3/2], the CBF " \
           "condition cannot be met everywhere" in " ".join(out.split())
    data = json.loads((tmp_path / "linear-siso-bounded" / "certificate.json").read_text())
    # the LP's minimiser on S_phi = {x1 >= 0, 2 x1 + x2 >= 0}: mu_max = 1.5 + 6 - 10 = -2.5 by hand
    assert data["input_bounds"]["witness"][:2] == ["1", "-2"] and data["input_bounds"]["set"] == "cascade"
    assert data["input_bounds"]["mu_max_at_witness"] == "-5/2"
    assert check_certificate(data).passed
    report = (tmp_path / "linear-siso-bounded" / "report.md").read_text()
    assert "## Input bounds" in report and "input-bounds.png" in report
