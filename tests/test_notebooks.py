"""Execute both notebooks (nbclient, quick mode) in a kernel of this interpreter and check what they write."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import matplotlib.image as mpimg
import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"


def _execute(name: str, out: Path, monkeypatch, **env: str):
    """Run a notebook in quick mode; returns the executed notebook. The kernel inherits the environment."""
    monkeypatch.setenv("HUMANPRED_QUICK", "1")
    monkeypatch.setenv("HUMANPRED_OUT", str(out))
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "1")
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    nbclient.NotebookClient(nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(out)}}
                            ).execute()
    first = "".join(o.get("text", "") for o in nb.cells[1].outputs if o.get("output_type") == "stream")
    # the kernel runs this interpreter (jupyter_client maps the spec's "python" to sys.executable)
    assert first.split(" | ")[0].strip() == sys.executable
    assert "| quick |" in first
    return nb


@pytest.mark.parametrize("name", ["walkthrough.ipynb", "reproduce.ipynb"])
def test_committed_notebooks_have_no_outputs(name):
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    for cell in nb.cells:
        if cell.cell_type == "code":
            assert cell.outputs == [] and cell.execution_count is None


@pytest.mark.slow
def test_walkthrough_runs(tmp_path, monkeypatch, shared_data):
    nb = _execute("walkthrough.ipynb", tmp_path, monkeypatch, HUMANPRED_DATA=str(shared_data))
    text = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.outputs)
    assert "hdm05_reach" in text and "SQP: success=" in text and "ja_trajopt" in text
    for png in ("theta.png", "prediction.png"):
        assert mpimg.imread(tmp_path / png).ndim == 3
    page = (tmp_path / "walkthrough.html").read_text()
    assert "<html" in page.lower() and len(page) > 10_000


@pytest.mark.slow
def test_reproduce_notebook_runs(tmp_path, monkeypatch):
    nb = _execute("reproduce.ipynb", tmp_path, monkeypatch, HUMANPRED_REPRODUCE_DATA="synthetic-reaches",
                  HUMANPRED_JOBS="1")
    res = json.loads((tmp_path / "results.json").read_text())
    assert {"fig4_theta", "fig5_training_size", "fig6_arm", "reach_1s", "claims"} <= set(res)
    assert res["config"]["quick"] is True
    for name in res["figures"]:
        assert mpimg.imread(tmp_path / name).ndim == 3
    images = sum(1 for o in nb.cells[-1].outputs if "image/png" in o.get("data", {}))
    assert images == len(res["figures"]) > 5
    assert any("text/markdown" in o.get("data", {}) for c in nb.cells for o in getattr(c, "outputs", []))
