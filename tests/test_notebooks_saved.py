"""The notebooks are stored executed, with their figures, and their saved key numbers hold (issue 23).

Default suite, no execution: each notebook in ``notebooks/`` (and ``01_landing_gear.ipynb`` by name, so
that a notebook stored without outputs fails here instead of being skipped) must have every code cell
executed without errors, at least one PNG figure, no test-harness lines in its outputs, ``import rom;
rom.configure()`` before any other import in its first code cell, only the public API, less than 1.5 MB
on disk, and a last code cell that shows the ``summary`` dict.  The physics each notebook demonstrates is
asserted on its saved summary here (cheap) and on a fresh run's summary in the slow re-execution tests
(``test_notebooks_*.py``), which also compare the fresh summary with the saved one.

The execution test of notebook 00 (the modal test) lives here too, marked slow.
"""

import ast
import re

import numpy as np
import pytest

nbformat = pytest.importorskip("nbformat")

from _notebooks import NOTEBOOKS, compare, fresh_summary, saved_summary  # noqa: E402

NAMES = sorted({p.name for p in NOTEBOOKS.glob("*.ipynb")} | {"01_landing_gear.ipynb"})
MAX_BYTES = 1_500_000
HARNESS = ("notebook ran in", "NOTEBOOK_RESULT")
PRIVATE = re.compile(r"\b(?:from|import)\s+(?:rom|identification|integrators)(?:\.\w+)*\.(?:_\w+|cli)\b"
                     r"|\brom\.cli\b|\b(?:rom|identification|integrators)\._\w+")
SUMMARY_RTOL = 1e-2  # fresh vs saved key numbers: seeded data, the same solvers; fits may move in the last digits


def _code_cells(name):
    return [c for c in nbformat.read(NOTEBOOKS / name, as_version=4).cells if c.cell_type == "code"]


def _statements(source):
    """Top-level statements of a cell, IPython magics (% / !) removed."""
    lines = [ln for ln in source.splitlines() if not ln.lstrip().startswith(("%", "!"))]
    return ast.parse("\n".join(lines)).body


@pytest.mark.parametrize("name", NAMES)
def test_notebook_is_saved_executed_small_and_clean(name):
    path = NOTEBOOKS / name
    assert path.stat().st_size < MAX_BYTES, f"{name}: {path.stat().st_size / 1e6:.2f} MB on disk"
    cells = _code_cells(name)
    assert cells, f"{name} has no code cells"
    pngs = 0
    for k, cell in enumerate(cells):
        assert cell.get("execution_count") is not None, f"{name}: code cell {k} was not executed"
        for out in cell.get("outputs", []):
            assert out.get("output_type") != "error", f"{name}: code cell {k} raised {out.get('ename')}"
            text = out.get("text", "") + str(out.get("data", {}).get("text/plain", ""))
            for h in HARNESS:
                assert h not in text, f"{name}: code cell {k} prints the harness line {h!r}"
            pngs += "image/png" in out.get("data", {})
        hit = PRIVATE.search(cell.source)
        assert hit is None, f"{name}: code cell {k} uses a private or CLI module ({hit.group(0)!r})"
    assert pngs >= 1, f"{name} has no saved PNG figure"


@pytest.mark.parametrize("name", NAMES)
def test_first_cell_configures_rom_before_any_other_import(name):
    body = _statements(_code_cells(name)[0].source)
    assert len(body) >= 2, f"{name}: the first code cell must start with `import rom` and `rom.configure()`"
    first, second = body[0], body[1]
    assert isinstance(first, ast.Import) and [a.name for a in first.names] == ["rom"], \
        f"{name}: the first statement must be `import rom`"
    assert (isinstance(second, ast.Expr) and isinstance(second.value, ast.Call)
            and ast.unparse(second.value.func) == "rom.configure"), \
        f"{name}: the second statement must be `rom.configure(...)`"


@pytest.mark.parametrize("name", NAMES)
def test_last_cell_shows_a_summary_of_plain_values(name):
    summary = saved_summary(name)  # the stored JSON: plain numbers, strings, lists, dicts only
    assert isinstance(summary, dict) and summary, f"{name}: the summary is not a non-empty dict"
    assert _statements(_code_cells(name)[-1].source)[-1].value.id == "summary"


# --- the physics of each notebook, on a summary (saved or fresh) ------------------------------------------------
def check_modal_test(s):
    """00: a virtual modal test from time data; the article's FE modes are the known answer."""
    f_art, f_pub = s["article_frequencies_hz"], s["published_frequencies_hz"]
    assert len(f_art) == 4 == s["modes_found"]
    for a, p in zip(f_art, f_pub):  # the article is calibrated to Table 1
        assert a == pytest.approx(p, rel=0.01)
    assert s["max_abs_frequency_error_pct"] < 0.5  # identified from estimated FRFs vs the FE modes
    assert s["min_mac"] > 0.99
    assert s["median_coherence"] > 0.9 and s["median_frf_error"] < 0.05  # H1 vs the exact accelerance
    assert "g/N -> m/s^2/N (x 9.80665)" in s["units_note_g"]  # the stated conversion of the g/N file
    assert s["uff_si_difference"] < 1e-9  # the g/N file read back equals the SI file (13-digit ASCII)
    assert s["shape_difference_g_vs_si"] < 1e-6 and s["mass_normalised"]


