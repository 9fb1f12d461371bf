"""Every notebook in notebooks/ runs top to bottom on the bundled data (nbclient, Debian's python3-nbclient),
each within a minute, and is committed with its outputs stripped."""
from __future__ import annotations

import time
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

ROOT = Path(__file__).resolve().parents[2]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
TIME_LIMIT_S = 60.0


def test_there_are_the_four_notebooks() -> None:
    assert {p.stem for p in NOTEBOOKS} >= {"impact", "calibration", "database", "rockfall_maps"}


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_committed_without_outputs(path: Path) -> None:
    nb = nbformat.read(path, as_version=4)
    for cell in nb.cells:
        if cell.cell_type == "code":
            assert not cell.outputs and cell.execution_count is None, f"{path.name}: outputs not stripped"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_runs_on_bundled_data(path: Path) -> None:
    nb = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(nb, timeout=int(2 * TIME_LIMIT_S), kernel_name="python3",
                                     resources={"metadata": {"path": str(path.parent)}})
    t0 = time.perf_counter()
    client.execute()          # raises CellExecutionError naming the failing cell
    wall = time.perf_counter() - t0
    assert wall < TIME_LIMIT_S, f"{path.name} took {wall:.0f} s"
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs if o.get("output_type") == "error"]
    assert not errors
