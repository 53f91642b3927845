"""Sensors at points that are not model DOFs (issue 20, point 1): rows in the model file or a sensor CSV.

Synthetic stand-in recordings: the concealed-effect truth simulated again and read out at
three invented points through their mode-shape rows (accelerometers only, own noise each).
"""

import json

import numpy as np
import pytest

import identification
import rom
from rom._io import read_sensors, sensor_rows

LAWS = ("linear_stiffness", "cubic_stiffness", "coulomb_friction")


def _model():
    return rom.ModalROM(2 * np.pi * np.array([3.0, 8.0]), np.array([0.02, 0.02]),
                        np.array([[0.3, 0.1], [0.2, -0.2], [0.1, 0.3]]), ["s01:z", "s02:z", "s03:z"])


def test_sensor_rows_from_model_file_and_csv(tmp_path):
    m = _model()
    d = rom._io.model_to_dict(m)
    d["sensors"] = {"p07:z": [0.12, -0.31]}
    (tmp_path / "m.json").write_text(json.dumps(d))
    loaded = rom.load_model(tmp_path / "m.json")  # an old reader keeps the block in meta
    assert np.asarray(loaded.phi).shape == (3, 2)
    assert sensor_rows(loaded)["p07:z"] == pytest.approx([0.12, -0.31])
    assert sensor_rows(m) == {}

    f = tmp_path / "s.csv"
    f.write_text("# points on the wing skin\nname,mode1,mode2\np07:z,0.12,-0.31\np08:z,1e-2,0.5\n")
    rows = read_sensors(f, m)
    assert list(rows) == ["p07:z", "p08:z"] and rows["p08:z"] == pytest.approx([0.01, 0.5])
    bad = {"name,mode1\np07:z,0.1\n": "header line 1", "name,m1,m2\np07:z,0.1\n": "line 2 has 2 values",
           "name,m1,m2\np07:z,0.1,x\n": "line 2, column 'm2'", "name,m1,m2\ns01:z,0.1,0.2\n": "is a model DOF",
           "name,m1,m2\n": "no sensor lines", "name,m1,m2\np1,1,2\np1,1,2\n": "line 3 repeats"}
    for text, msg in bad.items():
        f.write_text(text)
        with pytest.raises(ValueError, match=msg):
            read_sensors(f, m)
    d["sensors"] = {"p07:z": [0.12]}
    with pytest.raises(ValueError, match="one finite value per mode"):
        sensor_rows(rom._io.model_from_dict(d))


def _sensor_case(seed=11, n=1600, noise=0.01):
    """The concealed case re-recorded at three non-DOF points (accelerations); rows of random points."""
    case = identification.concealed_case(seed, "cubic_stiffness", n_modes=2, n_samples=n, noise=noise, measured="a")
    model, truth = case["model"], case["truth"]
    rng = np.random.default_rng(seed + 100)
    rows = {f"p{i + 1:02d}:z": r for i, r in enumerate(rng.normal(size=(3, model.n_modes)) * 0.3)}
    pinv = np.linalg.pinv(np.asarray(model.phi))

    def at_sensors(rec):
        resp = identification.simulate_augmented(truth, rec.force_matrix(model.dofs), rec.dt, substeps=4)
        qdd = np.asarray(resp.a) @ pinv.T  # modal accelerations (phi has full column rank)
        acc = {}
        for name, r in rows.items():
            x = qdd @ r
            acc[name] = x + noise * np.std(x) * rng.normal(size=x.size)
        return rom.Recording(rec.t, inputs=dict(rec.inputs), accelerations=acc, comments=["synthetic stand-in"])

    return case, rows, [at_sensors(r) for r in case["train"]], [at_sensors(r) for r in case["validation"]]


def _check_recovery(case, diag, tol):
    assert diag.named == "cubic_stiffness"
    top = diag.missing_physics[0]
    assert top.dof == case["dof"]
    assert top.parameters["k3"] == pytest.approx(case["parameters"]["k3"], rel=tol)
    assert diag.explained


def test_channel_without_a_row_is_refused_clearly():
    case, rows, train, val = _sensor_case(n=1200)
    with pytest.raises(ValueError, match=r"neither model DOFs .* nor sensors.*'sensors' block.*--sensors FILE"):
        identification.diagnose(train, val, case["model"], laws=LAWS, progress=None)
    with pytest.raises(ValueError, match=r"p03:z"):
        identification.diagnose(train, val, case["model"], laws=LAWS, progress=None,
                                sensors={k: rows[k] for k in ("p01:z", "p02:z")})
    with pytest.raises(ValueError, match="pass model="):
        identification.diagnose(train, val, None, sensors=rows, progress=None)


