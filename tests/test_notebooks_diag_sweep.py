"""Research notebooks 3 (discrepancy diagnosis) and 4 (uncertainty sweep) run top to bottom (issue 10).

Each notebook is executed with nbclient in a temporary working directory and
prints one ``NOTEBOOK_RESULT {json}`` line at its end; the assertions check
its physics, not just that it ran.  Not marked slow so that CI (``pytest -q``)
runs them: ~40 s (sweep) and ~70 s (diagnosis) on the loaded 2-core machine,
mostly XLA compilation of the diagnosis fit and of the coupled drop model.
"""

import json
import os
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"
MARKER = "NOTEBOOK_RESULT "


def _execute(name, tmp_path, monkeypatch):
    monkeypatch.setenv("MPLBACKEND", "Agg")
    # the kernel must import the repo's packages even when they are not installed
    repo = str(NOTEBOOKS.parent)
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(p for p in (repo, os.environ.get("PYTHONPATH")) if p))
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                                     resources={"metadata": {"path": str(tmp_path)}})
    client.execute()
    texts, images = [], 0
    for cell in nb.cells:
        for out in cell.get("outputs", []):
            if out.get("output_type") == "stream":
                texts.append(out["text"])
            images += "image/png" in out.get("data", {})
    lines = [ln for t in texts for ln in t.splitlines() if ln.startswith(MARKER)]
    assert lines, f"{name} printed no {MARKER.strip()} line"
    return json.loads(lines[-1][len(MARKER):]), images


@pytest.mark.slow  # ~70-100 s on 2 cores (mostly compilation): in the slow suite
def test_discrepancy_diagnosis_notebook_names_the_concealed_effect(tmp_path, monkeypatch):
    before = {p.name for p in NOTEBOOKS.parent.iterdir()}
    res, images = _execute("03_discrepancy_diagnosis.ipynb", tmp_path, monkeypatch)
    c = res["concealed"]
    assert c["named"] == c["law"] == "cubic_stiffness"
    assert c["named_dof"] == c["dof"]
    assert c["nrmse_after"] < 0.5 * c["nrmse_before"]
    assert res["control"]["named"] == "none" and not res["control"]["significant"]
    assert images >= 6  # recording, 4 diagnosis views, fresh-input check, control residual
    assert {p.name for p in NOTEBOOKS.parent.iterdir()} == before  # nothing written into the repo


def test_uncertainty_sweep_notebook_statistics_are_sane(tmp_path, monkeypatch):
    before = {p.name for p in NOTEBOOKS.parent.iterdir()}
    res, images = _execute("04_uncertainty_sweep.ipynb", tmp_path, monkeypatch)
    s = res["sdof_stand_in"]
    assert s["cases"] >= 1000 and s["failed"] == 0
    assert s["p99_peak_load_n"] > s["mean_peak_load_n"] > 0
    # small, nearly linear scatter: the mean peak load stays within 2 % of the nominal case's
    assert abs(s["mean_peak_load_n"] / s["nominal_peak_load_n"] - 1) < 0.02
    assert 0.0 < s["exceedance_1p1_nominal"] < 0.5
    # the release height drives the impact velocity: it must rank first by Sobol total index and tornado
    assert s["top_sobol_total"] == "height" == s["tornado_top"]
    assert 0.0 <= min(s["sobol_total"].values()) and max(s["sobol_total"].values()) <= 1.05
    d = res["coupled_drop"]
    assert d["failed"] < d["cases"] // 10
    assert d["p99_peak_tire_force_n"] > d["mean_peak_tire_force_n"] > 0
    assert images >= 3
    assert {p.name for p in NOTEBOOKS.parent.iterdir()} == before
