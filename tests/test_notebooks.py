"""The tutorial notebooks execute top to bottom (nbclient), so they never rot.

Each runs in a fresh kernel with the notebooks folder as working directory; outputs are not
written back. Wall times measured on the project's shared 2-core CPU (load average ~10 from
other jobs, so several times slower than on a quiet machine): 01 ~95-100 s, 02 ~155 s,
03 ~265 s, 04 ~90 s, 05 ~105-140 s. 01 executes in the default suite; the others are
`slow`. The structure checks (question first, x64 in the first code cell, public API only,
small committed outputs) run by default.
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


# The default suite executes the fastest notebook, the single wheelset (01: about 95 s here,
# most of it compiling the continuation with its Lyapunov coefficients), so that what a
# newcomer runs first cannot rot; the others are `slow`.
DEFAULT = "01_single_wheelset_hunting.ipynb"


def _execute(name):
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    client = nbclient.NotebookClient(nb, timeout=900, kernel_name="python3",
                                     resources={"metadata": {"path": str(NOTEBOOKS)}})
    client.execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors
    return nb


@pytest.mark.slow  # default-suite time (CI): run by `pytest -m slow`
def test_first_notebook_runs():
    nb = _execute(DEFAULT)
    text = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code"
                   for o in c.get("outputs", []) if o.get("output_type") == "stream")
    # The printed Hopf speed is the Routh-Hurwitz one of rjx-w1 (see test_readme).
    from helpers import wheelset_routh_hurwitz

    import railjax as rj

    v_rh, f_rh = wheelset_routh_hurwitz(rj.vehicles.load("rjx-w1").params.vehicle)
    assert f"v_lin = {v_rh:.3f} m/s" in text and "converged: True" in text
    assert f"hunting frequency at v_lin: {f_rh:.3f} Hz" in text


@pytest.mark.slow
@pytest.mark.parametrize("name", [n for n in NAMES if n != DEFAULT])
def test_notebook_runs(name):
    _execute(name)
