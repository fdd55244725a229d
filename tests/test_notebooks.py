"""The notebooks in notebooks/ run top to bottom on their default (reduced) settings.

Each is executed in a fresh Jupyter kernel by nbclient; a cell that raises fails the test
with the cell's traceback. Nothing is written back: the notebooks stay output-free in git.
Marked slow (about 1-4 minutes each on 2 cores); .ci/run runs them.
"""

import pathlib
import re

import nbclient
import nbformat
import pytest

NOTEBOOKS = sorted((pathlib.Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))


def test_the_notebooks_are_numbered():
    assert [p.name[:2] for p in NOTEBOOKS] == ["01", "02", "03", "04", "05", "06"], NOTEBOOKS


def test_notebooks_are_stored_without_outputs():
    for path in NOTEBOOKS:
        nb = nbformat.read(path, as_version=4)
        nbformat.validate(nb)
        for cell in nb.cells:
            if cell.cell_type == "code":
                assert cell.outputs == [] and cell.execution_count is None, f"{path.name}: strip the outputs before committing"


def test_notebooks_use_the_public_api_only():
    """The notebooks document the public API: no private modules, no optimize/ internals."""
    for path in NOTEBOOKS:
        src = "\n".join(c.source for c in nbformat.read(path, as_version=4).cells if c.cell_type == "code")
        assert "import clutchjax as cj" in src, path.name
        for bad in (r"from clutchjax\.", r"import clutchjax\.", r"\boptimize\.", r"cj\._(?!_)"):
            assert not re.search(bad, src), f"{path.name} uses {bad!r}"


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs_top_to_bottom(path, tmp_path, monkeypatch):
    # the kernel runs in tmp_path; a notebook that reads committed results finds the
    # repository through this variable (clutchjax may be installed away from it)
    monkeypatch.setenv("CLUTCHJAX_REPOSITORY", str(path.parents[1]))
    nb = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(nb, timeout=900, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}})
    client.execute()  # raises CellExecutionError, with the cell's traceback, on the first failing cell
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs if o.output_type == "error"]
    assert not errors
