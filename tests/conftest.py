import os
import sys
from pathlib import Path

# tests/ mirrors certify/ in subfolders; every test imports the shared helpers from here.
sys.path.insert(0, str(Path(__file__).resolve().parent))

# Plots are written to files only; never try to open a window.
os.environ.setdefault("MPLBACKEND", "Agg")


import pytest  # noqa: E402


@pytest.fixture(autouse=True, scope="session")
def _scratch_under_pytest(tmp_path_factory):
    """Shared runs (helpers.bundled_run, helpers.session_once) write under pytest's session folder, which pytest
    prunes. Under xdist each worker's base folder is <session>/popen-gwN: the workers share <session>/once."""
    import helpers

    helpers.SCRATCH = tmp_path_factory.mktemp("shared")
    if os.environ.get("PYTEST_XDIST_WORKER"):
        helpers.SHARED = tmp_path_factory.getbasetemp().parent / "once"
        helpers.SHARED.mkdir(exist_ok=True)
    else:
        helpers.SHARED = tmp_path_factory.mktemp("once")
    yield
