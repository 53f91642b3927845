"""Gradient-based calibration recovers known section parameters of a small beam problem."""

import jax.numpy as jnp
import numpy as np
import pytest

import identification
from rom.articles import BeamModel, CalibrationProblem, Sections, element_frame


def _build(params, n=4):
    x = np.linspace(0.0, 1.0, n + 1)
    nodes = np.stack([x, 0 * x, 0 * x], axis=1)
    frames = np.stack([element_frame(nodes[i], nodes[i + 1], [0, 0, 1.0]) for i in range(n)])
    one = jnp.ones(n)
    s = Sections(EA=1e4 * one, EIy=4 * params["EI"] * one, EIz=params["EI"] * one, GJ=one, m=params["m"] * one,
                 Ip=0.01 * one, beta_y=0 * one, beta_z=params["beta"] * one)
    return BeamModel(jnp.asarray(nodes), jnp.asarray(frames), s, jnp.zeros(n + 1), jnp.zeros((n + 1, 3)))


def _problem(true, start, dummy_targets=False):
    names = ("EI", "m", "beta")
    pattern = np.zeros(24)
    pattern[-4] = -1.0
    loads = jnp.array([0.5, 1.0, 1.5, 2.0])
    probe = CalibrationProblem(name="probe", parameter_names=names, build=_build,
                               theta0=jnp.log(jnp.array([true[k] for k in names])),
                               target_frequencies_hz=jnp.ones(2), static_loads_n=loads,
                               target_static_mm=jnp.zeros(4), static_pattern=jnp.asarray(pattern),
                               static_dof=20, static_sign=-1.0)
    f, d, _ = (jnp.ones(2), jnp.ones(4), None) if dummy_targets else probe.predict(probe.theta0)
    return CalibrationProblem(name="probe", parameter_names=names, build=_build,
                              theta0=jnp.log(jnp.array([start[k] for k in names])), target_frequencies_hz=f,
                              static_loads_n=loads, target_static_mm=d, static_pattern=jnp.asarray(pattern),
                              static_dof=20, static_sign=-1.0, static_tol_mm=1.0)


@pytest.mark.slow
def test_calibration_recovers_known_parameters():
    true = {"EI": 2.0, "m": 0.7, "beta": 3.0}
    problem = _problem(true, {"EI": 2.6, "m": 0.5, "beta": 1.0})
    res = identification.calibrate_article(problem, max_steps=40)
    assert res.success
    for k, v in true.items():
        assert res.params[k] == pytest.approx(v, rel=1e-4)
    assert np.max(np.abs(res.frequency_error_pct)) < 1e-4
    assert res.static_rms_mm < 1e-4
    assert res.cost < 1e-8 * res.cost_initial


def test_calibration_bad_start_raises():
    problem = _problem({"EI": 2.0, "m": 0.7, "beta": 3.0}, {"EI": 2.0, "m": 0.7, "beta": 3.0}, dummy_targets=True)
    with pytest.raises(ValueError, match="theta0"):
        identification.calibrate_article(problem, theta0=np.zeros(2))
    with pytest.raises(ValueError, match="method"):
        identification.calibrate_article(problem, method="simplex")


@pytest.mark.slow  # compiles the beam static solve (~20-60 s on the shared machine)
def test_imposed_small_load_compliance_is_a_residual():
    # the wing calibration imposes Table 3's initial slope: one extra residual, zero when the article's
    # small-load slope equals the target, (ratio - 1) / compliance_tol otherwise
    import dataclasses

    true = {"EI": 2.0, "m": 0.7, "beta": 3.0}
    problem = _problem(true, true)
    c = problem.small_load_compliance(problem.theta0)
    assert c > 0
    imposed = dataclasses.replace(problem, initial_compliance_mm_per_n=c)
    r0, r1 = problem.residuals(problem.theta0), imposed.residuals(imposed.theta0)
    assert r1.shape[0] == r0.shape[0] + 1 and abs(float(r1[-1])) < 1e-9
    off = dataclasses.replace(problem, initial_compliance_mm_per_n=1.01 * c)
    assert float(off.residuals(off.theta0)[-1]) == pytest.approx((1 / 1.01 - 1) / off.compliance_tol, rel=1e-6)
