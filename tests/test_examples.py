"""The example models and data shipped in ``rom/examples``: they load with the documented readers, state their
provenance, and (slow suite) a fresh ``python -m rom examples`` gives the same numbers."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import identification
import rom
from rom.examples import FILES, INDEX, MODELS, RECORDINGS

ROOT = Path(__file__).resolve().parents[1]
G = 9.80665

# Regeneration tolerances (relative, on every number).  The identified ROMs come out of iterative fits
# (Levenberg-Marquardt stopped at a relative step of 1e-10) whose floating-point sums may be ordered differently
# on another CPU or thread count; 1e-6 allows for that.  The static test is the published table (exact); the FRFs
# are a seeded closed form of the calibrated article; the drop follows the identified ROM.
RTOL = {"gear": 1e-6, "wing": 1e-6, "static_test": 1e-12, "frf": 1e-9, "drop": 1e-6, "sweep_spec": 0.0,
        "diagnosis_model": 1e-9, "diagnosis_train": 1e-9, "diagnosis_validation": 1e-9}


def _text(name):
    return rom.examples.path(name).read_text(encoding="utf-8", errors="replace")


def test_every_example_is_shipped_indexed_and_states_its_provenance():
    index = rom.examples.index()
    assert set(index) == set(FILES) == set(RTOL)
    for name, entry in index.items():
        assert entry["file"] == FILES[name]
        assert rom.examples.path(name).stat().st_size < 400_000, f"{name}: keep shipped examples small"
        label = "SYNTHETIC STAND-IN" if entry["synthetic"] else "PUBLISHED TABLE"
        if name != "sweep_spec":
            assert label in rom.examples.provenance(name), name
            assert label in _text(name), f"{name}: the file itself must say it is a {label}"
        assert "python -m rom examples" in rom.examples.provenance(name)
    with pytest.raises(ValueError, match="unknown example"):
        rom.examples.path("nope")


def test_shipped_models_load_and_are_the_ones_the_stages_fly():
    gear, wing = rom.examples.load_model("gear"), rom.examples.load_model("wing")
    assert json.loads(_text("gear"))["format"] == "modal-rom/1"
    # the drop's model: wheel:z, the article's participation and gear mass, a nonlinear stiffness
    assert "wheel:z" in gear.dofs and len(gear.meta["participation_z"]) == gear.n_modes
    assert gear.meta["gear_mass_kg"] > 0 and not gear.is_linear
    assert len(rom.load_augmented(rom.examples.path("gear")).extra_forces) == 0
    # the flight coupling's wing: tip:z and the six load areas
    rom.aero.check_wing_model(wing)
    assert not wing.is_linear
    # the shipped gear ROM's first mode is the article's first in-plane mode: the article is calibrated to
    # seed 000 Table 1 (mode 1: 34.09 Hz, within 3 %) and the ROM identified from its virtual modal test
    f1 = float(np.min(np.asarray(gear.omega))) / (2 * np.pi)
    assert abs(f1 / rom.seed_data("landing_gear")["modal_test"]["frequency_hz"][0] - 1) < 0.03
    lin = rom.examples.load_model("diagnosis_model")
    assert lin.is_linear and lin.meta["stand_in"]


def test_static_test_is_table2_in_the_compression_reading():
    test = identification.read_static_test(rom.examples.path("static_test"))
    table = rom.seed_data("landing_gear")["static_test"]
    # against the published table itself: loads in N, displacements mm -> m, both read as +z
    np.testing.assert_array_equal(test.loads["wheel:z"], np.asarray(table["load_n"], float))
    np.testing.assert_allclose(test.displacements["wheel:z"], np.asarray(table["displacement_mm"]) * 1e-3,
                               rtol=1e-15)
    assert "compression" in test.label


def test_frf_file_reads_as_si_receptance_with_the_first_mode_at_table1():
    frf = identification.read_uff_frf(rom.examples.path("frf"))
    assert frf.kind == "receptance" and "wheel:z" in frf.outputs and len(frf.inputs) == 1
    assert frf.freq.size <= 400 and len(frf.outputs) <= 4
    # the largest wheel:z response peak in 20-60 Hz lies within 3 % of seed 000 Table 1's mode 1 (the article is
    # calibrated to it) -- and within one line of the shipped gear ROM's mode 1 (consistency check, same article)
    h = np.abs(frf.frf[frf.outputs.index("wheel:z"), 0])
    band = (frf.freq > 20) & (frf.freq < 60)
    f_peak = float(frf.freq[band][np.argmax(h[band])])
    assert abs(f_peak / rom.seed_data("landing_gear")["modal_test"]["frequency_hz"][0] - 1) < 0.03
    f1 = float(np.min(np.asarray(rom.examples.load_model("gear").omega))) / (2 * np.pi)
    assert abs(f_peak - f1) <= 1.01 * float(frf.freq[1] - frf.freq[0])


def test_drop_recording_touches_down_at_the_free_fall_speed():
    rec = rom.examples.read_recording("drop")
    case = rom.PAPER_DROP_CASES["A"]
    assert set(rec.accelerations) == {"mass:z"} and "wheel:z" in rec.inputs and "wheel:z" in rec.outputs
    # closed form: after a free fall from the case height the mass meets the ground at -sqrt(2 g h)
    np.testing.assert_allclose(rec.velocities["mass:z"][0], -np.sqrt(2 * G * float(case.height)), rtol=1e-6)
    # the channels are one motion: v is the time integral of a (trapezoidal rule, second order in dt)
    v = rec.velocities["mass:z"]
    v_int = v[0] + np.concatenate([[0.0], np.cumsum(0.5 * (rec.accelerations["mass:z"][1:]
                                                            + rec.accelerations["mass:z"][:-1]) * rec.dt)])
    assert np.max(np.abs(v_int - v)) < 0.02 * np.max(np.abs(v))
    # the tire stops the drop: it carries more than the weight at its peak and the mass comes to rest upward
    assert np.max(rec.inputs["wheel:z"]) > float(case.mass) * G
    assert np.max(v) > -0.05


def test_diagnosis_recordings_and_sweep_spec():
    model = rom.examples.load_model("diagnosis_model")
    for name in RECORDINGS:
        rec = rom.examples.read_recording(name)
        assert rec.inputs and rec.outputs
        if name != "drop":
            rec.check_dofs(model.dofs)  # the diagnosis recordings are at the model's DOFs
    spec = json.loads(_text("sweep_spec"))
    assert (rom.examples.path("sweep_spec").parent / spec["model"]).resolve() == rom.examples.path("gear")
    assert set(MODELS) <= set(FILES)


def _numbers(x, out):
    """All numbers of a JSON value, in order (strings skipped)."""
    if isinstance(x, dict):
        for k in sorted(x):
            _numbers(x[k], out)
    elif isinstance(x, list):
        for v in x:
            _numbers(v, out)
    elif isinstance(x, (int, float)) and not isinstance(x, bool):
        out.append(float(x))
    return out


def _csv_numbers(path):
    lines = [ln for ln in Path(path).read_text().splitlines() if ln.strip() and not ln.startswith("#")]
    return np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]]), lines[0]


@pytest.mark.slow
def test_regenerated_examples_match_the_shipped_ones(tmp_path):
    """``python -m rom examples`` from scratch (the main job's stages, full size) gives the shipped files."""
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    p = subprocess.run([sys.executable, "-m", "rom", "examples", "--out", str(tmp_path)], cwd=ROOT, env=env,
                       capture_output=True, text=True, timeout=5400)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    assert (tmp_path / INDEX).is_file()
    for name, file in FILES.items():
        new, old = tmp_path / file, rom.examples.path(name)
        if file.endswith(".json"):
            a = _numbers(json.loads(new.read_text()), [])
            b = _numbers(json.loads(old.read_text()), [])
        elif file.endswith(".csv"):
            (a, ha), (b, hb) = _csv_numbers(new), _csv_numbers(old)
            assert ha == hb, name
        else:
            fa, fb = identification.read_uff_frf(new), identification.read_uff_frf(old)
            assert fa.outputs == fb.outputs and fa.inputs == fb.inputs
            a, b = np.concatenate([fa.freq, fa.frf.ravel().view(float)]), np.concatenate(
                [fb.freq, fb.frf.ravel().view(float)])
        a, b = np.asarray(a, float), np.asarray(b, float)
        assert a.shape == b.shape, f"{name}: {a.shape} numbers regenerated, {b.shape} shipped"
        # relative to each number; numbers far below the file's typical magnitude (a coefficient the prior holds
        # at ~0, a mode shape's node) are compared against that magnitude instead
        typical = float(np.median(np.abs(b[b != 0]))) if np.any(b != 0) else 1.0
        err = float(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-6 * typical), initial=0.0))
        assert err <= RTOL[name], f"{name}: largest relative difference {err:.3g} > {RTOL[name]:g}"
