"""The notebooks run at tiny sizes and their .ipynb twins match the jupytext .py sources."""

from pathlib import Path

import jupytext
import nbformat
import pytest
from nbclient import NotebookClient

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = ["fitness_landscape", "transfer_anatomy"]


def with_parameters(nb, **params):
    for cell in nb.cells:
        if "parameters" in cell.metadata.get("tags", []):
            cell.source += "\n" + "\n".join(f"{k} = {v!r}" for k, v in params.items())
            return nb
    raise AssertionError("no cell tagged 'parameters'")


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_ipynb_matches_py(name):
    py = jupytext.read(ROOT / "notebooks" / f"{name}.py")
    ipynb = nbformat.read(ROOT / "notebooks" / f"{name}.ipynb", as_version=4)
    assert [c.source for c in py.cells] == [c.source for c in ipynb.cells], f"run: jupytext --sync notebooks/{name}.py"


@pytest.mark.parametrize("name,own_run", [("fitness_landscape", False), ("transfer_anatomy", False),
                                          pytest.param("transfer_anatomy", True, marks=pytest.mark.slow)])
def test_notebook_runs(name, own_run, smoke_run, tmp_path):
    """On the shared smoke run folder (read-only); with no run folder (slow) a notebook makes its small run
    itself (explore.small_run, the same pipeline)."""
    nb = jupytext.read(ROOT / "notebooks" / f"{name}.py")
    params = {"save_dir": str(tmp_path)}
    if not own_run:
        params["run_dir"] = str(smoke_run[0])
    if name == "fitness_landscape":
        params["grid"] = 3
    with_parameters(nb, **params)
    before = sorted((p.name, p.stat().st_mtime_ns) for p in smoke_run[0].rglob("*"))
    NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(ROOT)}}).execute()
    pngs = sorted(p.name for p in tmp_path.glob("*.png"))
    assert len(pngs) >= 3, pngs
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if o.output_type == "error"]
    assert not errors
    assert sorted((p.name, p.stat().st_mtime_ns) for p in smoke_run[0].rglob("*")) == before  # read-only
