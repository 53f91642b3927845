"""Each candidate law recovers its own parameters from its own synthetic data; `none` on clean linear data.

All cases share array shapes, so the fit is compiled once for the module.
"""

import json

import pytest

import identification
import rom

N = 1600  # stepped training record; broadband train and stepped validation are N/2
TOL = {"coulomb_friction": 0.1, "bilinear_stiffness": 0.1}


def _case(law, seed=11, noise=0.005):
    return identification.concealed_case(seed, law, n_modes=2, n_samples=N, noise=noise)


# One law runs by default (the fit compiles once, ~10-20 s); every law with -m slow.
LAW_PARAMS = [pytest.param(law, marks=() if law == "cubic_stiffness" else pytest.mark.slow)
              for law in identification.FITTED_LAWS]


@pytest.mark.parametrize("law", LAW_PARAMS)
def test_law_recovers_its_parameters(law):
    case = _case(law)
    diag = identification.diagnose(case["train"], case["validation"], case["model"], laws=(law,), progress=None,
                                   synthetic=True)
    assert diag.named == law
    top = diag.missing_physics[0]
    assert top.dof == case["dof"]
    for name, true in case["parameters"].items():
        assert top.parameters[name] == pytest.approx(true, rel=TOL.get(law, 0.03)), name
    assert diag.augmented_fit.nrmse_validation < 0.5 * diag.baseline_fit.nrmse_validation


@pytest.mark.slow  # 65 s of the default suite; the option acts only on records over 12 000 samples
def test_screening_on_segments_concludes_as_screening_the_whole_record():
    """Long records are screened on segments (``screen_samples``, issue 20 point 8), then fitted jointly on the
    whole record: the named laws, their DOFs and the verdict must be those of screening the whole record."""
    case = _case("cubic_stiffness", seed=13)
    laws = ("linear_stiffness", "cubic_stiffness", "coulomb_friction")
    total = sum(r.t.size for r in case["train"])
    runs = {}
    for label, budget in (("whole", total), ("segments", total // 3)):  # records over 2 x budget are segmented
        lines = []
        runs[label] = identification.diagnose(case["train"], case["validation"], case["model"], laws=laws,
                                              screen_samples=budget, progress=lines.append, synthetic=True)
        segmented = [ln for ln in lines if "screening on" in ln and "segments" in ln]
        assert bool(segmented) == (label == "segments"), lines
    whole, seg = runs["whole"], runs["segments"]
    assert [(c.name, c.dof) for c in seg.missing_physics] == [(c.name, c.dof) for c in whole.missing_physics]
    assert seg.named == "cubic_stiffness" and seg.missing_physics[0].dof == case["dof"]
    assert seg.explained == whole.explained
    for d in (whole, seg):  # every reported number comes from the joint fit on the whole record
        assert d.missing_physics[0].parameters["k3"] == pytest.approx(case["parameters"]["k3"], rel=0.03)
    assert seg.augmented_fit.nrmse_validation == pytest.approx(whole.augmented_fit.nrmse_validation, rel=0.02)


def test_none_on_clean_linear_data_and_cli(tmp_path):
    case = _case("none", seed=12)
    diag = identification.diagnose(case["train"], case["validation"], case["model"], progress=None, synthetic=True)
    assert diag.named == "none"
    assert diag.missing_physics == []
    assert not diag.mismatch["significant"]
    # the baseline is the truth: its misfit is the noise floor
    assert diag.baseline_fit.nrmse_train == pytest.approx(diag.noise_floor, rel=0.15)

    # same data through the CLI, as a test system exports it: UFF 58 time histories (58b and ASCII 58)
    paths = []
    for i, rec in enumerate(case["train"] + case["validation"]):
        paths.append(identification.write_uff_recording(tmp_path / f"r{i}.unv", rec, binary=i < 2))
    rom.save_model(tmp_path / "model.json", case["model"])
    from rom.cli import main

    out = tmp_path / "out"
    rc = main(["diagnose", "--model", str(tmp_path / "model.json"), "--recording", str(paths[0]),
               "--recording", str(paths[1]), "--validate", str(paths[2]), "--out", str(out)])
    assert rc == 0
    d = json.loads((out / "diagnosis.json").read_text())
    assert d["format"] == "diagnosis/1"
    for key in ("baseline", "noise_floor", "mismatch", "missing_physics", "augmented"):
        assert key in d
    assert set(d["mismatch"]) >= {"significant", "dof", "windows_s", "bands_hz", "amplitude_range", "summary"}
    assert d["missing_physics"] == []
    # the UFF files carried the same data (UFF keeps the time step to 6 digits: E13.5)
    assert d["noise_floor"] == pytest.approx(diag.noise_floor, rel=1e-5)
    assert rom.load_augmented(out / "augmented.json").extra_forces == ()
    assert (out / "report.md").read_text().count("synthetic") >= 1
    for fig in ("residual.png", "residual_spectrum.png", "restoring_force.png", "before_after.png"):
        assert (out / fig).stat().st_size > 1000
    assert main(["diagnose", "--model", str(tmp_path / "model.json"), "--recording", str(paths[0]),
                 "--validate", str(paths[2]), "--out", str(out)]) == 2  # exists, no --overwrite
