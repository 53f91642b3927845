"""Dominant-mode structural prior (identification.fit_static_dominant_mode): recovery and the stability rule."""

import warnings

import numpy as np
import pytest

import identification
import rom
from rom import _polynomial as poly

DOFS = ("tip:z", "a:z", "b:z")
PHI = np.array([[1.0, 0.8, 0.002], [0.3, -0.6, 0.001], [0.6, 0.9, -0.002]])  # mode 3 barely moves


def _truth(a1, b1, a2, b2):
    l = 3
    a = np.zeros((l, poly.n_quadratic(l)))
    b = np.zeros((l, poly.n_cubic(l)))
    a[0, 0], b[0, 0], a[1, 0], b[1, 0] = a1, b1, a2, b2  # monomial 0 = q1^2 / q1^3
    return rom.ModalROM([20.0, 60.0, 90.0], [0.02] * 3, PHI, DOFS, a, b)


def _test_of(model, n=12, top=300.0):
    load = np.linspace(top / n, top, n)
    share = {"a:z": 0.4, "b:z": 0.6}
    f = np.zeros((n, 3))
    for d, s in share.items():
        f[:, model.dof_index(d)] = s * load
    q = np.asarray(identification.solve_static(model, f))
    tip = q @ PHI[0]
    return identification.StaticTest.from_distribution(load, share, {"tip:z": tip}, label="synthetic")


def test_recovers_known_cascade_coefficients():
    truth = _truth(150.0, 4.0e4, 300.0, -2.0e4)  # mode 1 hardening and monotone (a^2 < 3 w^2 b)
    test = _test_of(truth)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = identification.fit_static_dominant_mode(truth.linear(), test, free=1e-12)
    assert fit.structure.dominant == 0 and fit.structure.driven == (0, 1)  # mode 3 below the 1 % share
    assert fit.rejected is None and fit.monotone
    want = {"a[1](q1*q1)": 150.0, "b[1](q1*q1*q1)": 4.0e4, "a[2](q1*q1)": 300.0, "b[2](q1*q1*q1)": -2.0e4}
    for k, v in want.items():
        assert fit.coefficients[k] == pytest.approx(v, rel=1e-2), (k, fit.coefficients)
    assert fit.rms < 1e-3 * np.max(np.abs(test.displacement_matrix()))
    assert np.count_nonzero(np.asarray(fit.model.quadratic)[2]) == 0  # undriven mode stays linear


def test_softening_dominant_mode_is_refitted_linear():
    truth = _truth(0.0, -2.0e3, 300.0, 0.0)  # mode 1 softens: a limit point beyond the test
    test = _test_of(truth, top=100.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = identification.fit_static_dominant_mode(truth.linear(), test, free=1e-12)
    assert fit.rejected is not None and fit.rejected["b[1](q1*q1*q1)"] < 0
    assert fit.monotone and set(fit.coefficients) == {"a[2](q1*q1)", "b[2](q1*q1*q1)"}
    assert np.count_nonzero(np.asarray(fit.model.quadratic)[0]) == 0
    assert np.count_nonzero(np.asarray(fit.model.cubic)[0]) == 0


def test_monotone_rule_and_bad_input():
    st = identification.dominant_mode_structure(_truth(0, 0, 0, 0), _test_of(_truth(0, 0, 0, 0)))
    w2 = 400.0
    for a1, b1, ok in ((0.0, 0.0, True), (0.0, 1.0, True), (0.0, -1.0, False),
                       (np.sqrt(3 * w2 * 10.0) * 0.99, 10.0, True), (np.sqrt(3 * w2 * 10.0) * 1.01, 10.0, False),
                       (5.0, 0.0, False)):
        assert identification._static_structure.dominant_mode_is_monotone(_truth(a1, b1, 0, 0), st) == ok
    with pytest.raises(ValueError, match="threshold"):
        identification.dominant_mode_structure(_truth(0, 0, 0, 0), _test_of(_truth(0, 0, 0, 0)), threshold=1.5)


def _tip_along(model, test, factor, n=121):
    f = test.force_matrix(model.dofs)
    k = int(np.argmax(np.abs(f).sum(axis=1)))
    q = np.asarray(identification.solve_static(model, np.linspace(0, factor, n)[:, None] * f[k][None, :]))
    return q @ np.asarray(model.phi)[model.dof_index("tip:z")]


def test_monotone_cascade_recovers_a_monotone_truth_and_repairs_a_turning_one():
    truth = _truth(150.0, 4.0e4, 300.0, -2.0e4)
    test = _test_of(truth)
    assert np.all(np.diff(_tip_along(truth, test, 3.0)) > 0)  # this truth's tip rises up to 3x the test
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = identification.fit_static_monotone_cascade(truth.linear(), test, monotone_factor=3.0)
    want = {"a[1](q1*q1)": 150.0, "b[1](q1*q1*q1)": 4.0e4, "a[2](q1*q1)": 300.0, "b[2](q1*q1*q1)": -2.0e4}
    for k, v in want.items():  # the penalty is inactive: the plain output-error optimum
        assert fit.coefficients[k] == pytest.approx(v, rel=2e-2), (k, fit.coefficients)
    # a shape term that turns the tip over at ~2x the test load: the fit keeps it rising up to 3x
    turning = _truth(0.0, 1.0e3, 0.0, 3.0e5)
    test = _test_of(turning)
    y = _tip_along(turning, test, 3.0)
    assert np.any(np.diff(y) < 0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = identification.fit_static_monotone_cascade(turning.linear(), test, monotone_factor=3.0)
    assert fit.monotone and np.all(np.diff(_tip_along(fit.model, test, 3.0)) > -1e-9 * np.max(np.abs(y)))
    assert fit.unconstrained["rms_mm"] <= 1e3 * fit.rms


def test_monotone_cascade_bad_input():
    truth = _truth(0.0, 0.0, 0.0, 0.0)
    load = np.linspace(10.0, 100.0, 5)
    two = identification.StaticTest.from_distribution(load, {"a:z": 1.0}, {"tip:z": 1e-3 * load, "b:z": 1e-3 * load})
    with pytest.raises(ValueError, match="one measured DOF"):
        identification.fit_static_monotone_cascade(truth, two)
