"""Every notebook of the documentation executes, and its plots are there.

The notebooks are MyST Markdown files (``docs/notebooks/*.md``), read with jupytext
and executed with nbclient on a Python kernel, each in a temporary working folder.
A cell that raises fails the test with the cell and its traceback. The docs build
(``sphinx-build``, myst-nb) executes them too; ``tests/test_docs.py`` renders them
without running.
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # each notebook runs a simulation: seconds to a minute

NOTEBOOKS = sorted(p for p in (Path(__file__).resolve().parents[1] / "docs" / "notebooks")
                   .glob("*.md") if p.name != "index.md")
#: figures each notebook draws (its plots are looked at in the rendered page)
FIGURES = {"quickstart": 2, "own_data": 1, "error_model": 2, "tight_coupling": 2,
           "gravimetry": 1, "monte_carlo": 2}
#: a notebook is meant to run in under a minute on a 2-core machine; the bound here
#: leaves room for a machine shared with other jobs
WALL_LIMIT_S = 240.0


def test_every_notebook_is_listed():
    assert sorted(p.stem for p in NOTEBOOKS) == sorted(FIGURES)
    index = (NOTEBOOKS[0].parent / "index.md").read_text()
    for stem in FIGURES:
        assert f"\n{stem}\n" in index, stem


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_executes(path, tmp_path):
    import jupytext
    from nbclient import NotebookClient

    nb = jupytext.read(path)
    client = NotebookClient(nb, timeout=600, kernel_name="python3",
                            resources={"metadata": {"path": str(tmp_path)}})
    start = time.perf_counter()
    client.execute()
    wall = time.perf_counter() - start
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.output_type == "error"]
    pngs = sum("image/png" in o.get("data", {}) for o in outputs)
    assert pngs == FIGURES[path.stem], f"{path.stem}: {pngs} figures"
    assert wall < WALL_LIMIT_S, f"{path.stem} took {wall:.0f} s"
