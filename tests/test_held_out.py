"""The out-of-sample check (issue 19): a ROM identified on some load paths of the virtual gear article's static
test (synthetic full-order stand-in) predicts a held-out load path; is the article inside the ROM's own band?"""

import numpy as np
import pytest

import identification


@pytest.fixture(scope="module")
def article():
    from rom.articles import landing_gear_article

    return landing_gear_article()


def _check_physics(r):
    assert r["map_converged"] and r["n_samples"] >= 3
    # the held-out path was not fitted: its error is a prediction error, and the nonlinear ROM predicts it
    # better than the linear ROM does (the article is nonlinear at these loads)
    assert r["rms_held_out_mm"] < r["rms_held_out_mm_linear_rom"]
    assert r["within_interval"] == (r["fraction_inside_predictive"] == 1.0)
    assert 0.0 <= r["fraction_inside_credible"] <= r["fraction_inside_predictive"] <= 1.0
    assert "out-of-sample" in r["what"] and "synthetic" in r["what"]


@pytest.mark.slow  # measured 840 s on the shared 2-core machine (load ~14; mostly compilation)
def test_held_out_load_path_small(article):
    """Training: vertical +-1 kN and lateral +-300 N ramps (3 steps each way); held out: both together."""
    r = identification.held_out_check(article, n_steps=3, n_samples=24, max_modes=1)
    _check_physics(r)
    assert r["train_paths"] == identification._held_out.GEAR_TRAIN_PATHS
    with pytest.raises(ValueError, match="held_out_path"):
        identification.held_out_check(article, train_paths={"v": {"wheel:z": 1000.0}},
                                      held_out_path={"wheel:z": 1000.0})


@pytest.mark.slow
def test_held_out_load_path_full(article):
    """The main job's full-run size: 5 steps per ramp, 48 posterior draws, one mode (with up to two modes by
    AICc no posterior draw solved the held-out path: measured 2026-12-17, reported as a RuntimeError)."""
    r = identification.held_out_check(article, n_steps=5, n_samples=48, max_modes=1)
    _check_physics(r)
    assert np.isfinite(r["max_abs_error_mm"])


def test_held_out_drop_check_rejects_bad_input(article):
    """Fast: the argument checks run before any static test or fit."""
    with pytest.raises(ValueError, match="held_out_path"):
        identification.held_out_drop_check(article, train_paths={"v": {"wheel:z": 5000.0}},
                                           held_out_path={"wheel:z": 5000.0})
    with pytest.raises(ValueError, match="n_samples"):
        identification.held_out_drop_check(article, n_samples=3)
    with pytest.raises(ValueError, match="level"):
        identification.held_out_drop_check(article, level=1.5)


def test_interval_coverage_flags_a_perturbed_reference():
    """Negative control of the coverage verdict: draws N(100, 2^2); the reference inside is covered, the same
    reference moved past the interval's end (the 'article' perturbed by 3 half-widths) is flagged outside."""
    from identification._held_out import interval_coverage

    y = np.random.default_rng(0).normal(100.0, 2.0, 4000)
    inside = interval_coverage(y, 100.5)
    assert inside["covered"] and inside["ci"][0] < 100.5 < inside["ci"][1]
    assert inside["half_width_rel_pct"] == pytest.approx(100 * 1.96 * 2.0 / 100.5, rel=0.05)  # normal quantile
    moved = interval_coverage(y, 100.0 * (1 + 3 * inside["half_width_rel_pct"] / 100))
    assert not moved["covered"]
    assert interval_coverage(y[:2], 100.0)["ci"] is None  # too few successful draws: no interval, not covered


@pytest.mark.slow  # measured 443 s with 16 draws on the shared 2-core machine (load ~7; mostly compilation)
def test_held_out_drop_check(article):
    """Issue 19's held-out DROP check (synthetic stand-in article; its full-order drop is the reference).

    Measured 2026-12-17: it does NOT hold (see identification.held_out_drop_check): the admissible potential
    form cannot follow the article's direction-dependent nonlinearity in the drop range.  This test pins what
    is measured and why: the training residual already shows the model-form error (> 10 % of the
    displacements), the coefficient posterior alone is far too narrow to cover the article (the negative
    control: it ignores model-form error), the training-residual discrepancy widens the interval, and the
    verdict is the coverage of the peak force and deflection of every case."""
    r = identification.held_out_drop_check(article, n_samples=16)
    assert "synthetic" in r["what"] and r["reference"].startswith("full-order")
    assert r["held_out_static_converged"] and r["discrepancy"]["relative_std"] > 0.10
    assert r["rms_train_mm"] > 0.1 * r["largest_held_out_displacement_mm"]
    covered = []
    for name, c in r["cases"].items():
        assert c["full_order_succeeded"] and c["map_succeeded"] and c["n_failed"] == 0
        assert c["validity"]["usable"], name  # inside the identified range: the miss is not extrapolation
        for key in ("peak_tire_force_n", "max_deflection_mm", "peak_acceleration_g"):
            q = c[key]
            lo, hi = q["ci"]
            assert q["covered"] == (lo <= q["article_full_order"] <= hi)
            assert q["half_width_rel_pct"] > 5 * q["half_width_rel_pct_posterior_only"]
            assert sum(q[f"share_{s}"] for s in ("test_scatter", "prior", "discrepancy")) == pytest.approx(1.0)
        f = c["peak_tire_force_n"]
        assert not f["covered_posterior_only"]  # negative control: posterior without model-form error misses
        assert f["rom_map"] > f["article_full_order"]  # the ROM is stiffer than the article on the held-out path
        covered += [f["covered"], c["max_deflection_mm"]["covered"]]
    assert r["within_interval"] == all(covered)
