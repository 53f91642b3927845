"""Recovery of known quadratic/cubic modal stiffness from synthetic static tests (several load directions)."""

import warnings

import numpy as np
import pytest
from _static_id_truth import load_cases, synthetic_test, true_rom

import identification
import rom


@pytest.fixture(scope="module")
def case():
    model, (a, b) = true_rom()
    forces = load_cases()
    return model, a, b, forces, synthetic_test(model, forces)


def _rel(x, ref):
    return float(np.max(np.abs(np.asarray(x) - ref)) / np.max(np.abs(ref)))


def test_truth_is_nonlinear(case):
    model, a, b, forces, test = case
    fit = identification.fit_static_direct(model.linear(), test)
    # the test must exercise the nonlinearity, else recovery would prove nothing
    assert fit.rms_linear > 0.03 * np.max(np.abs(test.displacement_matrix()))


def test_direct_recovers_known_coefficients(case):
    model, a, b, forces, test = case
    fit = identification.fit_static_direct(model.linear(), test)
    assert _rel(fit.model.quadratic, a) < 1e-6
    assert _rel(fit.model.cubic, b) < 1e-6
    assert fit.rms < 1e-6 * np.max(np.abs(test.displacement_matrix()))
    assert fit.identifiability["rank"] == fit.identifiability["n_params"] == 14
    assert all(fit.identifiability["determined"])


def test_output_error_recovers_known_coefficients(case):
    model, a, b, forces, test = case
    fit = identification.fit_static_output_error(model.linear(), test)
    assert fit.solver["result"] == "successful"
    assert _rel(fit.model.quadratic, a) < 1e-2  # acceptance: < 1 %
    assert _rel(fit.model.cubic, b) < 1e-2
    assert _rel(fit.predicted, test.displacement_matrix()) < 1e-2
    assert _rel(fit.model.quadratic, a) < 1e-6  # noise-free: in fact to solver precision
    # validity range and provenance recorded on the model and kept through the file format
    v = fit.model.meta["validity"]
    q = np.asarray(identification.solve_static(model, forces))
    np.testing.assert_allclose(v["q_max"], np.maximum(q.max(0), 0), rtol=1e-6)
    assert fit.model.meta["identification"]["static"]["method"] == "output-error"


def test_noisy_output_error_standard_errors_cover_truth(case):
    model, a, b, forces, _ = case
    noise = 2e-4  # m, ~0.3 % of the largest displacement
    test = synthetic_test(model, forces, noise=noise, seed=3)
    fit = identification.fit_static_output_error(model.linear(), test, sigma=noise)
    truth = np.concatenate([a.ravel(), b.ravel()])
    z = (fit.theta - truth) / fit.standard_errors
    # 14 coefficients with Gauss-Newton covariance: |z| beyond 4.5 would mean wrong error bars
    assert np.all(np.isfinite(z)) and np.max(np.abs(z)) < 4.5
    assert np.sqrt(np.mean(z**2)) > 0.2  # and not absurdly large
    # RMS misfit equals the noise level (the model is exact)
    assert 0.7 * noise < fit.rms < 1.2 * noise


@pytest.mark.slow
def test_conservative_parameterisation_recovers_potential():
    model, (c, d) = true_rom(conservative=True)
    forces = load_cases()
    test = synthetic_test(model, forces)
    fit = identification.fit_static_output_error(model.linear(), test, conservative=True)
    assert fit.model.meta["parameterisation"] == "potential"
    assert rom.is_conservative(fit.model.quadratic, fit.model.cubic, 2)
    theta_true = np.concatenate([c, d])
    assert _rel(fit.theta, theta_true) < 1e-2
    assert fit.identifiability["n_params"] == rom.n_cubic(2) + rom.n_quartic(2)


def test_underdetermined_test_is_reported_not_silently_fitted(case):
    model, a, b, forces, _ = case
    # one load direction, one measured point: cannot separate two modes' 14 coefficients
    f = forces[:8]
    test = synthetic_test(model, f, measured=("p1:z",))
    with pytest.raises(ValueError, match="underdetermined"):
        identification.fit_static_output_error(model.linear(), test)
    with pytest.warns(UserWarning, match="determines only"):
        fit = identification.fit_static_output_error(model.linear(), test, regularisation=1e-6)
    idf = fit.identifiability
    assert idf["rank"] < idf["n_params"] and idf["n_load_directions"] == 1 and idf["n_measured"] == 1
    assert not all(idf["determined"])
    # it still reproduces the measured curve
    assert fit.rms < 1e-2 * np.max(np.abs(test.displacement_matrix()))
    with pytest.warns(UserWarning, match="not unique"):
        identification.fit_static_direct(model.linear(), test, regularisation=1e-6)


