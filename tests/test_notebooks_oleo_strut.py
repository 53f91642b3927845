"""Notebook 6 (a user scenario on the engine: an oleo-pneumatic strut, issue 18) re-executed.

Executed with nbclient in a temporary working directory (``tests/_notebooks.py``).  The fresh summary must
pass ``check_oleo_strut`` of ``test_notebooks_saved.py`` (energy balance, efficiency, the locked strut
against the plain rig, autodiff against finite differences, the orifice sweep's trend) and equal the saved
summary to ``SUMMARY_RTOL``.  The same scenario runs in the default suite as
``tests/test_scenario_oleo_strut.py``.
"""

import pytest
from test_notebooks_saved import check_fresh_run

pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")


@pytest.mark.slow  # a few minutes on 2 cores (compilation of four batched runs and a gradient)
def test_oleo_strut_notebook_reruns(tmp_path):
    check_fresh_run("06_oleo_strut.ipynb", tmp_path, min_images=2)
