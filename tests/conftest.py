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
    """Shared runs (helpers.bundled_run) write under pytest's session folder, which pytest prunes."""
    import helpers

    helpers.SCRATCH = tmp_path_factory.mktemp("shared")
    yield