def test_sensor_outputs_of_the_extended_model():
    """What the diagnosis compares at a sensor: the extended model's output = row x (q, v, q'') of the same run."""
    from identification._diagnosis import with_sensors

    m = _model()
    rows = {"p01:z": np.array([0.05, 0.4]), "p02:z": np.array([-0.2, 0.1])}
    truth = rom.AugmentedROM(m, [rom.ExtraForce("cubic_stiffness", "s02:z", k3=1e7)])
    ext = rom.AugmentedROM(with_sensors(m, rows), truth.extra_forces)
    dt, n = 0.005, 400
    f = np.zeros((n, 3))
    f[:, 0] = np.sin(2 * np.pi * 3.0 * np.arange(n) * dt)
    base = identification.simulate_augmented(truth, f, dt)
    got = identification.simulate_augmented(ext, np.hstack([f, np.zeros((n, 2))]), dt)
    qdd = np.asarray(base.a) @ np.linalg.pinv(np.asarray(m.phi)).T
    for i, r in enumerate(rows.values()):
        np.testing.assert_allclose(np.asarray(got.y)[:, 3 + i], np.asarray(base.q) @ r, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(np.asarray(got.a)[:, 3 + i], qdd @ r, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(np.asarray(got.y)[:, :3], np.asarray(base.y), rtol=1e-12, atol=1e-15)


@pytest.mark.slow  # ~8 min on 2 loaded cores (three fits compile); the measurement model is tested by default above
def test_non_dof_sensors_recover_the_law(tmp_path):
    """Accelerometers at non-DOF points only: the concealed law, its DOF and parameter (5 %), residual = noise."""
    case, rows, train, val = _sensor_case()
    diag = identification.diagnose(train, val, case["model"], laws=LAWS, progress=None, synthetic=True,
                                   sensors=rows)
    _check_recovery(case, diag, 0.05)
    assert diag.sensors == list(rows) and diag.channels == [f"a:{k}" for k in rows]
    assert diag.augmented.model.dofs == case["model"].dofs  # laws at model DOFs; rows kept in 'sensors'
    rom.save_augmented(tmp_path / "aug.json", diag.augmented)
    back = rom.load_augmented(tmp_path / "aug.json")
    assert set(sensor_rows(back.model)) == set(rows)


@pytest.mark.slow
def test_non_dof_sensors_as_good_as_dof_channels():
    """The same effect recorded at the model DOFs and at non-DOF points: same law, DOF, parameters within 5 %."""
    case, rows, train, val = _sensor_case(n=3000)
    at_pts = identification.diagnose(train, val, case["model"], laws=LAWS, progress=None, sensors=rows)
    at_dofs = identification.diagnose(case["train"], case["validation"], case["model"], laws=LAWS, progress=None)
    _check_recovery(case, at_pts, 0.05)
    _check_recovery(case, at_dofs, 0.05)
    assert at_pts.missing_physics[0].parameters["k3"] == pytest.approx(
        at_dofs.missing_physics[0].parameters["k3"], rel=0.05)


def test_cli_sensor_file_errors(tmp_path, capsys):
    """``diagnose --sensors``: a bad sensor CSV or a missing --model is a usage error naming the file / option."""
    from rom.cli import main

    m = _model()
    rom.save_model(tmp_path / "m.json", m)
    t = np.arange(300) * 0.005
    rec = rom.Recording(t, {"s01:z": np.sin(t)}, accelerations={"p01:z": np.cos(t)})
    rom.write_recording(tmp_path / "r.csv", rec)
    (tmp_path / "s.csv").write_text("name,mode1\np01:z,0.1\n")
    base = ["diagnose", "--recording", str(tmp_path / "r.csv"), "--sensors", str(tmp_path / "s.csv")]
    assert main(base + ["--model", str(tmp_path / "m.json"), "--out", str(tmp_path / "o1")]) == 2
    assert "s.csv: header line 1" in capsys.readouterr().err
    assert main(base + ["--out", str(tmp_path / "o2")]) == 2
    assert "give --model too" in capsys.readouterr().err
