"""The quickstart notebook runs headless from top to bottom, in this virtual environment's Python, and
draws its convergence plot."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK = ROOT / "studies" / "notebooks" / "quickstart.ipynb"


@pytest.fixture
def venv_kernel(tmp_path, monkeypatch) -> str:
    """A kernelspec ``python3`` that starts *this* interpreter (the venv's), found first on JUPYTER_PATH,
    so a ``python3`` kernel installed elsewhere on the machine cannot take its place."""
    spec = tmp_path / "jupyter" / "kernels" / "python3"
    spec.mkdir(parents=True)
    (spec / "kernel.json").write_text(json.dumps({
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "Python 3 (drake_bpo venv)", "language": "python"}))
    monkeypatch.setenv("JUPYTER_PATH", str(tmp_path / "jupyter"))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    return "python3"


def test_quickstart_notebook_runs_and_plots(venv_kernel, tmp_path):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    pytest.importorskip("ipykernel")

    nb = nbformat.read(NOTEBOOK, as_version=4)
    assert nb.metadata["kernelspec"]["name"] == "python3"
    # First, in this run only: which interpreter the kernel is.
    nb.cells.insert(0, nbformat.v4.new_code_cell("import sys; print(sys.prefix)"))
    work = tmp_path / "run"  # the notebook writes out/quickstart.html relative to its working folder
    work.mkdir()
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name=venv_kernel,
                                     resources={"metadata": {"path": str(work)}})
    client.execute()  # raises CellExecutionError naming the cell on the first error

    assert nb.cells[0].outputs[0]["text"].strip() == sys.prefix
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors, errors
    (plot_cell,) = [c for c in nb.cells if "convergence" in c.metadata.get("tags", [])]
    images = [o for o in plot_cell.outputs if "image/png" in o.get("data", {})]
    assert images, f"the convergence cell has no image output: {plot_cell.outputs}"
    assert len(images[0]["data"]["image/png"]) > 5000  # base64 PNG of a real plot, not an empty figure
    html = work / "out" / "quickstart.html"
    assert html.is_file() and html.stat().st_size > 100_000
