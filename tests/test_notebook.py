"""notebooks/eef_vs_full_joint.ipynb runs top to bottom at its small size and saves its figures."""

from __future__ import annotations

from pathlib import Path

import pytest

NOTEBOOK = Path(__file__).resolve().parent.parent / "notebooks" / "eef_vs_full_joint.ipynb"
FIGURES = ("latency_by_mode.png", "eef_error_vs_occlusion.png", "metaworld_success_by_mode.png")


@pytest.mark.slow
def test_notebook_executes_and_saves_its_figures(tmp_path, monkeypatch):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    pytest.importorskip("metaworld")  # the Sawyer model comes from Meta-World
    monkeypatch.setenv("ECFLOW_NOTEBOOK_SIZE", "small")
    monkeypatch.setenv("ECFLOW_NOTEBOOK_FIGURES", str(tmp_path))
    nb = nbformat.read(NOTEBOOK, as_version=4)
    nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                            resources={"metadata": {"path": str(NOTEBOOK.parent)}}).execute()
    import matplotlib.image as mpimg

    for name in FIGURES:
        image = mpimg.imread(tmp_path / name)
        assert image.shape[0] > 200 and image.shape[1] > 500 and image.std() > 0.01  # drawn, not blank
    text = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []))
    assert "size small" in text and "missing" not in text  # every results file it reads is committed
