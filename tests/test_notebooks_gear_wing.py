"""The landing-gear and composite-wing notebooks run top to bottom and compute sane key numbers.

Each notebook is executed with nbclient (kernel ``python3``, ``MPLBACKEND=Agg``) in a temporary working
directory, so it cannot write into the repository; the key numbers are read back from the kernel.
"""

import os
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"


def _execute(name, tmp_path, monkeypatch, probe):
    """Run the notebook, then the probe cell in the same kernel; returns the probe's stdout as a dict."""
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    assert not any(c.get("outputs") for c in nb.cells if c.cell_type == "code"), f"{name} is stored with outputs"
    nb.cells.append(nbformat.v4.new_code_cell(f"import json as _json\nprint(_json.dumps({probe}))"))
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                                     resources={"metadata": {"path": str(tmp_path)}})
    before = set(os.listdir(NOTEBOOKS.parent))
    client.execute()
    assert set(os.listdir(NOTEBOOKS.parent)) == before, "the notebook wrote into the repository"
    images = sum("image/png" in o.get("data", {}) for c in nb.cells if c.cell_type == "code" for o in c.outputs)
    text = "".join(o.get("text", "") for o in nb.cells[-1].outputs if o.get("name") == "stdout")
    import json

    return json.loads(text.strip().splitlines()[-1]), images


@pytest.mark.slow  # ~70-100 s on 2 cores (mostly compilation): in the slow suite
def test_landing_gear_notebook(tmp_path, monkeypatch):
    probe = ('{"f_err": first_frequency_error_pct, "f1_article": float(f_true[0]), "rms_mm": 1e3 * static_fit.rms, '
             '"rms_linear_mm": 1e3 * static_fit.rms_linear, "peak_a": peak_tire_force_a, '
             '"grad": float(dpeak_dk), "fd": float(fd), "solved": [bool(r.succeeded) for r in drops.values()]}')
    out, images = _execute("01_landing_gear.ipynb", tmp_path, monkeypatch, probe)
    assert images >= 5  # stabilisation, FRF fit, MAC, static fit, drop histories
    assert abs(out["f1_article"] - 34.09) < 0.05 * 34.09  # article calibrated to seed 000 Table 1
    assert abs(out["f_err"]) < 1.0  # identified first frequency within 1 % of the article's
    assert out["rms_mm"] < out["rms_linear_mm"]  # the cubic fit beats the linear ROM on Table 2
    assert out["rms_mm"] < 0.6
    assert all(out["solved"])
    assert 1e3 < out["peak_a"] < 2e4  # case A: 120 kg from 0.136 m, several kN
    # the AD gradient of the peak tire force w.r.t. tire stiffness matches the central difference
    assert out["grad"] > 0
    assert abs(out["grad"] - out["fd"]) < 1e-3 * abs(out["fd"]) + 1e-9


@pytest.mark.slow  # ~3-5 min on 2 cores (mission, gust sweep, flutter): in the slow suite
def test_composite_wing_notebook(tmp_path):
    from test_notebooks_saved import check_fresh_run

    # stabilisation, FRF fit, MAC, static fit, flight state, wing loads, gust envelope, two V-g/V-f diagrams
    check_fresh_run("02_composite_wing.ipynb", tmp_path, min_images=9)