def check_composite_wing(s):
    """02: composite wing, from the virtual article's modal test to flutter."""
    assert s["f1_article_hz"] == pytest.approx(30.03, rel=0.05)  # seed 001 Table 2 first mode
    assert abs(s["first_frequency_error_pct"]) < 1.0
    # Table 3: the flown (admissible) ROM within 0.35 mm; the papers' 0.26 mm (issue 5 target) by the cascade it replaced
    assert s["static_rms_mm"] < 0.35 and s["static_rms_mm"] < s["static_rms_linear_mm"] / 10
    assert s["static_rms_cascade_mm"] <= 0.26
    assert s["landed"] and 200.0 < s["max_lift_n"] < 5000.0  # seed Fig. 19: ~1400 N peak wing lift
    # the torsion ROM flies every gust within the published envelope; failures only beyond 370 km/h (flagged)
    assert s["gust_wing"] == "identified wing ROM"
    assert s["gust_cases"] == 16 == s["gust_converged"] + s["gust_failed_beyond_published_max_speed"]
    assert s["gust_converged"] >= 12
    assert s["max_root_moment_nm"] > 0
    # the printed 9-step profile holds 150 m/s, beyond the published 370 km/h: flagged, not changed
    assert s["legs_beyond_published_max_speed"] == 1 and s["max_dynamic_pressure_psf"] > 0
    # the method's benchmark: Goland (1945) strip theory, 137.2 m/s and 70.7 rad/s
    assert s["goland_flutter_speed_m_s"] == pytest.approx(137.2, rel=0.03)
    assert s["goland_flutter_frequency_rad_s"] == pytest.approx(70.7, rel=0.03)
    # issue 21.2: the tested range is Table 3's (largest 72 mm measured, 1080 N); the admissible ROM extrapolates
    # monotonically to 4 g along both load paths, the cascade's tip turns over (issue 21's finding)
    assert s["tested_load_n"] == pytest.approx(1080.0) and 60.0 < s["tested_tip_mm"] < 85.0
    assert s["monotone_0_4g"] == {"admissible": True, "cascade": False}
    assert all(b > a for t in s["monotone_tip_mm"].values() for a, b in zip(t, t[1:]))
    # issue 21.1: the torsion mode from the sensor pairs vs the stand-in article's FE rotations (mode 2, ~93 Hz)
    t = s["torsion"]
    assert t["flown_modes"] == [2] and t["frequency_hz"] == pytest.approx(t["article_frequency_hz"], rel=0.01)
    assert t["twist_shape_error_pct"] < 3.0 and t["mac"] > 0.99 and t["static_tip_twist_error_pct"] < 3.0
    assert t["mission_tip_twist_range_deg"][0] < 0.0  # the camber moment twists the wing nose-down at speed
    # issue 21.4: rigid vs linear-flexible vs nonlinear-flexible at 1 g trim
    r = s["rigid_vs_flexible"]
    assert r["all_converged"] and r["trim_tip_mm"]["rigid"] == [0.0] * 3  # a rigid wing does not deflect
    w2 = r["half_wing_weight_share_n"]
    for k in ("rigid", "linear", "nonlinear"):  # 1 g: each half-wing carries about half the weight (tail aside)
        assert all(0.9 * w2 < lift < 1.2 * w2 for lift in r["trim_lift_n"][k])
    for k in ("linear", "nonlinear"):
        # wash-out: the twisting wing needs more angle of attack than the rigid one, increasingly with speed,
        # lifts less at the rigid wing's trim state, and bends up by tens of mm
        d = [a - b for a, b in zip(r["trim_alpha_deg"][k], r["trim_alpha_deg"]["rigid"])]
        assert all(x > 0.05 for x in d) and all(b > a for a, b in zip(d, d[1:]))
        assert all(ratio < 1.0 for ratio in r["lift_ratio_at_rigid_alpha"][k])
        assert all(5.0 < tip < 150.0 for tip in r["trim_tip_mm"][k])
    # the nonlinear ROM stiffens: at 50 m/s (largest lift) its tip is below the linear one's
    assert r["trim_tip_mm"]["nonlinear"][0] < r["trim_tip_mm"]["linear"][0]
    # issue 21.2: verdicts of the mission and the gusts against the identified range (both beyond Table 3)
    for key in ("mission_validity", "gust_validity"):
        v = s[key]
        assert v["verdict"] in ("inside", "extrapolated", "invalid")
        assert (v["verdict"] == "inside") == (v["tip_deflection_ratio"] <= 1.0 and v["area_load_ratio"] <= 1.0)
    assert s["gust_validity"]["max_load_factor"] > 1.0 and s["mission_validity"]["max_load_factor"] > 1.0
    # the flown ROM's p-k divergence vs the article's (consistency, same stand-in) and the strips' static divergence
    assert s["flown_rom_divergence_speed_m_s"] == pytest.approx(s["wing_divergence_speed_m_s"], rel=0.1)
    assert 0.0 < s["mission_max_hold_q_over_strip_divergence_q"] < 1.0


