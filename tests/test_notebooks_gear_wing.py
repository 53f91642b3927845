"""The landing-gear and composite-wing notebooks run top to bottom and compute sane key numbers.

Each notebook is re-executed by the one runner of tests/test_notebooks_saved.py (nbclient in a temporary
working directory, so it cannot write into the repository); its fresh ``summary`` is compared with the saved one.
"""

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")


@pytest.mark.slow  # several minutes on 2 cores (drops and posterior propagation compile): in the slow suite
def test_landing_gear_notebook(tmp_path):
    """Re-executes the saved notebook: the fresh ``summary`` equals the saved one and passes the physics checks
    (the posterior draws are seeded, the drops deterministic); the Table 2 fit with its band and the drop
    histories with the energies are among the figures."""
    from test_notebooks_saved import check_fresh_run

    check_fresh_run("01_landing_gear.ipynb", tmp_path, min_images=2)


@pytest.mark.slow  # ~3-5 min on 2 cores (mission, gust sweep, flutter): in the slow suite
def test_composite_wing_notebook(tmp_path):
    from test_notebooks_saved import check_fresh_run

    # stabilisation, FRF fit, MAC, static fit + 0-4 g monotone check, torsion modes, flight state, wing loads,
    # rigid vs flexible, gust envelope, three V-g/V-f diagrams (article, Goland, flown ROM)
    check_fresh_run("02_composite_wing.ipynb", tmp_path, min_images=12)
