"""The notebooks run top to bottom (shortened with DRAKE_MANIFOLD_FAST=1), are stored without
outputs and leave the work tree as it was; the executed walk notebook holds its Meshcat
recording."""

import os
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((Path(__file__).resolve().parent.parent / "notebooks").glob("*.ipynb"))


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_runs(path, tmp_path, monkeypatch, unchanged_work_tree):
    notebook = nbformat.read(path, as_version=4)
    assert all(not cell.get("outputs") for cell in notebook.cells if cell.cell_type == "code"), (
        f"{path.name} is stored with outputs; clear them"
    )
    monkeypatch.setenv("DRAKE_MANIFOLD_FAST", "1")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.setenv("DRAKE_MANIFOLD_NO_PROGRESS", "1")
    client = NotebookClient(
        notebook,
        timeout=600,
        kernel_name="python3",
        resources={"metadata": {"path": str(tmp_path)}},
    )
    client.execute(env=dict(os.environ))
    if path.name.startswith("02_"):
        pages = [
            output["data"]["text/html"]
            for cell in notebook.cells
            for output in cell.get("outputs", [])
            if "text/html" in output.get("data", {})
        ]
        embedded = [p for p in pages if p.startswith("<iframe srcdoc=") and len(p) > 100_000]
        assert embedded, "the walk notebook's output holds no embedded Meshcat recording"
        # The recording itself (Meshcat's animation), not only an empty scene.
        assert "animation" in embedded[0]
