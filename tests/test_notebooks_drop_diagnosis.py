"""Research notebook 5 (drop-test diagnosis from the equivalent mass's accelerometer, issues 8, 20, 23) re-executed.

Executed with nbclient in a temporary working directory (``tests/_notebooks.py``).  The fresh summary
must pass ``check_drop_diagnosis`` of ``test_notebooks_saved.py``: the truth drops (``rom.drop_test``
with the bump stop as an extra force law) close their energy balance, the rig model agrees with the
drop engine below the noise, the diagnosis -- given ``a:mass:z`` channels only -- names the bump stop
at the gear with its gap and stiffness, the validation and a fresh drop improve (the unrecorded gear
deflection included), the control is ``none``; and it must equal the saved summary to ``SUMMARY_RTOL``.
"""

import pytest
from test_notebooks_saved import check_fresh_run

pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")


@pytest.mark.slow  # ~2-3 min on 2 cores (mostly compilation): in the slow suite
def test_drop_diagnosis_notebook_finds_the_bump_stop_from_the_accelerometer(tmp_path):
    check_fresh_run("05_drop_diagnosis.ipynb", tmp_path, min_images=5)  # drops, diagnosis views, fresh drop
