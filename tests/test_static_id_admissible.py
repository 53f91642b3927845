"""Admissible static identification (identification.fit_static_admissible) on seed 000 Table 2 and on
synthetic data from a known potential (labelled as such)."""

import warnings

import numpy as np
import pytest

import identification
import rom

LOAD_RANGE_N = 3000.0  # both directions: three times Table 2's largest load


def _gear():
    """1-mode linear part as the main job's virtual modal test gives it: Table 1's first frequency, mass-
    normalised wheel:z shape 1.164 kg^-1/2 (the identified first mode of the virtual article, --quick run),
    i.e. a static compliance of 29.5 mm/kN -- softer than Table 2's small-load slope (~26.8 mm/kN)."""
    w = 2 * np.pi * 34.09
    return rom.ModalROM([w], [0.02], [[1.164]], ("wheel:z",), meta={"source": "stand-in of the identified mode 1"})


def _fit(test, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return identification.fit_static_admissible(_gear(), test, admissible_load=LOAD_RANGE_N, cross_validate=False,
                                                   order=(1, ("quadratic", "cubic")), **kw)


def _load_grid(test, n=61):
    f = test.force_matrix(_gear().dofs)
    unit = f[-1] / abs(test.load_axis()[-1])
    return np.linspace(-LOAD_RANGE_N, LOAD_RANGE_N, n)[:, None] * unit[None, :]


@pytest.mark.parametrize("reading", ["compression", "extension"])
def test_admissible_fit_of_table2_has_one_equilibrium_per_load_and_the_free_fit_does_not(reading):
    test = identification.landing_gear_table_test(reading)
    free = _fit(test, constrained=False)
    fit = _fit(test)
    loads = _load_grid(test)
    # exact count (one nonlinear mode: the real roots of omega^2 q + a q^2 + b q^3 = p) inside the stated
    # validity range of the modal coordinate (the admissible box; the same box for both fits)
    n_adm = identification.count_equilibria(fit.model, loads, box=fit.box)
    n_free = identification.count_equilibria(free.model, loads, box=fit.box)
    assert np.all(n_adm == 1), n_adm
    assert np.any(n_free != 1), "the unconstrained fit should have a limit point / extra equilibria in +-3 kN"
    assert fit.admissible["admissible"] and not free.admissible["admissible"]
    assert fit.admissible["min_tangent_ratio_fine_grid"] > 0 > free.admissible["min_tangent_ratio_fine_grid"]
    # the constraint costs some fit, but it still beats the linear ROM on Table 2
    assert free.rms <= fit.rms + 1e-6 and fit.rms < fit.rms_linear
    # how Table 2 was read is recorded with the model
    assert reading in fit.model.meta["validity"]["source"]


def _synthetic_test(noise_mm=0.05, seed=3):
    """SYNTHETIC: a known hardening 1-mode potential (quartic only) loaded like Table 2, with caliper noise."""
    lin = _gear()
    w2 = float(lin.omega[0]) ** 2
    phi = float(lin.phi[0, 0])
    d_true = 0.08 * w2 / (1000.0 * phi / w2) ** 2  # cubic force = 0.32 x linear at 1 kN
    truth = identification.potential_model(lin, [(0, 0, 0, 0)], [d_true])
    f = np.arange(100.0, 1001.0, 100.0)
    y = np.asarray(identification.solve_static(truth, f[:, None]) @ np.asarray(lin.phi)[0])
    y = y + np.random.default_rng(seed).normal(0, noise_mm * 1e-3, f.size)
    return identification.StaticTest(
        {"wheel:z": f}, {"wheel:z": y}, label="synthetic (known quartic potential)"
    ), d_true


def test_model_order_chosen_by_aicc_recovers_the_true_terms():
    test, d_true = _synthetic_test()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = identification.fit_static_admissible(_gear(), test, admissible_load=LOAD_RANGE_N, max_modes=1,
                                                   term_sets=((), ("cubic",), ("quadratic", "cubic")),
                                                   cross_validate=False)
    chosen = [r for r in fit.order if r["chosen"]]
    assert len(chosen) == 1 and chosen[0]["terms"] == ["cubic"], fit.order
    by_terms = {tuple(r["terms"]): r for r in fit.order}
    # the linear ROM misses the hardening (far worse AICc); the extra cubic-potential term is not worth its cost
    assert by_terms[()]["aicc"] > chosen[0]["aicc"] + 10
    assert by_terms[("quadratic", "cubic")]["aicc"] > chosen[0]["aicc"]
    # the recovered coefficient within 3 posterior standard deviations of the truth
    sd = np.sqrt(fit.covariance_scaled[0, 0]) * fit.scale[0]
    assert abs(fit.theta[0] - d_true) < 3 * sd
    # and the noise estimate near the synthetic 0.05 mm
    assert 0.02e-3 < fit.noise_std < 0.1e-3


def test_laplace_posterior_matches_importance_sampling_and_survives_the_file(tmp_path):
    test, _ = _synthetic_test(noise_mm=0.3)
    prior = identification.GaussianPrior(std=0.05, source="test prior: std 0.05 scaled")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = identification.fit_static_admissible(_gear(), test, admissible_load=LOAD_RANGE_N, cross_validate=False,
                                                   order=(1, ("quadratic", "cubic")), prior=prior, noise_std=0.3e-3)
    # exact (unnormalised) log posterior of the scaled coefficients, by importance sampling from the Laplace fit;
    # one mode: omega^2 q + 3 c q^2 + 4 d q^3 = phi F, solved by Newton for all draws and loads at once
    rng = np.random.default_rng(0)
    mean, cov = fit.theta_scaled, fit.covariance_scaled
    draws = rng.multivariate_normal(mean, cov, size=2000)
    assert [len(m) for m in fit.monomials] == [3, 4]
    c, d = (draws * fit.scale[None, :]).T
    w2, phi = float(fit.model.omega[0]) ** 2, float(fit.model.phi[0, 0])
    p = phi * test.force_matrix(fit.model.dofs)[:, 0]
    q = np.tile(p / w2, (draws.shape[0], 1))
    for _ in range(40):
        r = w2 * q + 3 * c[:, None] * q**2 + 4 * d[:, None] * q**3 - p[None, :]
        q = q - r / (w2 + 6 * c[:, None] * q + 12 * d[:, None] * q**2)
    r = w2 * q + 3 * c[:, None] * q**2 + 4 * d[:, None] * q**3 - p[None, :]
    converged = np.all(np.abs(r) <= 1e-9 * np.abs(p).max(), axis=1)
    meas = test.displacement_matrix()[:, 0]
    res = (phi * q - meas[None, :]) / 0.3e-3
    logp = np.where(converged, -0.5 * np.sum(res**2, 1) - 0.5 * np.sum((draws / 0.05) ** 2, 1), -np.inf)
    icov = np.linalg.inv(cov)
    logq = -0.5 * np.einsum("ni,ij,nj->n", draws - mean, icov, draws - mean)
    lw = np.array(logp) - np.array(logq)
    w = np.exp(lw - lw.max())
    w /= w.sum()
    ess = 1.0 / np.sum(w**2)
    assert ess > 0.5 * len(draws)  # the Laplace approximation is a good proposal
    m_is = w @ draws
    c_is = (draws - m_is).T @ ((draws - m_is) * w[:, None])
    sd = np.sqrt(np.diag(cov))
    assert np.all(np.abs(m_is - mean) < 0.15 * sd)
    assert np.allclose(np.sqrt(np.diag(c_is)), sd, rtol=0.15)
    # the two shares add up to the posterior covariance
    assert np.allclose(fit.covariance_data + fit.covariance_prior, cov, rtol=1e-8, atol=1e-14)
    # stored as the top-level "posterior" field of modal-rom/1 and read back
    path = tmp_path / "gear.json"
    rom.save_model(path, fit.model)
    import json

    raw = json.loads(path.read_text())
    assert raw["format"] == "modal-rom/1" and raw["posterior"]["format"] == "gaussian-laplace/1"
    back = rom.load_model(path)
    samples, models = identification.sample_posterior(back, 50, seed=1)
    # samples whose tangent is not positive definite on the admissible box are dropped (truncated posterior)
    assert len(models) == samples.shape[0] >= 25
    assert all(identification.admissibility_checks(m, test, fit.modes, fit.box, LOAD_RANGE_N, count=False)
               ["min_tangent_ratio_fine_grid"] > 0 for m in models[:5])
    assert np.allclose(np.mean(samples, 0), mean, atol=0.5 * sd.max())
