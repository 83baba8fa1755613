"""The tutorial notebooks execute top to bottom (nbclient), so they never rot.

Each runs in a fresh kernel with the notebooks folder as working directory; outputs are not
written back. Timings on the project's 2-core CPU are in the notebooks' README section of
the project README; all of them take over 40 s there, so all are `slow`.
"""

import pathlib

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("matplotlib")

NOTEBOOKS = pathlib.Path(__file__).resolve().parent.parent / "notebooks"
NAMES = sorted(p.name for p in NOTEBOOKS.glob("[0-9][0-9]_*.ipynb"))


def test_notebooks_exist():
    assert {"01_single_wheelset_hunting.ipynb", "02_bogie_equilibria_and_hopf.ipynb",
            "03_limit_cycles_shooting_floquet.ipynb"} <= set(NAMES)


@pytest.mark.parametrize("name", NAMES)
def test_notebook_structure(name):
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    assert nb.cells[0].cell_type == "markdown" and "Question" in nb.cells[0].source
    first_code = next(c for c in nb.cells if c.cell_type == "code")
    assert 'jax.config.update("jax_enable_x64", True)' in first_code.source
    for cell in nb.cells:
        if cell.cell_type == "code":
            # Public API only.
            assert "railjax._" not in cell.source and "rj._" not in cell.source
    # Small committed outputs: text and the final figure(s) only.
    assert (NOTEBOOKS / name).stat().st_size < 600_000


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_notebook_runs(name):
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    client = nbclient.NotebookClient(nb, timeout=900, kernel_name="python3",
                                     resources={"metadata": {"path": str(NOTEBOOKS)}})
    client.execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors
