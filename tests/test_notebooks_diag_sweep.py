"""Research notebooks 3 (discrepancy diagnosis) and 4 (uncertainty sweep) re-executed (issues 10, 23).

Each notebook runs with nbclient in a temporary working directory (``tests/_notebooks.py``); its fresh
``summary`` must pass the physics checks of ``test_notebooks_saved.py`` (the concealed cubic stiffness
named at its DOF and a silent control; sweep statistics, the release height ranked first, percentile
bands of the drop histories consistent with the coupled sweep) and equal the saved summary to
``SUMMARY_RTOL``.  Both are slow (~1-3 min each on the loaded 2-core machine, mostly XLA compilation);
the default suite checks the same physics on the saved outputs (``test_saved_summary_physics``).
"""

import pytest
from test_notebooks_saved import check_fresh_run

pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")


@pytest.mark.slow  # ~70-100 s on 2 cores (mostly compilation): in the slow suite
def test_discrepancy_diagnosis_notebook_names_the_concealed_effect(tmp_path):
    # recording, 4 diagnosis views, fresh-input check, control residual
    check_fresh_run("03_discrepancy_diagnosis.ipynb", tmp_path, min_images=6)


@pytest.mark.slow  # ~2-3 min on 2 cores; the default suite checks the saved summary instead
def test_uncertainty_sweep_notebook_statistics_are_sane(tmp_path):
    # histograms, Sobol + tornado, coupled histogram + tornado, percentile bands
    check_fresh_run("04_uncertainty_sweep.ipynb", tmp_path, min_images=4)