def check_discrepancy_diagnosis(s):
    """03: the concealed cubic stiffness is named at its DOF; the control is a non-event."""
    c = s["concealed"]
    assert c["named"] == c["law"] == "cubic_stiffness" and c["named_dof"] == c["dof"]
    assert c["nrmse_after"] < 0.5 * c["nrmse_before"]
    assert c["fresh_input_nrmse"]["repaired"] < 0.5 * c["fresh_input_nrmse"]["given"]
    assert s["control"]["named"] == "none" and not s["control"]["significant"]


def check_uncertainty_sweep(s):
    """04: sweep statistics and sensitivities of drop case A."""
    d = s["sdof_stand_in"]
    assert d["cases"] >= 1000 and d["failed"] == 0
    assert d["p99_peak_load_n"] > d["mean_peak_load_n"] > 0
    # small, nearly linear scatter: the mean peak load stays within 2 % of the nominal case's
    assert abs(d["mean_peak_load_n"] / d["nominal_peak_load_n"] - 1) < 0.02
    assert 0.0 < d["exceedance_1p1_nominal"] < 0.5
    # the release height drives the impact velocity: it ranks first by Sobol total index and tornado
    assert d["top_sobol_total"] == "height" == d["tornado_top"]
    assert 0.0 <= min(d["sobol_total"].values()) and max(d["sobol_total"].values()) <= 1.05
    c = s["coupled_drop"]
    assert c["failed"] < c["cases"] // 10
    assert c["p99_peak_tire_force_n"] > c["mean_peak_tire_force_n"] > 0
    h = s["drop_histories"]
    assert h["solved"] == h["cases"] >= 32
    assert h["peak_tire_force_p5_n"] < h["peak_tire_force_p50_n"] < h["peak_tire_force_p95_n"]
    # two independent samplings of the same scatter (the histories without the tire's): consistent
    assert h["peak_tire_force_p5_n"] < c["mean_peak_tire_force_n"] < h["peak_tire_force_p95_n"]


def check_drop_diagnosis(s):
    """05: the bump stop named from the equivalent mass's accelerometer alone."""
    assert s["channels"] and all(ch.startswith("a:") for ch in s["channels"])
    assert s["truth_energy_balance"] < 1e-4  # of M g (h + stroke), the drop engine's truth drops
    b = s["bump"]
    assert s["rig_model_nrmse"] < 0.5 * b["noise_floor"]  # the rig model vs the drop engine: below the noise
    assert b["named"] == b["law"] == "bilinear_stiffness" and b["named_dof"] == b["dof"] == "wheel:z"
    for name, true in b["parameters"].items():
        if name != "smoothing":
            assert b["parameters_fitted"][name] == pytest.approx(true, rel=0.05), name
    assert b["nrmse_after"] < 0.05 * b["nrmse_before"]
    # the repaired model free-run from rest on the held-out drop: at the noise (the given model ~50x above it);
    # the diagnosis's own held-out residual (with its fitted offsets) is ~2.5x the noise: explained false, see 05
    v = b["validation_from_rest_nrmse"]
    assert v["repaired"] < 1.5 * b["noise_nrmse_validation"] < 0.1 * v["given"]
    f = b["fresh_drop_nrmse"]
    assert f["acceleration_repaired"] < 0.2 * f["acceleration_given"]
    # the gear deflection was never recorded: the repaired model predicts it
    assert f["deflection_repaired"] < 0.2 * f["deflection_given"]
    p = b["peak_deflection_mm"]
    assert p["repaired"] == pytest.approx(p["truth"], rel=0.02)
    assert s["control"]["named"] == "none" and not s["control"]["significant"]


def check_landing_gear(s):
    assert s["table2_rms_mm"] < s["table2_rms_mm_linear_rom"]
    assert s["mass_share"] == 0.5
    for n in "ABC":
        assert s[f"{n}_peak_tire_force_ci95_low_n"] <= s[f"{n}_peak_tire_force_n"] <= s[f"{n}_peak_tire_force_ci95_high_n"]
    assert s["B_peak_tire_force_n"] > s["A_peak_tire_force_n"]  # higher drop, heavier mass
    assert s["B_peak_tire_force_n_whole_mass"] > 1.05 * s["B_peak_tire_force_n"]  # twice the mass on the leg