def test_modes_subset_and_terms(case):
    model, a, b, forces, test = case
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = identification.fit_static_direct(model.linear(), test, modes=[0], terms=("cubic",))
    assert fit.model.n_modes == 1 and fit.model.quadratic is None and fit.model.cubic.shape == (1, 1)
    with pytest.raises(ValueError, match="modes"):
        identification.fit_static_direct(model.linear(), test, modes=[5])
    with pytest.raises(ValueError, match="terms"):
        identification.fit_static_direct(model.linear(), test, terms=("quartic",))


@pytest.mark.slow
def test_optimistix_levenberg_marquardt_gives_the_same_fit(case):
    model, a, b, forces, test = case
    fit = identification.fit_static_output_error(model.linear(), test, optimizer="optimistix")
    assert fit.solver["result"] == "successful" and fit.solver["optimizer"] == "optimistix"
    assert _rel(fit.model.quadratic, a) < 1e-6 and _rel(fit.model.cubic, b) < 1e-6


@pytest.mark.slow
def test_gear_article_static_test_is_reproduced_within_one_percent():
    """Issue 5 recovery on the virtual gear article (full-order FE, synthetic stand-in): loads along
    wheel:z, wheel:y and combined (so the cross terms are determined), output error started from the
    direct estimate.  Measured 2026-12-14: 0.18 % (linear ROM: 3.2 %)."""
    from identification import article_static_test
    from rom import GEAR_DOFS
    from rom.articles import landing_gear_article

    art = landing_gear_article()
    test = article_static_test(art, GEAR_DOFS, {"wheel:z": 1000.0, "wheel:y": 300.0})
    assert test.n_load_directions() == 2 and test.n_steps == 40
    model = art.modal_rom(4, GEAR_DOFS)  # modes 2, 3 are out of plane: no wheel:y/z motion
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = identification.fit_static_output_error(model, test, modes=[0, 3], regularisation=1e-10,
                                                     initial="direct")
    meas = test.displacement_matrix()
    rel = np.max(np.abs(fit.predicted - meas) / np.max(np.abs(meas), axis=0))
    rel_linear = np.max(np.abs(identification.solve_static(fit.model.linear(), test.force_matrix(model.dofs))
                               @ np.asarray(fit.model.phi)[[model.dof_index(d) for d in test.measured_dofs]].T
                               - meas) / np.max(np.abs(meas), axis=0))
    assert rel < 0.01, rel  # acceptance: < 1 % over the tested range
    assert rel_linear > 0.02  # the test is nonlinear enough for the check to mean something


def test_wing_article_static_test_is_reproduced_within_one_percent():
    """Issue 5 recovery on the virtual composite-wing article (full-order FE with the calibrated hardening,
    synthetic stand-in): ramps of the Table 3 distribution to +-1080 N and of 900 N on area6 and on area4
    alone, tip:z and area1..6:z measured, flap bending modes 1-3 (article modes 1, 4, 7), general form,
    output error from the direct estimate.  Measured 2026-12-14: 0.39 % (linear ROM RMS 32 mm)."""
    from identification import wing_recovery_check
    from identification._wing_studies import WING_RECOVERY_DOFS
    from rom.articles import wing_article

    art = wing_article()
    fit, rel, _ = wing_recovery_check(art, compare_flight_basis=False)
    test = fit.test
    assert test.n_load_directions() == 3 and test.n_steps == 30
    assert fit.model.meta["identification"]["static"]["modes"] == [0, 3, 6]  # the three flap bending modes
    idf = fit.identifiability
    assert idf["rank"] == idf["n_params"] == 48 and all(idf["determined"])  # the test determines the fit
    assert rel < 0.01, rel  # acceptance: < 1 % over the tested range
    meas = test.displacement_matrix()
    assert np.max(np.abs(meas[:, list(WING_RECOVERY_DOFS).index("tip:z")])) > 0.15  # 11 % of the span
    # the test is strongly nonlinear: the linear ROM is off by a fifth of the largest displacement
    assert fit.rms_linear > 0.15 * np.max(np.abs(meas))


@pytest.mark.slow
def test_wing_flight_basis_cannot_hold_the_static_deflection():
    """Root cause of the 1.8 % of the four-mode check: modes 1-4 contain only two flap bending modes; the
    article's static deflection needs the third (modal truncation), whatever the fit does."""
    from identification import wing_recovery_check
    from rom.articles import wing_article

    fit, rel, flight = wing_recovery_check(wing_article())
    assert flight["modes"] == [1, 4]
    assert flight["rel_error"] > 0.015 > 0.01 > rel
