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


def _saved_summary(nb) -> dict:
    """The ``summary`` dict the notebook's last code cell displayed when it was saved."""
    import ast

    last = [c for c in nb.cells if c.cell_type == "code"][-1]
    assert last.source.strip().endswith("summary"), "the last code cell must end with `summary`"
    shown = [o for o in last.outputs if o.get("output_type") == "execute_result"]
    assert shown, "the notebook is stored without the output of its summary cell"
    return ast.literal_eval(shown[0]["data"]["text/plain"])


@pytest.mark.slow  # several minutes on 2 cores (drops and posterior propagation compile): in the slow suite
def test_landing_gear_notebook(tmp_path, monkeypatch):
    """Re-executes the saved notebook and compares the fresh ``summary`` with the saved one (numbers to 1e-6
    relative: the posterior draws are seeded, the drops deterministic), and checks the numbers' physics."""
    import json

    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")  # figures as outputs, as saved
    nb = nbformat.read(NOTEBOOKS / "01_landing_gear.ipynb", as_version=4)
    saved = _saved_summary(nb)
    first = next(c for c in nb.cells if c.cell_type == "code").source.lstrip()
    assert first.startswith("import rom; rom.configure()")  # all cores, whatever is imported after
    assert not any("rom.cli" in c.source for c in nb.cells if c.cell_type == "code")  # public API only
    nb.cells.append(nbformat.v4.new_code_cell("import json as _json\nprint(_json.dumps(summary))"))
    client = nbclient.NotebookClient(nb, timeout=1800, kernel_name="python3",
                                     resources={"metadata": {"path": str(tmp_path)}})
    before = set(os.listdir(NOTEBOOKS.parent))
    client.execute()
    assert set(os.listdir(NOTEBOOKS.parent)) == before, "the notebook wrote into the repository"
    text = "".join(o.get("text", "") for o in nb.cells[-1].outputs if o.get("name") == "stdout")
    fresh = json.loads(text.strip().splitlines()[-1])
    assert sorted(fresh) == sorted(saved)
    for k, v in saved.items():
        if isinstance(v, str):
            assert fresh[k] == v, k
        else:
            assert fresh[k] == pytest.approx(v, rel=1e-6), k
    images = sum("image/png" in o.get("data", {}) for c in nb.cells if c.cell_type == "code" for o in c.outputs)
    assert images >= 2  # the Table 2 fit with its band, the drop histories with the energies
    # physics of the saved numbers
    assert fresh["table2_rms_mm"] < fresh["table2_rms_mm_linear_rom"]
    assert fresh["mass_share"] == 0.5
    for n in "ABC":
        assert fresh[f"{n}_peak_tire_force_ci95_low_n"] <= fresh[f"{n}_peak_tire_force_n"] <= \
            fresh[f"{n}_peak_tire_force_ci95_high_n"]
    assert fresh["B_peak_tire_force_n"] > fresh["A_peak_tire_force_n"]  # higher drop, heavier mass
    assert fresh["B_peak_tire_force_n_whole_mass"] > 1.05 * fresh["B_peak_tire_force_n"]  # twice the mass on the leg


@pytest.mark.slow  # ~3-5 min on 2 cores (mission, gust sweep, flutter): in the slow suite
def test_composite_wing_notebook(tmp_path):
    from test_notebooks_saved import check_fresh_run

    # stabilisation, FRF fit, MAC, static fit, flight state, wing loads, gust envelope, two V-g/V-f diagrams
    check_fresh_run("02_composite_wing.ipynb", tmp_path, min_images=9)