def check_oleo_strut(s):
    """The user scenario of notebook 06: physics of the strut drop, against the energy balance, the plain rig
    (an independent assembly) and finite differences."""
    assert s["all_converged"]
    assert s["energy_balance_error_max"] < 1e-4
    assert all(0.6 < e < 0.98 for e in s["efficiency"])  # oleo-pneumatic struts: about 0.75-0.9
    assert all(a < b for a, b in zip(s["max_stroke_mm"], s["max_stroke_mm"][1:]))  # higher drop, more stroke
    assert s["locked_peak_tire_force_n"] == pytest.approx(s["plain_rig_peak_tire_force_n"], rel=0.02)
    # jax.jacrev through integrators.DiscreteAdjoint against central differences and autodiff through the scan
    jac, fd, autodiff = (np.asarray(s[k]) for k in ("jacobian_discrete_adjoint", "jacobian_fd",
                                                    "jacobian_checkpoint_adjoint"))
    np.testing.assert_allclose(jac, fd, rtol=1e-7)
    np.testing.assert_allclose(jac, autodiff, rtol=1e-8)
    assert (np.sign(jac) == [[1, -1], [1, 1]]).all()  # orifice: more stroke, more load; charge: less stroke, more load
    rows = s["sweep"]  # 3 heights x 3 orifice areas, then a data error that must be reported, not dropped
    assert len(rows) == 10 and all(r["status"] == "ok" for r in rows[:9]) and rows[9]["status"].startswith("FAILED")
    stroke = np.array([r["peak_stroke_mm"] for r in rows[:9]]).reshape(3, 3)
    force = np.array([r["peak_strut_force_n"] for r in rows[:9]]).reshape(3, 3)
    assert (np.diff(stroke, axis=0) > 0).all() and (np.diff(stroke, axis=1) > 0).all()  # higher drop, larger orifice
    assert (np.diff(force, axis=0) > 0).all() and (np.diff(force, axis=1) > 0).all()
    assert max(r["energy_balance_error"] for r in rows[:9]) < 1e-4
    d = s["diagnosis"]  # the plain rig model (no strut) against strut-drop recordings
    assert all(d["plain_rig_nrmse"][k] > 20 * d["noise_nrmse"][k] for k in d["noise_nrmse"])
    assert d["significant"] and not d["explained"] and d["residual_over_noise"] > 10


CHECKS = {"00_modal_test.ipynb": check_modal_test, "01_landing_gear.ipynb": check_landing_gear,
          "02_composite_wing.ipynb": check_composite_wing,
          "03_discrepancy_diagnosis.ipynb": check_discrepancy_diagnosis,
          "04_uncertainty_sweep.ipynb": check_uncertainty_sweep, "05_drop_diagnosis.ipynb": check_drop_diagnosis,
          "06_oleo_strut.ipynb": check_oleo_strut}


@pytest.mark.parametrize("name", sorted(CHECKS))
def test_saved_summary_physics(name):
    CHECKS[name](saved_summary(name))


def check_fresh_run(name, tmp_path, min_images):
    """Re-execute ``name``: its fresh summary passes the physics and equals the saved one to SUMMARY_RTOL."""
    fresh, images = fresh_summary(name, tmp_path)
    assert images >= min_images, f"{name}: {images} figures"
    CHECKS[name](fresh)
    diffs = compare(fresh, saved_summary(name), SUMMARY_RTOL)
    assert not diffs, f"{name}: fresh run differs from the saved outputs:\n" + "\n".join(diffs)


@pytest.mark.slow  # ~1-2 min on 2 cores (FRF estimation, pLSCF, two identifications)
def test_modal_test_notebook_reruns(tmp_path):
    pytest.importorskip("nbclient")
    pytest.importorskip("ipykernel")
    check_fresh_run("00_modal_test.ipynb", tmp_path, min_images=6)


def test_summary_comparison_reports_differences():
    saved = {"a": 1.0, "b": {"c": [2.0, "x"], "d": None}, "e": True}
    assert compare(saved, saved, SUMMARY_RTOL) == []
    assert compare({"a": 1.0 + 0.5 * SUMMARY_RTOL, "b": {"c": [2.0, "x"], "d": None}, "e": True}, saved,
                   SUMMARY_RTOL) == []
    out = compare({"a": 1.1, "b": {"c": [2.0, "y"], "d": 0.0}, "e": False}, saved, SUMMARY_RTOL)
    assert len(out) == 4 and out[0].startswith("summary['a']")
    assert compare({"a": 1.0}, saved, SUMMARY_RTOL)[0].startswith("summary: keys")
