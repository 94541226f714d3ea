"""experiments/tutorial.ipynb runs from top to bottom (nbclient), so the Python API it shows
(load a log, filter, map, plot, export) keeps working."""

from __future__ import annotations

import os

import nbformat
import pytest
from nbclient import NotebookClient

from tests.conftest import REPO
from workbench.io.registry import load

NOTEBOOK = REPO / "experiments" / "tutorial.ipynb"


@pytest.mark.slow
def test_the_tutorial_notebook_runs_and_writes_its_exports(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]))
    monkeypatch.setenv("WORKBENCH_RENDERER", "matplotlib")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    client = NotebookClient(
        nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    )
    client.execute()  # raises CellExecutionError naming the cell that failed
    text = "".join(
        out.get("text", "") for cell in nb.cells if cell.cell_type == "code" for out in cell.outputs
    )
    assert "150 scans x 361 beams" in text and "reject: precision" in text
    images = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs if "data" in o]
    assert sum("image/png" in o["data"] for o in images) == 2
    out = tmp_path / "tutorial-out"
    layers = load(out / "height.tif")
    assert layers.shape[0] > 10
    assert (out / "nav2" / "obstacles.pgm").exists()
    assert load(out / "cloud.pcd")["x"].size > 1000
