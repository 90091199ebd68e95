"""The notebooks run without edits on the tiny synthetic data and produce figures."""

from __future__ import annotations

import os
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((Path(__file__).parent.parent / "notebooks").glob("*.ipynb"))


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_executes_and_draws(path: Path, tiny_data: dict, tmp_path: Path,
                                     monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("HYKEY_NOTEBOOK_DATA", str(Path(tiny_data["robotic"]).parent))
    # 03_sweep_results: an empty study store, so that it runs the sweeps at tiny scale in tmp_path
    monkeypatch.setenv("HYKEY_NOTEBOOK_STORAGE", f"sqlite:///{tmp_path / 'studies.db'}")
    monkeypatch.setenv("HYKEY_NOTEBOOK_WORK", str(tmp_path / "sweeps"))
    monkeypatch.delenv("MPLBACKEND", raising=False)  # the kernel draws inline figures
    notebook = nbformat.read(path, as_version=4)
    assert all(not c.get("outputs") for c in notebook.cells if c.cell_type == "code"), "commit notebooks clean"
    NotebookClient(notebook, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}},
                   env=dict(os.environ)).execute()
    images = [o for c in notebook.cells if c.cell_type == "code" for o in c.outputs
              if "image/png" in o.get("data", {})]
    assert len(images) >= 2
