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
