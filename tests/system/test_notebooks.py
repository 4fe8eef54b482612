"""The notebooks in notebooks/ run headless (nbclient, kernel python3) and are committed without outputs."""

from __future__ import annotations

from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat", reason="pip install -e '.[test]' (nbformat, nbclient, ipykernel)")

ROOT = Path(__file__).resolve().parents[2]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))


def test_there_is_a_notebook_per_paper_example():
    names = {p.stem for p in NOTEBOOKS}
    assert {"linear-siso", "cartpole-drag", "linear-mimo", "cartpole-mimo", "declare-your-own"} <= names


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_committed_without_outputs(path):
    nb = nbformat.read(path, as_version=4)
    for index, cell in enumerate(nb.cells):
        if cell.cell_type == "code":
            assert cell.outputs == [] and cell.execution_count is None, (
                f"{path.name} cell {index} has outputs: clear them before committing "
                "(jupyter nbconvert --clear-output --inplace notebooks/*.ipynb)")


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs(path, tmp_path):
    from jupyter_client.kernelspec import find_kernel_specs
    from nbclient import NotebookClient

    if "python3" not in find_kernel_specs():
        pytest.fail("no 'python3' Jupyter kernel: install ipykernel in this environment (pip install -e '.[test]'); "
                    "the test does not install kernels itself")
    nb = nbformat.read(path, as_version=4)
    # run in a scratch folder (figures a notebook writes land there, not in notebooks/); the notebooks find
    # the bundled problems as ./problems, so link them in
    (tmp_path / "problems").symlink_to(path.parent.parent / "problems", target_is_directory=True)
    NotebookClient(nb, kernel_name="python3", timeout=120, resources={"metadata": {"path": str(tmp_path)}}).execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs if o.output_type == "error"]
    assert not errors
