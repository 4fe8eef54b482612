"""The bundled problems' verdicts match the committed table results/verdicts.json.

Regenerate the table after an intended verdict change with
``python tests/system/test_results.py --write`` (runs ``certify run problems/ --no-validation``).
The pipeline run here is shared with tests/certificate/test_schema.py (``bundled_run``).
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # helpers, when run as a script
from helpers import bundled_run  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
TABLE = ROOT / "results" / "verdicts.json"
REGENERATE = "python tests/system/test_results.py --write"


def entry(record: dict) -> dict[str, str | None]:
    """A problem's row: verdict and condition, and the filter-feasibility verdict under [inputs] bounds."""
    row = {"verdict": record["verdict"], "condition": record.get("condition")}
    if record.get("feasibility"):
        row["feasibility"] = record["feasibility"]
    return row


def current_table() -> dict[str, dict[str, str | None]]:
    _, records, _ = bundled_run()
    return {r["problem"]: entry(r) for r in records}


def test_verdicts_match_the_committed_table():
    assert TABLE.exists(), f"{TABLE} is missing: run `{REGENERATE}`"
    committed = json.loads(TABLE.read_text())["verdicts"]
    current = current_table()
    _, _, failures = bundled_run()
    assert not failures, "certify run failed on bundled problems:\n" + "\n".join(failures)
    missing = sorted(set(current) - set(committed))
    assert not missing, f"problems without a committed verdict: {missing}; run `{REGENERATE}`"
    gone = sorted(set(committed) - set(current))
    assert not gone, f"results/verdicts.json lists problems that no longer exist: {gone}; run `{REGENERATE}`"
    changed = {name: (committed[name], current[name]) for name in current if committed[name] != current[name]}
    assert not changed, (f"verdicts differ from results/verdicts.json (committed, now): {changed}; if intended, "
                         f"run `{REGENERATE}` and commit the table")


def test_every_problem_wrote_a_certificate():
    out, records, _ = bundled_run()
    for record in records:
        assert (out / record["problem"] / "certificate.json").exists(), record["problem"]


def _table_one_by_one() -> dict[str, dict[str, str | None]]:
    """Each problem on its own, so that one crashing problem does not hide the others' verdicts."""
    table = {}
    scratch = tempfile.TemporaryDirectory(prefix="certify-results-")  # removed when the table is built
    out = Path(scratch.name)
    for path in sorted((ROOT / "problems").glob("*.toml")):
        done = subprocess.run([sys.executable, "-m", "certify", "run", str(path), "--out", str(out), "--no-validation",
                               "--json"], capture_output=True, text=True, cwd=ROOT, timeout=300)
        if done.returncode != 0:
            print(f"NOT RECORDED {path.name}: certify run failed: {done.stderr.strip().splitlines()[-1:]}")
            continue
        record = json.loads(done.stdout)
        table[record["problem"]] = entry(record)
    scratch.cleanup()
    return table


if __name__ == "__main__":
    if "--write" not in sys.argv:
        sys.exit(f"usage: {REGENERATE}")
    table = {"generated_by": REGENERATE, "validation": False, "verdicts": dict(sorted(_table_one_by_one().items()))}
    TABLE.write_text(json.dumps(table, indent=2) + "\n")
    print(f"wrote {TABLE}")
