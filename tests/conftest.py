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


# The costliest modules (seconds on 2 idle cores, from --durations), scheduled first: with --dist loadfile a module
# runs on one worker, and a long one picked up last would leave the other worker idle (longest first balances
# the two). pyproject.toml's addopts turns off xdist's own reordering by test count (--no-loadscope-reorder).
SLOW_FIRST = (
    "system/test_trust_suite.py",
    "system/test_rerun_clean.py",
    "system/test_nonlinear_suite.py",
    "synthesis/test_kappa_alternation.py",
    "system/test_notebooks.py",
    "gamma/test_gamma_tight.py",
    "synthesis/test_alternation.py",
)


def pytest_collection_modifyitems(session, config, items):
    """Modules in SLOW_FIRST first (in that order), then the others in collection order; a module's tests keep
    their order."""
    rank = {f"tests/{name}": index for index, name in enumerate(SLOW_FIRST)}
    items.sort(key=lambda item: rank.get(item.nodeid.split("::", 1)[0], len(rank)))
