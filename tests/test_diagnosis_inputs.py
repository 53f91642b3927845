"""Noise-floor estimate, NRMSE, restoring-force localisation and bad-input errors."""

import numpy as np
import pytest

import identification
import rom
from identification import _diagnosis_views as views
from identification._diagnosis_synthetic import excitation, random_structure, sample_step


def _linear_recording(seed=0, n=4000, noise=0.01):
    rng = np.random.default_rng(seed)
    model = random_structure(rng, 2)
    dt = sample_step(model)
    f = excitation(rng, model, n, dt)
    y = np.asarray(identification.simulate_augmented(model, f, dt).y)
    sigma = noise * y.std(axis=0)
    y_noisy = y + rng.normal(size=y.shape) * sigma
    rec = rom.Recording(np.arange(n) * dt, {model.dofs[0]: f[:, 0]},
                        {d: y_noisy[:, i] for i, d in enumerate(model.dofs)})
    return model, rec, y, sigma


@pytest.mark.parametrize("noise", [0.005, 0.02])
def test_noise_floor_estimate(noise):
    model, rec, y, sigma = _linear_recording(noise=noise)
    ys = np.column_stack([rec.outputs[d] for d in model.dofs])
    est = views.noise_std(ys, rec.dt)
    np.testing.assert_allclose(est, sigma, rtol=0.1)
    # clean data: the estimate is far below the 0.5 % noise level
    assert np.all(views.noise_std(y, rec.dt) < 0.05 * 0.005 * y.std(axis=0))


def test_nrmse_pooled():
    a = np.ones((10, 2))
    b = np.zeros((10, 2))
    b[:, 0] = 1.0
    assert views.nrmse(b, a) == pytest.approx(np.sqrt(10 / 20))
    assert views.nrmse([b, b], [a, a]) == pytest.approx(np.sqrt(10 / 20))


def test_restoring_force_locates_the_dof():
    case = identification.concealed_case(5, "cubic_stiffness", n_modes=2, n_samples=4000, noise=0.005)
    rec, model = case["train"][0], case["model"]
    y = np.column_stack([rec.outputs[d] for d in model.dofs])
    rf = views.restoring_force(model, y, rec.force_matrix(model.dofs), rec.dt)
    located = max(rf, key=lambda d: rf[d]["explained"])
    assert located == case["dof"]
    assert views.sindy_proposal(rf[located])[0][0] == "cubic_stiffness"


def test_bad_inputs():
    model, rec, _, _ = _linear_recording(n=2000)
    other = rom.ModalROM(model.omega, model.zeta, model.phi, ["x1:z", "x2:z", "x3:z"])
    with pytest.raises(ValueError, match="does not have"):
        identification.diagnose([rec], [rec], other, progress=None)
    no_inputs = rom.Recording(rec.t, {}, rec.outputs)
    with pytest.raises(ValueError, match="no input channels"):
        identification.diagnose([no_inputs], [rec], model, progress=None)
    slow = rom.ModalROM(np.asarray(model.omega) / 20, model.zeta, model.phi, model.dofs)  # 10 cycles > record
    with pytest.raises(ValueError, match="too short for the band of interest"):
        identification.diagnose([rec], [rec], slow, progress=None)
    tiny = rom.Recording(rec.t[:100], {d: x[:100] for d, x in rec.inputs.items()},
                         {d: x[:100] for d, x in rec.outputs.items()})
    with pytest.raises(ValueError, match="samples"):
        identification.diagnose([tiny], [rec], model, progress=None)
    with pytest.raises(ValueError, match="unknown extra-force law"):
        identification.diagnose([rec], [rec], model, laws=("magic",), progress=None)
    with pytest.raises(TypeError, match="model must be"):
        identification.diagnose([rec], [rec], "model.json", progress=None)
