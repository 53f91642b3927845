"""Notebook 6 (a user scenario on the engine: an oleo-pneumatic strut, issue 18) re-executed.

Executed with nbclient in a temporary working directory (``tests/_notebooks.py``).  The fresh summary must
pass ``check_oleo_strut`` of ``test_notebooks_saved.py`` (energy balance, efficiency, the locked strut
against the plain rig, jax.jacrev through DiscreteAdjoint against finite differences and autodiff, the height x
orifice sweep's trends and its flagged failed case, the diagnosis against the plain rig model) and equal the saved
summary to ``SUMMARY_RTOL``.  The same scenario runs in the default suite as
``tests/test_scenario_oleo_strut.py``.
"""

import pytest
from test_notebooks_saved import check_fresh_run

pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")


@pytest.mark.slow  # 3-10 min on 2 loaded cores (batched runs, two reverse passes, the diagnosis)
def test_oleo_strut_notebook_reruns(tmp_path):
    check_fresh_run("06_oleo_strut.ipynb", tmp_path, min_images=2)
